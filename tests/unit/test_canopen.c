/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of the CANopen subset (tbm_canopen.h) and the identifier plan: the NMT state machine,
 * the boot-up, heartbeat, EMCY, SYNC and NMT frames byte by byte (CiA 301), the plan from the
 * settings and its checks, and a bus node as a CANopen node (boot-up, pre-operational silence,
 * start, stop, resets, heartbeat timing, EMCY with its faults).
 */
#include <string.h>

#include "unity.h"
#include "tbm/tbm.h"

#define N_MOT 4

static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t agents[2];
static tbm_agent_cache_mem_t caches[2];
static tbm_bus_node_t node;
static tbm_agent_settings_t settings;

void setUp(void)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&settings, N_MOT, 2, TBM_MODE_SEQUENTIAL));
}
void tearDown(void) {}

static tbm_can_frame_t nmt(uint8_t cs, int node_id)
{
    tbm_can_frame_t f;
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_nmt(cs, node_id, &f));
    return f;
}

/* ---- NMT state machine ------------------------------------------------------------------------ */

static void test_nmt_state_machine(void)
{
    tbm_nmt_t n;
    tbm_can_frame_t f;
    tbm_nmt_init(&n, 5);
    TEST_ASSERT_EQUAL_INT(TBM_NMT_INITIALISING, n.state);
    f = nmt(TBM_CO_NMT_START, 5);
    TEST_ASSERT_EQUAL_INT(0, tbm_nmt_on_frame(&n, &f));   /* not before the boot-up */
    tbm_nmt_booted(&n);
    TEST_ASSERT_EQUAL_INT(TBM_NMT_PRE_OPERATIONAL, n.state);
    f = nmt(TBM_CO_NMT_START, 6);
    TEST_ASSERT_EQUAL_INT(0, tbm_nmt_on_frame(&n, &f));   /* another node's */
    TEST_ASSERT_EQUAL_INT(TBM_NMT_PRE_OPERATIONAL, n.state);
    f = nmt(TBM_CO_NMT_START, 5);
    TEST_ASSERT_EQUAL_INT(TBM_CO_NMT_START, tbm_nmt_on_frame(&n, &f));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_OPERATIONAL, n.state);
    f = nmt(TBM_CO_NMT_PRE_OPERATIONAL, 0);               /* all nodes */
    TEST_ASSERT_EQUAL_INT(TBM_CO_NMT_PRE_OPERATIONAL, tbm_nmt_on_frame(&n, &f));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_PRE_OPERATIONAL, n.state);
    f = nmt(TBM_CO_NMT_STOP, 0);
    TEST_ASSERT_EQUAL_INT(TBM_CO_NMT_STOP, tbm_nmt_on_frame(&n, &f));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_STOPPED, n.state);
    f = nmt(TBM_CO_NMT_START, 0);
    TEST_ASSERT_EQUAL_INT(TBM_CO_NMT_START, tbm_nmt_on_frame(&n, &f));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_OPERATIONAL, n.state);
    f = nmt(TBM_CO_NMT_RESET_COMM, 5);
    TEST_ASSERT_EQUAL_INT(TBM_CO_NMT_RESET_COMM, tbm_nmt_on_frame(&n, &f));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_INITIALISING, n.state);
    tbm_nmt_booted(&n);
    f = nmt(TBM_CO_NMT_RESET_NODE, 0);
    TEST_ASSERT_EQUAL_INT(TBM_CO_NMT_RESET_NODE, tbm_nmt_on_frame(&n, &f));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_INITIALISING, n.state);
    tbm_nmt_booted(&n);
    /* malformed: unknown command, wrong length, FD, another identifier */
    f = nmt(TBM_CO_NMT_START, 5);
    f.data[0] = 0x03u;
    TEST_ASSERT_EQUAL_INT(0, tbm_nmt_on_frame(&n, &f));
    f = nmt(TBM_CO_NMT_START, 5);
    f.len = 3u;
    TEST_ASSERT_EQUAL_INT(0, tbm_nmt_on_frame(&n, &f));
    f = nmt(TBM_CO_NMT_START, 5);
    f.fd = 1u;
    TEST_ASSERT_EQUAL_INT(0, tbm_nmt_on_frame(&n, &f));
    f = nmt(TBM_CO_NMT_START, 5);
    f.id = 0x001u;
    TEST_ASSERT_EQUAL_INT(0, tbm_nmt_on_frame(&n, &f));
    TEST_ASSERT_EQUAL_INT(TBM_NMT_PRE_OPERATIONAL, n.state);
    TEST_ASSERT_EQUAL_INT(-1, tbm_canopen_pack_nmt(0x03u, 1, &f));
    TEST_ASSERT_EQUAL_INT(-1, tbm_canopen_pack_nmt(TBM_CO_NMT_START, 128, &f));
    TEST_ASSERT_EQUAL_STRING("operational", tbm_nmt_state_str(TBM_NMT_OPERATIONAL));
}

/* ---- frames ------------------------------------------------------------------------------------- */

static void test_service_frames_byte_by_byte(void)
{
    tbm_can_frame_t f;
    uint8_t reg = 0u;
    int node_id = -1;
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_bootup(3, &f));
    TEST_ASSERT_EQUAL_UINT32(0x703u, f.id);
    TEST_ASSERT_EQUAL_UINT8(1, f.len);
    TEST_ASSERT_EQUAL_UINT8(0x00u, f.data[0]);
    TEST_ASSERT_EQUAL_UINT8(0, f.fd);
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_heartbeat(127, TBM_NMT_PRE_OPERATIONAL, &f));
    TEST_ASSERT_EQUAL_UINT32(0x77Fu, f.id);
    TEST_ASSERT_EQUAL_UINT8(0x7Fu, f.data[0]);
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_heartbeat(1, TBM_NMT_OPERATIONAL, &f));
    TEST_ASSERT_EQUAL_UINT8(0x05u, f.data[0]);
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_heartbeat(1, TBM_NMT_STOPPED, &f));
    TEST_ASSERT_EQUAL_UINT8(0x04u, f.data[0]);
    TEST_ASSERT_EQUAL_INT(-1, tbm_canopen_pack_heartbeat(0, TBM_NMT_STOPPED, &f));
    TEST_ASSERT_EQUAL_INT(-1, tbm_canopen_pack_heartbeat(1, TBM_NMT_STATE_COUNT_, &f));
    /* EMCY: code, register, the project's code, severity, detail */
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_emcy(4, TBM_FAULT_AGENT_SILENT, 0, 0x1234u, &f));
    TEST_ASSERT_EQUAL_UINT32(0x084u, f.id);
    TEST_ASSERT_EQUAL_UINT8(8, f.len);
    TEST_ASSERT_EQUAL_UINT16(0x8130u, tbm_fault_emcy(TBM_FAULT_AGENT_SILENT, &reg));
    TEST_ASSERT_EQUAL_UINT8(0x30u, f.data[0]);
    TEST_ASSERT_EQUAL_UINT8(0x81u, f.data[1]);
    TEST_ASSERT_EQUAL_UINT8(reg, f.data[2]);
    TEST_ASSERT_TRUE((reg & 0x11u) == 0x11u);   /* generic and communication error */
    TEST_ASSERT_EQUAL_UINT8(TBM_FAULT_AGENT_SILENT, f.data[3]);
    TEST_ASSERT_EQUAL_UINT8(0, f.data[4]);
    TEST_ASSERT_EQUAL_UINT8(0x34u, f.data[5]);
    TEST_ASSERT_EQUAL_UINT8(0x12u, f.data[6]);
    TEST_ASSERT_EQUAL_UINT8(0, f.data[7]);
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_emcy(4, TBM_FAULT_SUPERVISOR, 1, 7u, &f));
    TEST_ASSERT_EQUAL_UINT8(1, f.data[4]);
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_emcy(4, TBM_FAULT_NONE, 0, 0u, &f));
    TEST_ASSERT_EQUAL_UINT8(0, f.data[0]);   /* error reset */
    TEST_ASSERT_EQUAL_UINT8(0, f.data[1]);
    TEST_ASSERT_EQUAL_UINT8(0, f.data[2]);
    TEST_ASSERT_EQUAL_INT(-1, tbm_canopen_pack_emcy(4, TBM_FAULT_CODE_COUNT_, 0, 0u, &f));
    TEST_ASSERT_EQUAL_UINT16(0x1000u, tbm_fault_emcy(TBM_FAULT_CODE_COUNT_, &reg));
    {
        /* every fault has an error code, and the error register's generic bit goes with it */
        int c;
        for (c = 1; c < (int)TBM_FAULT_CODE_COUNT_; ++c) {
            TEST_ASSERT_TRUE(tbm_fault_emcy((tbm_fault_t)c, &reg) != 0u);
            TEST_ASSERT_TRUE((reg & 0x01u) != 0u);
        }
    }
    /* SYNC: 1 byte with the counter, 0 bytes without */
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_sync(17u, &f));
    TEST_ASSERT_EQUAL_UINT32(0x080u, f.id);
    TEST_ASSERT_EQUAL_UINT8(1, f.len);
    TEST_ASSERT_EQUAL_UINT8(17u, f.data[0]);
    TEST_ASSERT_EQUAL_INT(1, tbm_canopen_pack_sync(0u, &f));
    TEST_ASSERT_EQUAL_UINT8(0, f.len);
    TEST_ASSERT_EQUAL_INT(-1, tbm_canopen_pack_sync(241u, &f));
    TEST_ASSERT_EQUAL_UINT8(1u, tbm_canopen_sync_counter(0u));
    TEST_ASSERT_EQUAL_UINT8(240u, tbm_canopen_sync_counter(239u));
    TEST_ASSERT_EQUAL_UINT8(1u, tbm_canopen_sync_counter(240u));
    TEST_ASSERT_EQUAL_UINT8((uint8_t)(65535u % 240u + 1u), tbm_canopen_sync_counter(65535u));
    /* classification */
    TEST_ASSERT_EQUAL_INT(TBM_CO_FRAME_NMT, tbm_canopen_classify(0x000u, &node_id));
    TEST_ASSERT_EQUAL_INT(TBM_CO_FRAME_SYNC, tbm_canopen_classify(0x080u, &node_id));
    TEST_ASSERT_EQUAL_INT(TBM_CO_FRAME_EMCY, tbm_canopen_classify(0x0A5u, &node_id));
    TEST_ASSERT_EQUAL_INT(0x25, node_id);
    TEST_ASSERT_EQUAL_INT(TBM_CO_FRAME_HEARTBEAT, tbm_canopen_classify(0x77Fu, &node_id));
    TEST_ASSERT_EQUAL_INT(127, node_id);
    TEST_ASSERT_EQUAL_INT(TBM_CO_FRAME_NONE, tbm_canopen_classify(0x182u, &node_id));
    TEST_ASSERT_EQUAL_INT(0, node_id);
    TEST_ASSERT_EQUAL_INT(TBM_CO_FRAME_NONE, tbm_canopen_classify(0x700u, NULL));   /* node 0: none */
    TEST_ASSERT_EQUAL_INT(TBM_CO_FRAME_NONE, tbm_canopen_classify(0x80000081u, NULL));
}

/* ---- the plan ------------------------------------------------------------------------------------ */

static void test_plan_from_settings_and_its_checks(void)
{
    tbm_idplan_t p;
    tbm_agent_settings_t s = settings;
    int a;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_idplan_init(&p, &s, TBM_BUS_FD, 16));
    TEST_ASSERT_EQUAL_INT(TBM_CAN_PROFILE_CANOPEN, p.profile);
    for (a = 0; a < 16; ++a) {
        /* every agent's identifiers in its own PDO range (node-ID in the low 7 bits) */
        const uint32_t nid = (uint32_t)tbm_canopen_node_id(&p, a);
        TEST_ASSERT_EQUAL_UINT32(2u + (uint32_t)a, nid);
        TEST_ASSERT_EQUAL_UINT32(0x180u + nid, tbm_proto_plan_id(&p, TBM_MSG_FAULT, TBM_BUS_FD, a));
        TEST_ASSERT_EQUAL_UINT32(0x280u + nid, tbm_proto_plan_id(&p, TBM_MSG_SETPOINT, TBM_BUS_FD, a));
        TEST_ASSERT_EQUAL_UINT32(0x380u + nid, tbm_proto_plan_id(&p, TBM_MSG_SEQ, TBM_BUS_FD, a));
        TEST_ASSERT_EQUAL_UINT32(0x480u + nid, tbm_proto_plan_id(&p, TBM_MSG_STATUS, TBM_BUS_FD, a));
    }
    TEST_ASSERT_EQUAL_UINT32(0u, tbm_proto_plan_id(&p, TBM_MSG_SEQ, TBM_BUS_FD, 16));
    /* a base and the node-IDs from the settings */
    s.can_node_id = 20;
    s.can_supervisor_node_id = 10;
    s.can_base_status = 0x500;   /* RPDO4 range of its own node: allowed */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 2));
    TEST_ASSERT_EQUAL_UINT32(0x500u + 21u, tbm_proto_plan_id(&p, TBM_MSG_STATUS, TBM_BUS_CLASSIC, 1));
    TEST_ASSERT_EQUAL_UINT32(0x280u + 10u, tbm_proto_plan_id(&p, TBM_MSG_SYNC, TBM_BUS_CLASSIC, 0));
    TEST_ASSERT_EQUAL_UINT32(0x300u + 10u, tbm_proto_plan_id(&p, TBM_MSG_MEAS, TBM_BUS_FD, 0));
    /* refused: outside its own PDO range, two classes on one identifier, node-IDs */
    s = settings;
    s.can_base_status = 0x580;   /* SDO response range */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 2));
    s = settings;
    s.can_base_status = 0x181;   /* not the node-ID in the low bits */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 2));
    s.can_base_status = 0x490;   /* 0x492, 0x493: TPDO4 of nodes 18 and 19, unique, but not the senders' */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 2));
    s = settings;
    s.can_base_status = 0x380;   /* = SEQ's */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 2));
    s = settings;
    s.can_supervisor_node_id = 3;   /* agent 1's node */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 2));
    s = settings;
    s.can_node_id = 120;            /* agents up to node 135 */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 16));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 8));
    s = settings;
    s.can_profile = 2;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_CLASSIC, 2));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_idplan_init(&p, &settings, TBM_BUS_CLASSIC, 17));
    /* the legacy plan: protocol version 2's identifiers, its own FD identifiers, and its checks */
    s = settings;
    s.can_profile = (int)TBM_CAN_PROFILE_LEGACY;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_idplan_init(&p, &s, TBM_BUS_FD, 16));
    TEST_ASSERT_EQUAL_UINT32(0x240u + 5u, tbm_proto_plan_id(&p, TBM_MSG_SEQ, TBM_BUS_FD, 5));
    TEST_ASSERT_EQUAL_UINT32(0x200u + 5u, tbm_proto_plan_id(&p, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 5));
    TEST_ASSERT_EQUAL_UINT32(0x010u, tbm_proto_plan_id(&p, TBM_MSG_TRIP, TBM_BUS_FD, 0xFF));
    TEST_ASSERT_EQUAL_INT(0, tbm_canopen_node_id(&p, 0));
    TEST_ASSERT_EQUAL_UINT16(0u, p.heartbeat_ms);
    s.can_base_status = 0x200;   /* = SEQ's */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_FD, 2));
    s.can_base_status = 0x7F8;   /* beyond 11 bits for agent 8 */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_idplan_init(&p, &s, TBM_BUS_FD, 16));
    /* the plan is in the configuration hash */
    {
        uint32_t h0, h1;
        s = settings;
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h0));
        s.can_node_id = 3;
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h1));
        TEST_ASSERT_TRUE(h0 != h1);
        s = settings;
        s.can_base_seq = 0x380;   /* the default, spelled out: another configuration on paper */
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h1));
        TEST_ASSERT_TRUE(h0 != h1);
        s = settings;
        s.can_heartbeat_ms = 50;  /* not part of it */
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h1));
        TEST_ASSERT_TRUE(h0 == h1);
    }
}

static void test_legacy_fd_flag_is_checked_per_identifier(void)
{
    static tbm_proto_tx_t tx;
    static tbm_proto_rx_t rx;
    tbm_idplan_t p;
    tbm_can_frame_t f;
    tbm_msg_t msg;
    const tbm_real_t z[2] = {0.25f, 0.5f};
    tbm_proto_plan_default(&p, TBM_CAN_PROFILE_LEGACY, TBM_BUS_CLASSIC);
    tbm_proto_tx_init(&tx);
    tbm_proto_rx_init(&rx);
    tbm_proto_tx_set_plan(&tx, &p);
    tbm_proto_rx_set_plan(&rx, &p);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 3, 1, 0u, z, 2, &f, 1));
    TEST_ASSERT_EQUAL_UINT32(0x202u, f.id);
    f.fd = 1u;
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_FD, tbm_proto_decode(&rx, &f, 3, &msg));
    f.fd = 0u;
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &f, 3, &msg));
    TEST_ASSERT_EQUAL_INT(TBM_MSG_SEQ, msg.type);
    TEST_ASSERT_EQUAL_UINT8(2, msg.source);
    /* a CANopen receiver does not know the legacy identifier (0x202: RPDO1 of node 2) */
    tbm_proto_rx_init(&rx);
    f.data[1] = (uint8_t)(f.data[1] + 1u);
    TEST_ASSERT_EQUAL_INT(TBM_RX_UNKNOWN_ID, tbm_proto_decode(&rx, &f, 3, &msg));
}

/* ---- a bus node as a CANopen node ------------------------------------------------------------------ */

static int pop_all(tbm_can_frame_t *out, int max)
{
    int n = 0;
    tbm_can_frame_t f;
    while (tbm_bus_pop(&node, &f)) {
        if (n < max) {
            out[n] = f;
        }
        ++n;
    }
    return n;
}

static void make_node(int heartbeat_ms)
{
    tbm_bus_settings_t bs;
    settings.can_heartbeat_ms = heartbeat_ms;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agents[0], &caches[0], 0, &params, &settings, &build));
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&node, &agents[0], &bs));
}

static void to_node(const tbm_can_frame_t *f, uint32_t now_us)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, f, now_us));
}

static void test_node_boots_waits_for_start_and_follows_nmt(void)
{
    static tbm_proto_tx_t sup;
    tbm_can_frame_t out[16];
    tbm_can_frame_t f;
    uint32_t hash;
    int n, i;
    make_node(0);
    /* boot-up, then pre-operational: no PDO taken or sent */
    n = pop_all(out, 16);
    TEST_ASSERT_EQUAL_INT(1, n);
    TEST_ASSERT_EQUAL_UINT32(0x702u, out[0].id);
    TEST_ASSERT_EQUAL_UINT8(0x00u, out[0].data[0]);
    TEST_ASSERT_EQUAL_INT(TBM_NMT_PRE_OPERATIONAL, node.nmt.state);
    tbm_proto_tx_init(&sup);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &settings, &hash));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup, 0, tbm_proto_config_hash(hash) ^ 1u, &f));
    to_node(&f, 10u);
    TEST_ASSERT_EQUAL_INT(0, pop_all(out, 16));                 /* a mismatch it did not even see */
    TEST_ASSERT_EQUAL_INT(TBM_BUS_CONFIG_UNKNOWN, tbm_bus_config_state(&node));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_trip(&node, TBM_FAULT_SUPERVISOR, 9u, 20u));
    n = pop_all(out, 16);                                       /* pre-operational: the EMCY only */
    TEST_ASSERT_EQUAL_INT(1, n);
    TEST_ASSERT_EQUAL_UINT32(0x082u, out[0].id);
    TEST_ASSERT_EQUAL_UINT8(1u, out[0].data[4]);
    /* started: the CONFIG mismatch is answered with FAULT and EMCY */
    f = nmt(TBM_CO_NMT_START, 2);
    to_node(&f, 30u);
    TEST_ASSERT_EQUAL_INT(TBM_NMT_OPERATIONAL, node.nmt.state);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup, 0, tbm_proto_config_hash(hash) ^ 1u, &f));
    to_node(&f, 40u);
    n = pop_all(out, 16);
    TEST_ASSERT_TRUE(n >= 2);
    {
        int fault = 0, emcy = 0;
        for (i = 0; i < n && i < 16; ++i) {
            fault |= out[i].id == tbm_proto_id(&node.tx, TBM_MSG_FAULT, TBM_BUS_CLASSIC, 0);
            emcy |= out[i].id == 0x082u && out[i].data[3] == (uint8_t)TBM_FAULT_CONFIG;
            /* every frame in node 2's own ranges */
            TEST_ASSERT_EQUAL_UINT32(2u, out[i].id & 0x7Fu);
        }
        TEST_ASSERT_TRUE(fault);
        TEST_ASSERT_TRUE(emcy);
    }
    /* stopped: nothing, not even an EMCY; reset communication: boot-up again, pre-operational */
    f = nmt(TBM_CO_NMT_STOP, 0);
    to_node(&f, 50u);
    TEST_ASSERT_EQUAL_INT(TBM_NMT_STOPPED, node.nmt.state);
    tbm_bus_fail(&node, 1u);
    TEST_ASSERT_EQUAL_INT(0, pop_all(out, 16));
    f = nmt(TBM_CO_NMT_RESET_COMM, 2);
    to_node(&f, 60u);
    n = pop_all(out, 16);
    TEST_ASSERT_EQUAL_INT(1, n);
    TEST_ASSERT_EQUAL_UINT32(0x702u, out[0].id);
    TEST_ASSERT_EQUAL_INT(TBM_NMT_PRE_OPERATIONAL, node.nmt.state);
    /* reset node: the same, and the node forgets its configuration, not the latched trip (only a
     * RESET frame with a reason ends it: docs/safety.md) */
    f = nmt(TBM_CO_NMT_START, 0);
    to_node(&f, 70u);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup, 0, tbm_proto_config_hash(hash), &f));
    to_node(&f, 80u);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_CONFIG_OK, tbm_bus_config_state(&node));
    f = nmt(TBM_CO_NMT_RESET_NODE, 0);
    to_node(&f, 90u);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_CONFIG_UNKNOWN, tbm_bus_config_state(&node));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&node));
    TEST_ASSERT_EQUAL_UINT16(TBM_FAULT_SUPERVISOR, node.trip_code);
    n = pop_all(out, 16);
    TEST_ASSERT_EQUAL_INT(1, n);
    TEST_ASSERT_EQUAL_UINT32(0x702u, out[0].id);
}

static void test_heartbeat_every_period_with_the_state(void)
{
    tbm_can_frame_t out[16];
    tbm_can_frame_t f;
    int n;
    make_node(100);
    (void)pop_all(out, 16);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&node, 1000u));           /* arms the timer */
    TEST_ASSERT_EQUAL_UINT32(100000u, tbm_bus_next_deadline(&node, 1000u));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&node, 100999u));
    TEST_ASSERT_EQUAL_INT(0, pop_all(out, 16));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&node, 101000u));
    n = pop_all(out, 16);
    TEST_ASSERT_EQUAL_INT(1, n);
    TEST_ASSERT_EQUAL_UINT32(0x702u, out[0].id);
    TEST_ASSERT_EQUAL_UINT8(1, out[0].len);
    TEST_ASSERT_EQUAL_UINT8(0x7Fu, out[0].data[0]);                     /* pre-operational */
    TEST_ASSERT_EQUAL_UINT32(100000u, tbm_bus_next_deadline(&node, 101000u));
    f = nmt(TBM_CO_NMT_START, 0);
    to_node(&f, 150000u);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&node, 201000u));
    n = pop_all(out, 16);
    TEST_ASSERT_EQUAL_INT(1, n);
    TEST_ASSERT_EQUAL_UINT8(0x05u, out[0].data[0]);                     /* operational */
    f = nmt(TBM_CO_NMT_STOP, 0);
    to_node(&f, 250000u);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&node, 301000u));
    n = pop_all(out, 16);
    TEST_ASSERT_EQUAL_INT(1, n);
    TEST_ASSERT_EQUAL_UINT8(0x04u, out[0].data[0]);                     /* stopped: still beats */
}

static void test_legacy_node_has_no_nmt(void)
{
    tbm_can_frame_t out[4];
    settings.can_profile = (int)TBM_CAN_PROFILE_LEGACY;
    make_node(100);
    TEST_ASSERT_EQUAL_INT(0, pop_all(out, 4));   /* no boot-up */
    TEST_ASSERT_EQUAL_INT(TBM_NMT_OPERATIONAL, node.nmt.state);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&node, 1000u));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&node, 500000u));
    TEST_ASSERT_EQUAL_INT(0, pop_all(out, 4));   /* no heartbeat */
    TEST_ASSERT_EQUAL_UINT32(0xFFFFFFFFu, tbm_bus_next_deadline(&node, 500000u));
    tbm_bus_fail(&node, 1u);
    TEST_ASSERT_EQUAL_INT(1, pop_all(out, 4));   /* the FAULT, no EMCY */
    TEST_ASSERT_EQUAL_UINT32(0x011u, out[0].id);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_nmt_state_machine);
    RUN_TEST(test_service_frames_byte_by_byte);
    RUN_TEST(test_plan_from_settings_and_its_checks);
    RUN_TEST(test_legacy_fd_flag_is_checked_per_identifier);
    RUN_TEST(test_node_boots_waits_for_start_and_follows_nmt);
    RUN_TEST(test_heartbeat_every_period_with_the_state);
    RUN_TEST(test_legacy_node_has_no_nmt);
    return UNITY_END();
}

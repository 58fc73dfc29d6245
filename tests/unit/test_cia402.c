/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of the CiA 402 drives as the controller sees them (tbm_cia402.h): the statusword
 * decoding, the power state machine walked by the controlword, the fault path (fault reset edges,
 * their limit, the episode's report, a silent TPDO), the RPDO packing (rounding, saturation to the
 * motor's limits, NaN, no torque outside Operation enabled), the TPDO unpacking, and a bus node
 * with drives = cia402 (RPDO1 per own motor instead of SETPOINT, TPDO1 in its receive list, the
 * drive torques through tbm_bus_drive_torque_Nm).
 */
#include <math.h>
#include <string.h>

#include "unity.h"
#include "tbm_test_bus.h"
#include "linear_plant.h"
#include "tbm/tbm.h"

#define N_MOT 4
#define RATED ((tbm_real_t)1875)

static tbm_cia402_drive_t d;

void setUp(void)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_cia402_drive_init(&d, 0x21, RATED, (tbm_real_t)0, (tbm_real_t)1500));
}
void tearDown(void) {}

static tbm_can_frame_t tpdo(int node_id, uint16_t sw, int16_t torque_pm, int32_t vel)
{
    tbm_can_frame_t f;
    const uint16_t t = (uint16_t)torque_pm;
    const uint32_t v = (uint32_t)vel;
    memset(&f, 0, sizeof(f));
    f.id = tbm_cia402_tpdo_id(node_id);
    f.len = 8u;
    f.data[0] = (uint8_t)(sw & 0xFFu);
    f.data[1] = (uint8_t)(sw >> 8);
    f.data[2] = (uint8_t)(t & 0xFFu);
    f.data[3] = (uint8_t)(t >> 8);
    f.data[4] = (uint8_t)(v & 0xFFu);
    f.data[5] = (uint8_t)((v >> 8) & 0xFFu);
    f.data[6] = (uint8_t)((v >> 16) & 0xFFu);
    f.data[7] = (uint8_t)(v >> 24);
    return f;
}

static void feed(uint16_t sw)
{
    const tbm_can_frame_t f = tpdo(0x21, sw, 0, 0);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_on_tpdo(&d, &f));
}

static uint16_t rpdo_cw(const tbm_can_frame_t *f)
{
    return (uint16_t)(f->data[0] | (f->data[1] << 8));
}

static int16_t rpdo_pm(const tbm_can_frame_t *f)
{
    const int v = f->data[2] | (f->data[3] << 8);
    return (int16_t)(v >= 0x8000 ? v - 0x10000 : v);
}

/* ---- identifiers, init -------------------------------------------------------------------------- */

static void test_cob_ids_follow_the_predefined_connection_set(void)
{
    TEST_ASSERT_EQUAL_HEX32(0x221u, tbm_cia402_rpdo_id(0x21));
    TEST_ASSERT_EQUAL_HEX32(0x1A1u, tbm_cia402_tpdo_id(0x21));
    TEST_ASSERT_EQUAL_HEX32(0x27Fu, tbm_cia402_rpdo_id(127));
    TEST_ASSERT_EQUAL_HEX32(0x181u, tbm_cia402_tpdo_id(1));
}

static void test_init_checks_node_id_rated_torque_and_limits(void)
{
    tbm_cia402_drive_t x;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_cia402_drive_init(NULL, 1, RATED, 0, 1500));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_cia402_drive_init(&x, 0, RATED, 0, 1500));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_cia402_drive_init(&x, 128, RATED, 0, 1500));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_cia402_drive_init(&x, 127, RATED, 0, 1500));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, tbm_cia402_drive_init(&x, 1, 0, 0, 1500));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, tbm_cia402_drive_init(&x, 1, (tbm_real_t)NAN, 0, 1500));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_cia402_drive_init(&x, 1, RATED, 100, 50));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_cia402_drive_init(&x, 1, RATED, 0, (tbm_real_t)INFINITY));
    /* 33 x T_N does not fit the INTEGER16 per mille */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_cia402_drive_init(&x, 1, RATED, 0, RATED * (tbm_real_t)33));
    /* the limits in per mille, inward: 1500 N m of 1875 is 800 exactly; 1501 rounds down to 800 */
    TEST_ASSERT_EQUAL_INT(0, d.lo_pm);
    TEST_ASSERT_EQUAL_INT(800, d.hi_pm);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_cia402_drive_init(&x, 1, RATED, (tbm_real_t)1, (tbm_real_t)1501));
    TEST_ASSERT_EQUAL_INT(1, x.lo_pm);   /* 0.53 per mille up */
    TEST_ASSERT_EQUAL_INT(800, x.hi_pm); /* 800.53 down */
    TEST_ASSERT_EQUAL_INT(TBM_CIA402_UNKNOWN, x.state);
}

/* ---- statusword ----------------------------------------------------------------------------------- */

static void test_statusword_decodes_every_state_and_ignores_the_other_bits(void)
{
    static const struct {
        uint16_t sw;
        tbm_cia402_state_t st;
    } cases[] = {
        {0x0000u, TBM_CIA402_NOT_READY},          {0x0040u, TBM_CIA402_SWITCH_ON_DISABLED},
        {0x0021u, TBM_CIA402_READY},              {0x0023u, TBM_CIA402_SWITCHED_ON},
        {0x0027u, TBM_CIA402_OPERATION_ENABLED},  {0x0007u, TBM_CIA402_QUICK_STOP},
        {0x000Fu, TBM_CIA402_FAULT_REACTION},     {0x0008u, TBM_CIA402_FAULT},
        {0x0637u, TBM_CIA402_OPERATION_ENABLED},  /* voltage enabled, remote, target reached */
        {0xFF90u | 0x0040u, TBM_CIA402_SWITCH_ON_DISABLED},
        {0x0001u, TBM_CIA402_UNKNOWN},            /* ready without quick-stop bit: not defined */
        {0x0067u, TBM_CIA402_UNKNOWN},            /* switch-on disabled with operation enabled */
    };
    size_t i;
    for (i = 0; i < sizeof(cases) / sizeof(cases[0]); ++i) {
        TEST_ASSERT_EQUAL_INT_MESSAGE(cases[i].st, tbm_cia402_decode(cases[i].sw), tbm_cia402_state_str(cases[i].st));
    }
    TEST_ASSERT_EQUAL_STRING("operation_enabled", tbm_cia402_state_str(TBM_CIA402_OPERATION_ENABLED));
    TEST_ASSERT_EQUAL_STRING("unknown", tbm_cia402_state_str(TBM_CIA402_STATE_COUNT_));
}

/* ---- state machine ------------------------------------------------------------------------------- */

static void test_controller_walks_the_drive_to_operation_enabled(void)
{
    tbm_can_frame_t f;
    /* unknown state: disable voltage, no torque */
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)900, 1, &f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_DISABLE_VOLTAGE, rpdo_cw(&f));
    TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f));
    TEST_ASSERT_EQUAL_UINT32(1u, d.refused);
    feed(0x0040u);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)900, 1, &f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_SHUTDOWN, rpdo_cw(&f));
    TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f));
    feed(0x0021u);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)900, 1, &f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_SWITCH_ON, rpdo_cw(&f));
    TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f));
    feed(0x0023u);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)900, 1, &f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_ENABLE_OPERATION, rpdo_cw(&f));
    TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f)); /* not yet enabled: still no torque */
    TEST_ASSERT_EQUAL_UINT32(4u, d.refused);
    feed(0x0027u);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)900, 1, &f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_ENABLE_OPERATION, rpdo_cw(&f));
    TEST_ASSERT_EQUAL_INT(480, rpdo_pm(&f)); /* 900 / 1875 */
    TEST_ASSERT_EQUAL_UINT32(4u, d.refused);
    TEST_ASSERT_EQUAL_HEX32(0x221u, f.id);
    TEST_ASSERT_EQUAL_UINT8(5u, f.len);
    TEST_ASSERT_EQUAL_UINT8(0u, f.fd);
    TEST_ASSERT_EQUAL_UINT8(TBM_CIA402_MODE_CST, f.data[4]);
    /* disabled by the caller: shutdown, no torque */
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)900, 0, &f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_SHUTDOWN, rpdo_cw(&f));
    TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f));
    TEST_ASSERT_EQUAL_UINT32(0u, d.faults);
    /* quick stop: back through disable voltage */
    feed(0x0007u);
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_DISABLE_VOLTAGE, tbm_cia402_next_controlword(&d, 1));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_DISABLE_VOLTAGE, tbm_cia402_next_controlword(NULL, 1));
}

static void test_leaving_operation_enabled_uncommanded_is_a_fault(void)
{
    tbm_can_frame_t f;
    tbm_cia402_fault_t why = TBM_CIA402_FAULT_NONE;
    feed(0x0027u);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)100, 1, &f)); /* enable operation */
    feed(0x0007u);                                                               /* quick stop by itself */
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_take_fault(&d, &why));
    TEST_ASSERT_EQUAL_INT(TBM_CIA402_FAULT_DROPPED, why);
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_take_fault(&d, &why));
    /* commanded: shutdown from operation enabled is not a fault */
    feed(0x0027u);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)100, 0, &f));
    feed(0x0021u);
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_take_fault(&d, &why));
    TEST_ASSERT_EQUAL_UINT32(1u, d.faults);
}

/* ---- fault path ---------------------------------------------------------------------------------- */

static void test_fault_resets_are_edges_limited_per_episode_and_reported_once(void)
{
    tbm_can_frame_t f;
    tbm_cia402_fault_t why = TBM_CIA402_FAULT_NONE;
    int k, resets = 0;
    uint16_t prev = 0u;
    feed(0x0027u);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)500, 1, &f));
    feed(0x0008u); /* fault */
    TEST_ASSERT_EQUAL_INT(TBM_CIA402_FAULT, d.state);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_take_fault(&d, &why));
    TEST_ASSERT_EQUAL_INT(TBM_CIA402_FAULT_STATUSWORD, why);
    for (k = 0; k < 20; ++k) {
        TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)500, 1, &f));
        TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f)); /* never torque in Fault */
        /* an edge: never bit 7 in two RPDOs in a row */
        TEST_ASSERT_FALSE((prev & TBM_CIA402_CW_FAULT_RESET) != 0u && (rpdo_cw(&f) & TBM_CIA402_CW_FAULT_RESET) != 0u);
        prev = rpdo_cw(&f);
        if (rpdo_cw(&f) == TBM_CIA402_CW_FAULT_RESET) {
            resets++;
            TEST_ASSERT_TRUE(k == 0 || (d.resets > 0u));
        } else {
            TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_DISABLE_VOLTAGE, rpdo_cw(&f));
        }
        feed(0x0008u); /* the fault stays */
    }
    /* a rising edge every other RPDO, TBM_CIA402_FAULT_RESETS_MAX in all */
    TEST_ASSERT_EQUAL_INT((int)TBM_CIA402_FAULT_RESETS_MAX, resets);
    TEST_ASSERT_EQUAL_UINT32(TBM_CIA402_FAULT_RESETS_MAX, d.resets);
    TEST_ASSERT_EQUAL_UINT32(1u, d.faults);            /* one episode */
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_take_fault(&d, &why));
    /* the operator's reset allows resets again (and the still-present fault is a new episode) */
    tbm_cia402_clear_faults(&d);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, 0, 1, &f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_FAULT_RESET, rpdo_cw(&f));
    feed(0x0040u); /* reset worked: switch on disabled */
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, 0, 1, &f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_SHUTDOWN, rpdo_cw(&f));
    feed(0x0027u); /* running again: the episode is over */
    TEST_ASSERT_EQUAL_INT(0, d.fault_active);
    TEST_ASSERT_EQUAL_UINT8(TBM_CIA402_FAULT_RESETS_MAX, d.resets_left);
    feed(0x000Fu); /* fault reaction active: a new episode */
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_take_fault(&d, &why));
    TEST_ASSERT_EQUAL_UINT32(2u, d.faults);
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_DISABLE_VOLTAGE, tbm_cia402_next_controlword(&d, 1));
}

static void test_a_silent_drive_goes_unknown_and_gets_no_torque(void)
{
    tbm_can_frame_t f;
    tbm_cia402_fault_t why = TBM_CIA402_FAULT_NONE;
    unsigned k;
    TEST_ASSERT_TRUE(isnan(tbm_cia402_torque_Nm(&d)));
    TEST_ASSERT_TRUE(isnan(tbm_cia402_velocity_rad_s(&d)));
    tbm_cia402_tick(&d); /* no TPDO ever: not a fault episode (it never ran) */
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_take_fault(&d, &why));
    feed(0x0027u);
    tbm_cia402_tick(&d); /* the sample of that TPDO */
    for (k = 0u; k < TBM_CIA402_TPDO_TIMEOUT_SAMPLES - 1u; ++k) {
        tbm_cia402_tick(&d); /* samples without one */
        TEST_ASSERT_EQUAL_INT(TBM_CIA402_OPERATION_ENABLED, d.state);
    }
    tbm_cia402_tick(&d);
    TEST_ASSERT_EQUAL_INT(TBM_CIA402_UNKNOWN, d.state);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_take_fault(&d, &why));
    TEST_ASSERT_EQUAL_INT(TBM_CIA402_FAULT_SILENT, why);
    TEST_ASSERT_TRUE(isnan(tbm_cia402_torque_Nm(&d)));
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)500, 1, &f));
    TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_DISABLE_VOLTAGE, rpdo_cw(&f));
    tbm_cia402_tick(NULL);
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_take_fault(NULL, &why));
}

/* ---- packing ------------------------------------------------------------------------------------- */

static void test_torque_per_mille_rounds_to_nearest_and_saturates_to_the_limits(void)
{
    int c = -1;
    /* 1 per mille = 1.875 N m */
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_torque_to_pm((tbm_real_t)1.875, RATED, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(0, c);
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_torque_to_pm((tbm_real_t)0.93, RATED, 0, 800, &c));   /* 0.496 */
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_torque_to_pm((tbm_real_t)0.95, RATED, 0, 800, &c));   /* 0.507 */
    TEST_ASSERT_EQUAL_INT(-1, tbm_cia402_torque_to_pm((tbm_real_t)-0.95, RATED, -800, 800, &c));
    TEST_ASSERT_EQUAL_INT(533, tbm_cia402_torque_to_pm((tbm_real_t)1000, RATED, 0, 800, &c)); /* 533.3 */
    TEST_ASSERT_EQUAL_INT(0, c);
    TEST_ASSERT_EQUAL_INT(800, tbm_cia402_torque_to_pm((tbm_real_t)1500, RATED, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(0, c);
    /* within half a per mille above the limit: the limit, not a saturation */
    TEST_ASSERT_EQUAL_INT(800, tbm_cia402_torque_to_pm((tbm_real_t)1500.5, RATED, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(0, c);
    TEST_ASSERT_EQUAL_INT(800, tbm_cia402_torque_to_pm((tbm_real_t)1600, RATED, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(1, c);
    TEST_ASSERT_EQUAL_INT(800, tbm_cia402_torque_to_pm((tbm_real_t)1e30, RATED, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(1, c);
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_torque_to_pm((tbm_real_t)-20, RATED, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(1, c);
    TEST_ASSERT_EQUAL_INT(-800, tbm_cia402_torque_to_pm((tbm_real_t)-1e30, RATED, -800, 800, NULL));
    /* not finite: 0, counted */
    c = 0;
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_torque_to_pm((tbm_real_t)NAN, RATED, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(1, c);
    c = 0;
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_torque_to_pm((tbm_real_t)INFINITY, RATED, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(1, c);
    c = 0;
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_torque_to_pm((tbm_real_t)100, (tbm_real_t)NAN, 0, 800, &c));
    TEST_ASSERT_EQUAL_INT(1, c);
    TEST_ASSERT_EQUAL_FLOAT(1500.0f, (float)tbm_cia402_pm_to_Nm(800, RATED));
    TEST_ASSERT_EQUAL_FLOAT(-1.875f, (float)tbm_cia402_pm_to_Nm(-1, RATED));
}

static void test_rpdo_counts_nan_and_saturation_and_never_exceeds_t_max(void)
{
    tbm_can_frame_t f;
    feed(0x0027u);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)NAN, 1, &f));
    TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f));
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_ENABLE_OPERATION, rpdo_cw(&f));
    TEST_ASSERT_EQUAL_UINT32(1u, d.nonfinite);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)5000, 1, &f));
    TEST_ASSERT_EQUAL_INT(800, rpdo_pm(&f));
    TEST_ASSERT_EQUAL_UINT32(1u, d.saturated);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_pack_rpdo(&d, (tbm_real_t)-5000, 1, &f));
    TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&f));
    TEST_ASSERT_EQUAL_UINT32(2u, d.saturated);
    TEST_ASSERT_EQUAL_UINT32(0u, d.refused);
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_pack_rpdo(NULL, 0, 1, &f));
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_pack_rpdo(&d, 0, 1, NULL));
}

/* ---- TPDO ---------------------------------------------------------------------------------------- */

static void test_tpdo_unpacks_torque_and_velocity_and_checks_id_and_length(void)
{
    tbm_can_frame_t f = tpdo(0x21, 0x0027u, -400, -123456);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_on_tpdo(&d, &f));
    TEST_ASSERT_EQUAL_FLOAT(-750.0f, (float)tbm_cia402_torque_Nm(&d));
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, -123.456f, (float)tbm_cia402_velocity_rad_s(&d));
    f = tpdo(0x21, 0x0027u, 32767, 2147483647);
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_on_tpdo(&d, &f));
    TEST_ASSERT_EQUAL_INT(32767, d.torque_pm);
    TEST_ASSERT_EQUAL_INT32(2147483647, d.velocity);
    f = tpdo(0x21, 0x0027u, -32768, (int32_t)(-2147483647 - 1));
    TEST_ASSERT_EQUAL_INT(1, tbm_cia402_on_tpdo(&d, &f));
    TEST_ASSERT_EQUAL_INT(-32768, d.torque_pm);
    TEST_ASSERT_EQUAL_INT32(-2147483647 - 1, d.velocity);
    f = tpdo(0x22, 0x0008u, 0, 0); /* another drive's */
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_on_tpdo(&d, &f));
    f = tpdo(0x21, 0x0008u, 0, 0);
    f.len = 6u; /* our identifier, wrong length: ignored */
    TEST_ASSERT_EQUAL_INT(-1, tbm_cia402_on_tpdo(&d, &f));
    TEST_ASSERT_EQUAL_INT(TBM_CIA402_OPERATION_ENABLED, d.state);
    TEST_ASSERT_EQUAL_UINT32(0u, d.faults);
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_on_tpdo(NULL, &f));
    TEST_ASSERT_EQUAL_INT(0, tbm_cia402_on_tpdo(&d, NULL));
}

/* ---- a bus node with drives = cia402 ----------------------------------------------------------------- */

static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t agent;
static tbm_agent_cache_mem_t cache;
static tbm_bus_node_t node;

static void make_node(int drives, int base)
{
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 1, TBM_MODE_CENTRALIZED));
    s.drives = drives;
    s.drive_node_id_base = base;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&node, &agent, &bs));
    td_nmt_start(&node);
}

static tbm_proto_rx_t watch;      /* a listener: the node's FAULT frames */
static int drive_fault_frames;     /* FAULT DRIVE frames run_sample saw since sample 0 */
static int last_drive_detail;

/* CONFIG, SYNC and MEAS of sample k; returns the RPDOs the node queued (SETPOINT frames counted). */
static int run_sample(uint16_t k, tbm_can_frame_t *rpdo, int *setpoints)
{
    static tbm_proto_tx_t sup; /* the supervisor's counters, from sample 0 on */
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES], f;
    tbm_meas_t m;
    double x[TBM_MAX_NX];
    int count, c, n = 0;
    uint32_t hash;
    if (k == 0u) {
        tbm_proto_tx_init(&sup);
        tbm_proto_rx_init(&watch);
        watch.sync_any = 1u;
        drive_fault_frames = 0;
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &agent.settings, &hash));
    (void)lp_equilibrium(&params, 4.0, 90e3, x);
    lp_measure(N_MOT, x, 90e3, 4.0, &m);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup, k, tbm_proto_config_hash(hash), &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 1000u + k * 10000u));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup, k, k == 0u ? TBM_SYNC_FLAG_RESET : 0u, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 1000u + k * 10000u));
    count = tbm_proto_pack_meas(&sup, TBM_BUS_CLASSIC, k, &m, N_MOT, frames, TBM_PROTO_MAX_FRAMES);
    for (c = 0; c < count; ++c) {
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &frames[c], 1000u + k * 10000u + 10u));
    }
    *setpoints = 0;
    while (tbm_bus_pop(&node, &f)) {
        tbm_msg_t msg;
        if (f.id >= TBM_CIA402_RPDO1_BASE + 0x20u && f.id < TBM_CIA402_RPDO1_BASE + 0x20u + N_MOT) {
            rpdo[n++] = f;
        } else if (f.id == tbm_proto_id(&node.tx, TBM_MSG_SETPOINT, TBM_BUS_CLASSIC, 0)) {
            (*setpoints)++;
        } else if (tbm_proto_decode(&watch, &f, k, &msg) == TBM_RX_OK && msg.type == TBM_MSG_FAULT &&
                   msg.code == TBM_FAULT_DRIVE) {
            drive_fault_frames++;
            last_drive_detail = msg.detail;
        }
    }
    return n;
}

static void test_node_sends_rpdos_instead_of_setpoints_and_reads_tpdos(void)
{
    tbm_can_frame_t rpdo[N_MOT], f;
    uint32_t ids[64];
    int n, sp, i, count, found = 0;
    make_node((int)TBM_DRIVES_CIA402, 0x20);
    TEST_ASSERT_NOT_NULL(tbm_bus_drive(&node, 0));
    TEST_ASSERT_NULL(tbm_bus_drive(&node, N_MOT));
    count = tbm_bus_rx_ids(&node, ids, 64);
    for (i = 0; i < count; ++i) {
        found += ids[i] >= 0x1A0u && ids[i] < 0x1A0u + N_MOT;
    }
    TEST_ASSERT_EQUAL_INT(N_MOT, found);
    n = run_sample(0, rpdo, &sp);
    TEST_ASSERT_EQUAL_INT(N_MOT, n);
    TEST_ASSERT_EQUAL_INT(0, sp);
    for (i = 0; i < N_MOT; ++i) {
        TEST_ASSERT_EQUAL_HEX32(0x220u + (uint32_t)i, rpdo[i].id);
        TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&rpdo[i])); /* no statusword yet: no torque */
        TEST_ASSERT_TRUE(isnan(tbm_bus_drive_torque_Nm(&node, i)));
        f = tpdo(0x20 + i, 0x0027u, (int16_t)(100 + i), 4000 * (i + 1));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 12000u));
        TEST_ASSERT_EQUAL_INT(1, tbm_bus_events(&node)->drive_tpdo);
        TEST_ASSERT_FLOAT_WITHIN(1e-3f, (float)(100 + i) * 1.875f, (float)tbm_bus_drive_torque_Nm(&node, i));
    }
    n = run_sample(1, rpdo, &sp);
    TEST_ASSERT_EQUAL_INT(N_MOT, n);
    for (i = 0; i < N_MOT; ++i) {
        const tbm_real_t want = node.last_setpoint_Nm[i];
        TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_ENABLE_OPERATION, rpdo_cw(&rpdo[i]));
        TEST_ASSERT_TRUE(want > (tbm_real_t)100);
        TEST_ASSERT_INT_WITHIN(1, (int)(want / (tbm_real_t)1.875 + (tbm_real_t)0.5), rpdo_pm(&rpdo[i]));
    }
    /* a drive fault: FAULT DRIVE with the motor and the reason */
    f = tpdo(0x22, 0x0008u, 0, 0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 22000u));
    TEST_ASSERT_EQUAL_INT(3, tbm_bus_events(&node)->drive_fault);
    TEST_ASSERT_TRUE(tbm_bus_pop(&node, &f));
    {
        tbm_proto_rx_t rx;
        tbm_msg_t msg;
        tbm_proto_rx_init(&rx);
        rx.sync_any = 1u;
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &f, 1u, &msg));
        TEST_ASSERT_EQUAL_INT(TBM_MSG_FAULT, msg.type);
        TEST_ASSERT_EQUAL_INT(TBM_FAULT_DRIVE, msg.code);
        TEST_ASSERT_EQUAL_INT((2 << 8) | TBM_CIA402_FAULT_STATUSWORD, msg.detail);
    }
}

/* 0x606C as the pinion speed: an own motor's omega_p is its drive's velocity actual value (motor
 * shaft) over the reducer ratio q_i once a TPDO is current, MEAS's before the first TPDO. */
static void test_node_takes_the_pinion_speeds_from_0x606c(void)
{
    tbm_can_frame_t rpdo[N_MOT], f;
    tbm_agent_info_t info;
    tbm_meas_t m;
    double x[TBM_MAX_NX];
    int32_t vel[N_MOT];
    int sp, i;
    make_node((int)TBM_DRIVES_CIA402, 0x20);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_info(&agent, &info));
    TEST_ASSERT_EQUAL_INT(N_MOT, info.n_own);
    (void)lp_equilibrium(&params, 4.0, 90e3, x);
    lp_measure(N_MOT, x, 90e3, 4.0, &m);
    (void)run_sample(0, rpdo, &sp);
    for (i = 0; i < N_MOT; ++i) {
        const int mo = info.own_motor[i];
        TEST_ASSERT_EQUAL_FLOAT((float)m.omega_p_rad_s[mo], (float)node.m.omega_p_rad_s[mo]);
        TEST_ASSERT_FLOAT_WITHIN(1e-3f, (float)params.motor[mo].q, (float)info.q[mo]);
        /* the drive reports its motor 1 % + i % faster than MEAS's pinion speed times q */
        vel[i] = (int32_t)lround((1.01 + 0.01 * i) * (double)m.omega_p_rad_s[mo] * (double)info.q[mo] /
                                 TBM_CIA402_VELOCITY_UNIT_RAD_S);
        f = tpdo(0x20 + mo, 0x0027u, 0, vel[i]);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 12000u));
    }
    (void)run_sample(1, rpdo, &sp);
    for (i = 0; i < N_MOT; ++i) {
        const int mo = info.own_motor[i];
        const double want = (double)vel[i] * TBM_CIA402_VELOCITY_UNIT_RAD_S / (double)info.q[mo];
        TEST_ASSERT_FLOAT_WITHIN((float)(1e-5 * want), (float)want, (float)node.m.omega_p_rad_s[mo]);
        TEST_ASSERT_TRUE(fabs((double)node.m.omega_p_rad_s[mo] - (double)m.omega_p_rad_s[mo]) >
                         0.005 * (double)m.omega_p_rad_s[mo]);
    }
}

/* A drive whose TPDO stops: after TBM_CIA402_TPDO_TIMEOUT_SAMPLES samples the node sends FAULT
 * DRIVE (SILENT) once and no torque to it; the others keep theirs. */
static void test_node_reports_a_silent_drive_and_stops_its_torque(void)
{
    tbm_can_frame_t rpdo[N_MOT], f;
    int sp, i;
    uint16_t k;
    make_node((int)TBM_DRIVES_CIA402, 0x20);
    (void)run_sample(0, rpdo, &sp);
    for (k = 1u; k <= 2u + TBM_CIA402_TPDO_TIMEOUT_SAMPLES; ++k) {
        for (i = 0; i < N_MOT; ++i) {
            if (i == 1 && k > 1u) {
                continue; /* motor 2's drive falls silent after sample 1 */
            }
            f = tpdo(0x20 + i, 0x0027u, 0, 0);
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 1000u + k * 10000u - 100u));
        }
        TEST_ASSERT_EQUAL_INT(N_MOT, run_sample(k, rpdo, &sp));
        if (k >= 1u + TBM_CIA402_TPDO_TIMEOUT_SAMPLES) {
            TEST_ASSERT_EQUAL_INT(TBM_CIA402_UNKNOWN, node.drive[1].state);
            TEST_ASSERT_EQUAL_INT(0, rpdo_pm(&rpdo[1]));
        } else {
            TEST_ASSERT_TRUE(rpdo_pm(&rpdo[1]) > 0);
        }
        TEST_ASSERT_TRUE(rpdo_pm(&rpdo[0]) > 0);
    }
    TEST_ASSERT_EQUAL_INT(1, drive_fault_frames); /* once per episode */
    TEST_ASSERT_EQUAL_INT((1 << 8) | TBM_CIA402_FAULT_SILENT, last_drive_detail);
    TEST_ASSERT_EQUAL_UINT32(0u, node.drive[0].faults);
}

/* A drive that stays in Fault: the node gives up after TBM_CIA402_FAULT_RESETS_MAX resets; a RESET
 * frame with a reason (the operator's) allows them again. */
static void test_node_fault_resets_end_and_a_reset_frame_allows_them_again(void)
{
    tbm_can_frame_t rpdo[N_MOT], f;
    tbm_proto_tx_t sup;
    int sp, resets = 0;
    uint16_t k;
    make_node((int)TBM_DRIVES_CIA402, 0x20);
    (void)run_sample(0, rpdo, &sp);
    for (k = 1u; k < 12u; ++k) {
        f = tpdo(0x20, 0x0008u, 0, 0); /* motor 1's drive: Fault, every sample */
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 1000u + k * 10000u - 100u));
        (void)run_sample(k, rpdo, &sp);
        resets += (rpdo_cw(&rpdo[0]) & TBM_CIA402_CW_FAULT_RESET) != 0u;
    }
    TEST_ASSERT_EQUAL_INT((int)TBM_CIA402_FAULT_RESETS_MAX, resets);
    TEST_ASSERT_EQUAL_INT(1, drive_fault_frames);
    tbm_proto_tx_init(&sup);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_reset(&sup, 12u, TBM_RESET_OPERATOR, 0u, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 1000u + 12u * 10000u - 200u));
    f = tpdo(0x20, 0x0008u, 0, 0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&node, &f, 1000u + 12u * 10000u - 100u));
    (void)run_sample(12u, rpdo, &sp);
    TEST_ASSERT_EQUAL_HEX16(TBM_CIA402_CW_FAULT_RESET, rpdo_cw(&rpdo[0]));
    TEST_ASSERT_EQUAL_INT(2, drive_fault_frames); /* still faulted after the reset: a new episode */
}

static void test_native_node_keeps_setpoints_and_cia402_settings_are_checked(void)
{
    tbm_can_frame_t rpdo[N_MOT];
    tbm_agent_settings_t s;
    tbm_bus_settings_t bs;
    uint32_t h_native, h_native2, h_cia, h_cia2;
    int sp;
    make_node((int)TBM_DRIVES_NATIVE, 0x20);
    TEST_ASSERT_NULL(tbm_bus_drive(&node, 0));
    TEST_ASSERT_TRUE(isnan(tbm_bus_drive_torque_Nm(&node, 0)));
    TEST_ASSERT_EQUAL_INT(0, run_sample(0, rpdo, &sp));
    TEST_ASSERT_EQUAL_INT(tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_SETPOINT, N_MOT), sp);
    /* node-IDs past 127 are refused */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 1, TBM_MODE_CENTRALIZED));
    s.drives = (int)TBM_DRIVES_CIA402;
    s.drive_node_id_base = 125;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    tbm_bus_settings_default(&bs);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&node, &agent, &bs));
    s.drive_node_id_base = 124;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&node, &agent, &bs));
    TEST_ASSERT_EQUAL_INT(124, node.tx.plan.drive_node_id);
    TEST_ASSERT_EQUAL_INT(N_MOT, node.tx.plan.n_drives);
    TEST_ASSERT_EQUAL_HEX32(0x200u + 124u + 2u, tbm_idplan_drive_id(&node.tx.plan, 2, 0));
    TEST_ASSERT_EQUAL_HEX32(0x180u + 124u + 2u, tbm_idplan_drive_id(&node.tx.plan, 2, 1));
    TEST_ASSERT_EQUAL_HEX32(0u, tbm_idplan_drive_id(&node.tx.plan, N_MOT, 1));
    /* CANOPEN: no drive on the node-ID of the supervisor (1) or an agent (2: agent 0) */
    s.drive_node_id_base = 2;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&node, &agent, &bs));
    s.drive_node_id_base = 1;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&node, &agent, &bs));
    /* bases that keep the drives' PDOs off the plan's identifiers: the node-IDs still may not be shared
     * (heartbeat and EMCY COB-IDs, the SDO server) */
    s.can_base_fault = 0x500; /* the agents' FAULT on RPDO4 of their node-ID, off TPDO1 */
    s.drive_node_id_base = 2;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&node, &agent, &bs));
    s.drive_node_id_base = 3; /* drives 3..6 beside agent 0 (node 2): fine */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&node, &agent, &bs));
    s.can_base_fault = 0;
    s.can_base_trip = 0x480;   /* the supervisor off its TPDO1 and RPDO1 */
    s.can_base_config = 0x400;
    s.drive_node_id_base = 1;
    s.can_node_id = 1 + N_MOT;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&node, &agent, &bs));
    s.can_supervisor_node_id = 2 + N_MOT; /* drives 1..4, agent 5, supervisor 6 */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&node, &agent, &bs));
    s.can_base_trip = 0;
    s.can_base_config = 0;
    s.can_supervisor_node_id = 1;
    s.can_node_id = 3 + N_MOT; /* the agent above the drives 3..3+N_MOT-1: fine */
    s.drive_node_id_base = 3;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&node, &agent, &bs));
    s.can_node_id = 2 + N_MOT; /* agent 0 on the last drive's node-ID */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&node, &agent, &bs));
    /* LEGACY: the drives' PDOs must miss the plan's identifiers: TPDO1 0x180 + 64 is MEAS_FD (0x1C0) */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 1, TBM_MODE_CENTRALIZED));
    s.drives = (int)TBM_DRIVES_CIA402;
    s.can_profile = (int)TBM_CAN_PROFILE_LEGACY;
    s.drive_node_id_base = 64 - (N_MOT - 1);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&node, &agent, &bs));
    s.drive_node_id_base = 64 - N_MOT;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&node, &agent, &bs));
    s.drive_node_id_base = 1; /* legacy: node-IDs are not the agents' offsets; RPDO1 0x201.. misses SEQ_0 0x200 */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agent, &cache, 0, &params, &s, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&node, &agent, &bs));
    /* the configuration hash: drive settings count with cia402 only */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&s, N_MOT, 1, TBM_MODE_CENTRALIZED));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h_native));
    s.drive_node_id_base = 40;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h_native2));
    TEST_ASSERT_EQUAL_HEX32(h_native, h_native2);
    s.drives = (int)TBM_DRIVES_CIA402;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h_cia));
    TEST_ASSERT_TRUE(h_cia != h_native);
    s.drive_node_id_base = 41;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h_cia2));
    TEST_ASSERT_TRUE(h_cia2 != h_cia);
    s.drive_rated_torque_mNm = 2000000;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &s, &h_cia));
    TEST_ASSERT_TRUE(h_cia2 != h_cia);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_cob_ids_follow_the_predefined_connection_set);
    RUN_TEST(test_init_checks_node_id_rated_torque_and_limits);
    RUN_TEST(test_statusword_decodes_every_state_and_ignores_the_other_bits);
    RUN_TEST(test_controller_walks_the_drive_to_operation_enabled);
    RUN_TEST(test_leaving_operation_enabled_uncommanded_is_a_fault);
    RUN_TEST(test_fault_resets_are_edges_limited_per_episode_and_reported_once);
    RUN_TEST(test_a_silent_drive_goes_unknown_and_gets_no_torque);
    RUN_TEST(test_torque_per_mille_rounds_to_nearest_and_saturates_to_the_limits);
    RUN_TEST(test_rpdo_counts_nan_and_saturation_and_never_exceeds_t_max);
    RUN_TEST(test_tpdo_unpacks_torque_and_velocity_and_checks_id_and_length);
    RUN_TEST(test_node_sends_rpdos_instead_of_setpoints_and_reads_tpdos);
    RUN_TEST(test_node_takes_the_pinion_speeds_from_0x606c);
    RUN_TEST(test_node_reports_a_silent_drive_and_stops_its_torque);
    RUN_TEST(test_node_fault_resets_end_and_a_reset_frame_allows_them_again);
    RUN_TEST(test_native_node_keeps_setpoints_and_cia402_settings_are_checked);
    return UNITY_END();
}

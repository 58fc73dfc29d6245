/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of the safety rules of a bus node (tbm_bus.h, docs/safety.md): the SYNC watchdog and
 * its stop ramp, timeouts derived from the SYNC period and refused when they do not fit, SYNC
 * jumps that must be confirmed (one far-future SYNC never blinds a node), a dead agent that the
 * live ones detect and stop waiting for (and that rejoins), the latched trip and its RESET, FAULT
 * frames of other nodes counted, and every fault code emitted where it belongs.
 *
 * The test is the supervisor and the bus: it sends CONFIG, SYNC and MEAS at the sample clock
 * k Ts, passes every frame a node queues to the other live nodes, and polls the nodes at their
 * deadlines (tbm_bus_next_deadline) until the next SYNC, as the port's loop does.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "unity.h"
#include "tbm_test_bus.h"
#include "linear_plant.h"
#include "tbm/tbm.h"
/* White box, for one test: a NaN in the agent's model makes its QP non-finite. */
#include "../../firmware/src/tbm_agent_impl.h"

#define N_MOT 4
#define MAX_NODES 4
#define TS_US 10000u
#define T0_US 1000u      /* the clock's value at sample 0 */
#define W0 4.0           /* rad/s */
#define LOAD 90e3        /* N m */

static tbm_params_t params;
static tbm_agent_build_t build;
static tbm_agent_t agents[MAX_NODES];
static tbm_agent_cache_mem_t caches[MAX_NODES];
static tbm_bus_node_t nodes[MAX_NODES];
static tbm_agent_settings_t settings;
static tbm_bus_settings_t bus_settings;
static tbm_model_t plant;
static tbm_model_work_t plant_work;
static uint32_t hash;
static int M;
static int live[MAX_NODES];
static tbm_proto_tx_t sup_tx;
static tbm_proto_rx_t sup_rx;          /* the supervisor / drives, listening to every node */
static uint32_t now_us;
static int tpdo_on;                    /* 1: the drives send their TPDO1 (tpdo_pm) before each SYNC */
static int16_t tpdo_pm[N_MOT];         /* each drive's actual torque 0x6077, per mille of 1875 N m */
static uint16_t tpdo_sw[N_MOT];        /* each drive's statusword 0x6041 (0x37: Operation enabled) */
static double tpdo_dv[N_MOT];          /* added to the measured motor speed in 0x606C, rad/s */

/* What the supervisor saw in one sample. */
typedef struct {
    int setpoints[MAX_NODES];           /* SETPOINT groups per agent (chunk 0 frames) */
    int seqs[MAX_NODES];                /* SEQ frames per agent */
    tbm_real_t torque[N_MOT];           /* last setpoint per motor */
    int faults[MAX_NODES][TBM_FAULT_CODE_COUNT_];
    int fault_detail[MAX_NODES][TBM_FAULT_CODE_COUNT_];
    int fault_sample[MAX_NODES][TBM_FAULT_CODE_COUNT_];
    int trips[MAX_NODES];
} seen_t;

void setUp(void)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_params_default(&params, N_MOT));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_model_build(&plant, &params, 0.01, &plant_work));
}
void tearDown(void) {}

static void make_node(int i)
{
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_init(&agents[i], &caches[i], i, &params, &settings, &build));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[i], &agents[i], &bus_settings));
    td_nmt_start(&nodes[i]);
    live[i] = 1;
}

static void make_nodes(int n_agents, tbm_mode_t mode)
{
    int i;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_settings_default(&settings, N_MOT, n_agents, mode));
    settings.can_heartbeat_ms = 0; /* the timing tests count every frame and deadline (test_canopen.c: the heartbeat) */
    M = settings.n_agents;
    tbm_bus_settings_default(&bus_settings);
    for (i = 0; i < M; ++i) {
        make_node(i);
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &settings, &hash));
    hash = tbm_proto_config_hash(hash);
    tbm_proto_tx_init(&sup_tx);
    tbm_proto_rx_init(&sup_rx);
    now_us = T0_US;
    tpdo_on = 0;
}

static void observe(const tbm_can_frame_t *f, uint16_t k, seen_t *s)
{
    tbm_msg_t msg;
    const int own = N_MOT / M;
    int i;
    /* k - 1: a setpoint a SYNC made late still counts for the drives */
    if (tbm_proto_decode(&sup_rx, f, (uint16_t)(k - 1u), &msg) != TBM_RX_OK) {
        return;
    }
    if (msg.type == TBM_MSG_SEQ && msg.source < MAX_NODES) {
        s->seqs[msg.source]++;
    }
    if (msg.type == TBM_MSG_SETPOINT && msg.source < MAX_NODES) {
        if (msg.chunk == 0u) {
            s->setpoints[msg.source]++;
        }
        for (i = 0; i < TBM_PROTO_VALUES_CLASSIC && (int)msg.chunk * TBM_PROTO_VALUES_CLASSIC + i < own; ++i) {
            s->torque[msg.source * own + (int)msg.chunk * TBM_PROTO_VALUES_CLASSIC + i] = msg.values[i];
        }
    } else if ((msg.type == TBM_MSG_FAULT || msg.type == TBM_MSG_TRIP) && msg.source < MAX_NODES &&
               msg.code < TBM_FAULT_CODE_COUNT_) {
        if (msg.type == TBM_MSG_TRIP) {
            s->trips[msg.source]++;
        }
        s->faults[msg.source][msg.code]++;
        s->fault_detail[msg.source][msg.code] = msg.detail;
        s->fault_sample[msg.source][msg.code] = msg.sample;
    }
}

/* Every frame queued by the live nodes goes to the other live nodes (and to the supervisor). */
static int pump(uint16_t k, seen_t *s)
{
    tbm_can_frame_t f;
    int i, j, moved = 0, again = 1;
    while (again) {
        again = 0;
        for (i = 0; i < M; ++i) {
            while (live[i] && tbm_bus_pop(&nodes[i], &f)) {
                again = moved = 1;
                observe(&f, k, s);
                for (j = 0; j < M; ++j) {
                    if (j != i && live[j]) {
                        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[j], &f, now_us));
                    }
                }
                now_us += 10u; /* about a frame on the wire */
            }
        }
    }
    return moved;
}

static void to_live(const tbm_can_frame_t *f, uint16_t k, seen_t *s)
{
    int i;
    observe(f, k, s);
    for (i = 0; i < M; ++i) {
        if (live[i]) {
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[i], f, now_us));
        }
    }
    now_us += 10u;
}

/* Poll the live nodes at their deadlines until `until_us` (exclusive). */
static void run_clock(uint16_t k, uint32_t until_us, seen_t *s)
{
    int i, guard;
    for (guard = 0; guard < 100000; ++guard) {
        uint32_t d = 0xFFFFFFFFu;
        (void)pump(k, s);
        for (i = 0; i < M; ++i) {
            if (live[i]) {
                const uint32_t di = tbm_bus_next_deadline(&nodes[i], now_us);
                d = di < d ? di : d;
            }
        }
        if (d == 0xFFFFFFFFu || (uint32_t)(until_us - now_us) <= d || (int32_t)(until_us - now_us) <= 0) {
            now_us = until_us;
            return;
        }
        now_us += d;
        for (i = 0; i < M; ++i) {
            if (live[i]) {
                TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[i], now_us));
            }
        }
    }
    TEST_FAIL_MESSAGE("the clock did not reach the next sample");
}

/* Sample k: CONFIG (k % period == 0), SYNC, MEAS at k Ts; then the bus until (k + 1) Ts. */
static void sample(uint16_t k, const tbm_meas_t *m, seen_t *s)
{
    tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
    int count, c;
    memset(s, 0, sizeof(*s));
    now_us = T0_US + (uint32_t)k * TS_US;
    if (k % TBM_PROTO_CONFIG_PERIOD == 0u) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, k, hash, &frames[0]));
        to_live(&frames[0], k, s);
    }
    for (c = 0; tpdo_on && c < N_MOT; ++c) {
        /* drive c's TPDO1: its statusword, the actual torque, the motor speed of the measurement
         * (+ tpdo_dv) in 0.001 rad/s */
        const double v = ((double)m->omega_p_rad_s[c] + tpdo_dv[c]) / TBM_CIA402_VELOCITY_UNIT_RAD_S;
        const uint32_t vu = (uint32_t)(int32_t)(v < 0.0 ? v - 0.5 : v + 0.5);
        memset(&frames[0], 0, sizeof(frames[0]));
        frames[0].id = tbm_cia402_tpdo_id(settings.drive_node_id_base + c);
        frames[0].len = (uint8_t)TBM_CIA402_TPDO_LEN;
        frames[0].data[0] = (uint8_t)(tpdo_sw[c] & 0xFFu);
        frames[0].data[1] = (uint8_t)(tpdo_sw[c] >> 8);
        frames[0].data[2] = (uint8_t)((uint16_t)tpdo_pm[c] & 0xFFu);
        frames[0].data[3] = (uint8_t)((uint16_t)tpdo_pm[c] >> 8);
        frames[0].data[4] = (uint8_t)(vu & 0xFFu);
        frames[0].data[5] = (uint8_t)((vu >> 8) & 0xFFu);
        frames[0].data[6] = (uint8_t)((vu >> 16) & 0xFFu);
        frames[0].data[7] = (uint8_t)(vu >> 24);
        to_live(&frames[0], k, s);
    }
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, k, k == 0u ? TBM_SYNC_FLAG_RESET : 0u, &frames[0]));
    to_live(&frames[0], k, s);
    count = tbm_proto_pack_meas(&sup_tx, TBM_BUS_CLASSIC, k, m, N_MOT, frames, TBM_PROTO_MAX_FRAMES);
    TEST_ASSERT_TRUE(count > 0);
    for (c = 0; c < count; ++c) {
        to_live(&frames[c], k, s);
    }
    run_clock(k, T0_US + ((uint32_t)k + 1u) * TS_US, s);
}

static void equilibrium_meas(tbm_meas_t *m, double ref)
{
    double x[TBM_MAX_NX];
    (void)lp_equilibrium(&params, W0, LOAD, x);
    lp_measure(N_MOT, x, LOAD, ref, m);
}

static void send_sup(const tbm_can_frame_t *f, seen_t *s)
{
    to_live(f, 0, s);
    (void)pump(0, s);
}

/* ---- timing ------------------------------------------------------------------------------------ */

/* Timeouts 0 are derived from the SYNC period P, p_max and M (tbm_bus.h); timeouts that cannot end
 * a sample before the next SYNC are refused with TBM_ERR_TIMING, exactly at the boundary. */
static void test_timeouts_are_derived_and_must_fit_in_the_sync_period(void)
{
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    TEST_ASSERT_EQUAL_UINT32(TS_US, nodes[0].set.sync_period_us);
    TEST_ASSERT_EQUAL_UINT32(TS_US / 4u, nodes[0].set.meas_timeout_us);
    TEST_ASSERT_EQUAL_UINT32(TS_US / (2u * 3u * 2u), nodes[0].set.step_timeout_us);
    TEST_ASSERT_EQUAL_UINT32(3u * TS_US, nodes[0].watchdog_us);
    /* meas + 2 p_max step = P fits; one microsecond more does not */
    bus_settings.meas_timeout_us = 4000u;
    bus_settings.step_timeout_us = 1000u;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    bus_settings.meas_timeout_us = 4001u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_TIMING, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    bus_settings.meas_timeout_us = 0u; /* derived: 2500 + 6 x 1000 fits */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    bus_settings.step_timeout_us = 1251u; /* 2500 + 6 x 1251 > 10000 */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_TIMING, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    /* the old defaults (20 ms each) never fit in Ts = 10 ms */
    bus_settings.meas_timeout_us = 20000u;
    bus_settings.step_timeout_us = 20000u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_TIMING, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    /* ... but do in a SYNC period of 140 ms (a lockstep supervisor) */
    bus_settings.sync_period_us = 140000u;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    TEST_ASSERT_EQUAL_UINT32(3u * 140000u, nodes[0].watchdog_us);
    /* settings out of range */
    tbm_bus_settings_default(&bus_settings);
    bus_settings.sync_watchdog = 0u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    bus_settings.sync_watchdog = TBM_BUS_SYNC_WATCHDOG_MAX + 1u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    tbm_bus_settings_default(&bus_settings);
    bus_settings.stop_time_us = 0u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    tbm_bus_settings_default(&bus_settings);
    bus_settings.sync_period_us = TBM_BUS_TIMEOUT_MAX_US + 1u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
}

/* Without exchanges (decentralized) only the measurement timeout has to fit. */
static void test_decentralized_timing_needs_only_the_measurements(void)
{
    make_nodes(2, TBM_MODE_DECENTRALIZED);
    bus_settings.meas_timeout_us = TS_US;
    bus_settings.step_timeout_us = TS_US;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
    bus_settings.meas_timeout_us = TS_US + 1u;
    TEST_ASSERT_EQUAL_INT(TBM_ERR_TIMING, tbm_bus_init(&nodes[0], &agents[0], &bus_settings));
}

/* ---- SYNC watchdog ------------------------------------------------------------------------------ */

/* No SYNC for 3 Ts: FAULT SYNC_TIMEOUT exactly at the deadline the node announced, then the stop
 * ramp from the last setpoints to 0 within 1 s, one SETPOINT per period, and 0 after it; the next
 * valid SYNC (and only a valid one) resumes the control. */
static void test_sync_watchdog_stops_with_a_ramp_and_a_valid_sync_resumes(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_real_t last[N_MOT];
    uint32_t t_sync, d, t;
    int k, i, ramp_frames = 0;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    equilibrium_meas(&m, W0);
    for (k = 0; k < 5; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[1]);
    }
    memcpy(last, s.torque, sizeof(last));
    TEST_ASSERT_TRUE(last[0] > 100.0f);
    t_sync = nodes[0].last_sync_us; /* SYNC 4 */
    d = tbm_bus_next_deadline(&nodes[0], now_us);
    TEST_ASSERT_EQUAL_UINT32(3u * TS_US - (now_us - t_sync), d);
    /* one microsecond before: nothing */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], t_sync + 3u * TS_US - 1u));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    memset(&s, 0, sizeof(s));
    TEST_ASSERT_EQUAL_INT(0, pump(5, &s));
    /* at the deadline: FAULT and the first ramp setpoint (the last one: the ramp starts there) */
    t = t_sync + 3u * TS_US;
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], t));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_SYNC_LOSS, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_SYNC_LOSS, tbm_bus_events(&nodes[0])->stop_started);
    live[1] = 0; /* node 0 alone from here */
    (void)pump(5, &s);
    TEST_ASSERT_EQUAL_INT(1, s.faults[0][TBM_FAULT_SYNC_TIMEOUT]);
    TEST_ASSERT_EQUAL_INT(3, s.fault_detail[0][TBM_FAULT_SYNC_TIMEOUT]);
    TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
    TEST_ASSERT_FLOAT_WITHIN(0.05f, last[0], s.torque[0]);
    /* the ramp: a setpoint every period, linear to 0 in 1 s */
    TEST_ASSERT_EQUAL_UINT32(TS_US, tbm_bus_next_deadline(&nodes[0], t));
    for (i = 1; i <= 120; ++i) {
        memset(&s, 0, sizeof(s));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], t + (uint32_t)i * TS_US - 1u));
        TEST_ASSERT_EQUAL_INT(0, pump(5, &s));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], t + (uint32_t)i * TS_US));
        (void)pump(5, &s);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
        ramp_frames++;
        {
            const double left = i >= 100 ? 0.0 : 1.0 - (double)i / 100.0;
            TEST_ASSERT_DOUBLE_WITHIN(0.1, (double)last[0] * left, (double)s.torque[0]);
            TEST_ASSERT_DOUBLE_WITHIN(0.1, (double)last[1] * left, (double)s.torque[1]);
        }
    }
    TEST_ASSERT_EQUAL_INT(120, ramp_frames);
    TEST_ASSERT_TRUE(s.torque[0] == 0.0f);
    /* a past SYNC does not resume */
    now_us = t + 121u * TS_US;
    {
        tbm_can_frame_t f;
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, 2, 0u, &f));
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, now_us));
        TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_SYNC_LOSS, tbm_bus_stop_state(&nodes[0]));
    }
    /* a valid SYNC does (node 1 is back too), with a bumpless restart: one sample holding where
     * the drives are (0), then control from there */
    live[1] = 1;
    sample(10, &m, &s);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
    TEST_ASSERT_TRUE(s.torque[0] == 0.0f);
    for (k = 11; k < 60; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
    }
    TEST_ASSERT_TRUE(s.torque[0] > 100.0f);
}

/* Before the first SYNC (and while the configuration is not confirmed) the watchdog is off. */
static void test_watchdog_waits_for_the_first_sync(void)
{
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    TEST_ASSERT_EQUAL_UINT32(0xFFFFFFFFu, tbm_bus_next_deadline(&nodes[0], 5000000u));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], 5000000u));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(0, nodes[0].out_count);
}

/* ---- SYNC jumps ---------------------------------------------------------------------------------- */

/* One valid SYNC 32767 samples ahead is rejected and the genuine SYNCs go on (it used to make
 * every node reject them for 32767 samples); a renumbering is accepted after 3 consistent SYNCs. */
static void test_one_far_future_sync_never_blinds_a_node(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_can_frame_t f;
    int k;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    equilibrium_meas(&m, W0);
    for (k = 0; k < 100; ++k) {
        sample((uint16_t)k, &m, &s);
    }
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, (uint16_t)(99 + 32767), 0u, &f));
    to_live(&f, 99, &s);
    TEST_ASSERT_EQUAL_UINT16(99, nodes[0].sample);
    TEST_ASSERT_EQUAL_UINT16(99, nodes[1].sample);
    for (k = 100; k < 110; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[1]);
        TEST_ASSERT_EQUAL_UINT16(k, nodes[0].sample);
    }
    /* a supervisor that really renumbers: the third consistent SYNC is taken */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, 5000, 0u, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, now_us));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, 5001, 0u, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, now_us));
    TEST_ASSERT_EQUAL_UINT16(109, nodes[0].sample);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, 5002, 0u, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, now_us));
    TEST_ASSERT_EQUAL_UINT16(5002, nodes[0].sample);
}

/* The receiver's rule (tbm_proto.h rule 7) frame by frame. */
static void test_sync_window_and_confirmation(void)
{
    tbm_proto_tx_t tx;
    tbm_proto_rx_t rx;
    tbm_can_frame_t f;
    tbm_proto_tx_init(&tx);
    tbm_proto_rx_init(&rx);
#define SYNC_AT(s, flags, cur) \
    (TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&tx, (s), (flags), &f)), tbm_proto_decode(&rx, &f, (cur), NULL))
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, SYNC_AT(11, 0u, 10));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, SYNC_AT(10 + TBM_PROTO_SYNC_MAX_GAP, 0u, 10));     /* SYNCs lost */
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(10 + TBM_PROTO_SYNC_MAX_GAP + 1, 0u, 10));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(10, 0u, 10));
    /* a jump interrupted by a genuine SYNC starts over */
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(900, 0u, 10));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(901, 0u, 10));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, SYNC_AT(11, 0u, 10));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(902, 0u, 11));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(903, 0u, 11));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, SYNC_AT(904, 0u, 11));
    /* a repeat of the current SYNC neither counts for a jump nor interrupts it */
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(950, 0u, 904));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(951, 0u, 904));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(904, 0u, 904));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, SYNC_AT(952, 0u, 904));
    /* inconsistent jumps never confirm */
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(3000, 0u, 952));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(7000, 0u, 952));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(20000, 0u, 952));
    /* backward renumbering (a restarted supervisor without Reset) after 3 */
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(0, 0u, 952));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(1, 0u, 952));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, SYNC_AT(2, 0u, 952));
    /* Reset: at once, whatever the sample; sync_any: the first SYNC of a node */
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, SYNC_AT(30000, TBM_SYNC_FLAG_RESET, 2));
    rx.sync_any = 1u;
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, SYNC_AT(12345, 0u, 2));
    TEST_ASSERT_EQUAL_UINT8(0u, rx.sync_any);
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, SYNC_AT(12345, 0u, 12345));
#undef SYNC_AT
}

/* A node that joins late takes the numbering of its first SYNC (no confirmation needed). */
static void test_first_sync_of_a_node_takes_any_sample(void)
{
    tbm_meas_t m;
    seen_t s;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    equilibrium_meas(&m, W0);
    sample(700, &m, &s); /* 700 % 100 == 0: CONFIG too */
    TEST_ASSERT_EQUAL_UINT16(700, nodes[0].sample);
    TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
}

/* ---- a dead agent -------------------------------------------------------------------------------- */

/* The closed loop over the bus, agent 2 (id 1) killed at sample 50 and restarted at sample 150 (it
 * joins at the next CONFIG, sample 200): agent 1 sends a setpoint every sample, says within 2
 * samples that agent 2 is silent (once), then stops waiting for it (no more timeouts), and takes
 * it back without a torque bump. The dead agent's drives drop its stale setpoint (0 N m). */
static void test_dead_agent_the_others_go_on_and_it_rejoins(void)
{
    double x[TBM_MAX_NX];
    tbm_meas_t m;
    seen_t s;
    tbm_real_t T[N_MOT];
    double total_before = 0.0, bump = 0.0, step_max_alive = 0.0, omega_degraded = 0.0, T_degraded = 0.0;
    tbm_real_t T_before[N_MOT] = {0};
    int k, i, silent_faults = 0, silent_at = -1, timeouts_while_absent = 0, rejoined_at = -1;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    (void)lp_equilibrium(&params, W0, LOAD, x);
    for (k = 0; k < 250; ++k) {
        double total = 0.0;
        if (k == 50) {
            live[1] = 0;
        }
        if (k == 150) {
            make_node(1); /* a new process: off until the next CONFIG */
        }
        lp_measure(N_MOT, x, LOAD, k < 20 ? W0 : W0 + 0.2, &m);
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT_MESSAGE(1, s.setpoints[0], "agent 1 missed a sample");
        silent_faults += s.faults[0][TBM_FAULT_AGENT_SILENT];
        if (s.faults[0][TBM_FAULT_AGENT_SILENT] > 0 && silent_at < 0) {
            silent_at = s.fault_sample[0][TBM_FAULT_AGENT_SILENT];
            TEST_ASSERT_EQUAL_INT(1, s.fault_detail[0][TBM_FAULT_AGENT_SILENT]);
        }
        if (k >= 53 && k < 200) {
            const int off = nodes[0].info.agent_offset[1];
            TEST_ASSERT_TRUE(tbm_bus_agent_absent(&nodes[0], 1));
            /* its motors count as 0 N m (its drives dropped the stale setpoint) */
            TEST_ASSERT_TRUE(nodes[0].U[off] == 0.0f && nodes[0].U[nodes[0].info.agent_offset[2] - 1] == 0.0f);
            timeouts_while_absent += s.faults[0][TBM_FAULT_UPSTREAM_TIMEOUT];
            /* and leave the sharing mean: their run-time limits at agent 1 are 0 */
            {
                tbm_real_t lim[N_MOT];
                TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_limits(&agents[0], lim));
                TEST_ASSERT_TRUE(lim[0] == 1500.0f && lim[1] == 1500.0f && lim[2] == 0.0f && lim[3] == 0.0f);
            }
        }
        if (k == 210) {
            tbm_real_t lim[N_MOT];
            TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_limits(&agents[0], lim));
            TEST_ASSERT_TRUE(lim[2] == 1500.0f && lim[3] == 1500.0f); /* back as before */
        }
        if (rejoined_at < 0 && k >= 200 && !tbm_bus_agent_absent(&nodes[0], 1)) {
            rejoined_at = k;
        }
        /* the drives: agent 1's setpoints; agent 2's while alive, else 0 (stale setpoint dropped) */
        for (i = 0; i < N_MOT; ++i) {
            const int owner = i / (N_MOT / M);
            T[i] = (owner == 1 && (!live[1] || s.setpoints[1] == 0)) ? (tbm_real_t)0 : s.torque[i];
            total += (double)T[i];
            TEST_ASSERT_TRUE(T[i] >= 0.0f && T[i] <= 1500.05f);
        }
        if (k > 60 && k < 200) {
            if (fabs(total - total_before) > step_max_alive) {
                step_max_alive = fabs(total - total_before);
            }
        }
        for (i = 0; i < N_MOT && k >= 200 && k < 215; ++i) {
            const double d = fabs((double)T[i] - (double)T_before[i]);
            bump = d > bump ? d : bump;
        }
        if (k == 199) {
            omega_degraded = (double)m.omega_m_rad_s;
            T_degraded = (double)T[0];
        }
        total_before = total;
        memcpy(T_before, T, sizeof(T));
        lp_step(&plant, x, T, LOAD);
    }
    printf("dead agent: FAULT AGENT_SILENT in sample %d (killed at 50), rejoined at %d; largest move of one "
           "motor's torque in a sample at the rejoin %.1f N m; largest change of the total torque per sample while "
           "degraded %.1f N m; omega_m %.3f rad/s before the rejoin (reference %.1f), %.3f rad/s at the end; "
           "agent 1's motor 1 %.1f N m before the rejoin; torques at the end %.1f %.1f %.1f %.1f N m\n",
           silent_at, rejoined_at, bump, step_max_alive, omega_degraded, W0 + 0.2, (double)m.omega_m_rad_s,
           T_degraded, (double)T[0], (double)T[1], (double)T[2], (double)T[3]);
    TEST_ASSERT_EQUAL_INT(1, silent_faults);
    /* reported at the SYNC after TBM_BUS_SILENT_SAMPLES quiet samples (50, 51): one quiet sample
     * is not yet a dead agent, the second is */
    TEST_ASSERT_EQUAL_INT(49 + TBM_BUS_SILENT_SAMPLES, silent_at);
    TEST_ASSERT_EQUAL_INT(0, timeouts_while_absent);
    TEST_ASSERT_TRUE(rejoined_at >= 200 && rejoined_at <= 202);
    TEST_ASSERT_EQUAL_INT(1, s.setpoints[1]);
    /* no bump: the rejoining drives start from where they are (0 N m) and every torque moves by
     * less than a quarter of T_max per sample (a restart at its share of the load would step its
     * drives by about the 1100 N m they carry at the end, at once) */
    TEST_ASSERT_TRUE(bump < 0.25 * 1500.0);
    /* agent 1 took the load over up to its limits (with the silent motors in the sharing mean it
     * held 1329 N m and omega_m stayed 0.25 rad/s below the reference) */
    TEST_ASSERT_TRUE(T_degraded > 1450.0);
}

/* A silent agent's motors get back the run-time limits they had when it is a member again: a
 * failed drive's 0 stays 0. */
static void test_a_rejoin_keeps_a_failed_drives_limit(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_real_t lim[N_MOT];
    int k, absent = 0;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    equilibrium_meas(&m, W0);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_limits(&agents[0], lim));
    lim[3] = (tbm_real_t)0; /* agent 2's second drive failed (set by the application) */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_set_limits(&agents[0], lim));
    for (k = 0; k < 10; ++k) {
        if (k == 3) {
            live[1] = 0;
        }
        if (k == 6) {
            live[1] = 1; /* the same node speaks again */
        }
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_limits(&agents[0], lim));
        if (tbm_bus_agent_absent(&nodes[0], 1)) {
            TEST_ASSERT_TRUE(lim[2] == 0.0f && lim[3] == 0.0f);
            absent++;
        }
    }
    TEST_ASSERT_TRUE(absent >= 1);
    TEST_ASSERT_FALSE(tbm_bus_agent_absent(&nodes[0], 1));
    TEST_ASSERT_TRUE(lim[0] == 1500.0f && lim[1] == 1500.0f && lim[2] == 1500.0f && lim[3] == 0.0f);
}

/* A SYNC while the node still iterates ends that sample with what it has (setpoints sent for it)
 * instead of dropping it. */
static void test_sync_finishes_an_unfinished_sample(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_can_frame_t f[TBM_PROTO_MAX_FRAMES];
    int count, c;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    equilibrium_meas(&m, W0 + 0.2);
    live[1] = 0;
    memset(&s, 0, sizeof(s));
    now_us = T0_US;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, 0, hash, &f[0]));
    to_live(&f[0], 0, &s);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, 0, TBM_SYNC_FLAG_RESET, &f[0]));
    to_live(&f[0], 0, &s);
    count = tbm_proto_pack_meas(&sup_tx, TBM_BUS_CLASSIC, 0, &m, N_MOT, f, TBM_PROTO_MAX_FRAMES);
    for (c = 0; c < count; ++c) {
        to_live(&f[c], 0, &s);
    }
    (void)pump(0, &s);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_WAIT_ROUND, nodes[0].state);
    TEST_ASSERT_EQUAL_INT(0, s.setpoints[0]);
    /* no poll: the next SYNC comes first */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, 1, 0u, &f[0]));
    to_live(&f[0], 1, &s);
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_events(&nodes[0])->sample_finished_late);
    TEST_ASSERT_EQUAL_INT(1, tbm_bus_events(&nodes[0])->sample_done);
    TEST_ASSERT_EQUAL_INT(0, tbm_bus_events(&nodes[0])->sample_dropped);
    {
        /* stamped with the new sample: a receiver at sample 1 accepts it */
        tbm_can_frame_t g;
        tbm_proto_rx_t rx;
        tbm_msg_t msg;
        int setpoints = 0;
        tbm_proto_rx_init(&rx);
        while (tbm_bus_pop(&nodes[0], &g)) {
            if (tbm_proto_decode(&rx, &g, 1, &msg) == TBM_RX_OK && msg.type == TBM_MSG_SETPOINT) {
                TEST_ASSERT_EQUAL_UINT16(1, msg.sample);
                setpoints++;
            }
        }
        TEST_ASSERT_TRUE(setpoints >= 1);
    }
    TEST_ASSERT_EQUAL_INT(TBM_BUS_MEAS, nodes[0].state);
    TEST_ASSERT_EQUAL_UINT16(1, nodes[0].sample);
}

/* ---- trips --------------------------------------------------------------------------------------- */

/* Two sequential agents at the equilibrium for `samples` samples; returns motor 1's last setpoint. */
static tbm_real_t run_two_agents(tbm_meas_t *m, seen_t *s, int samples)
{
    int k;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    equilibrium_meas(m, W0);
    for (k = 0; k < samples; ++k) {
        sample((uint16_t)k, m, s);
    }
    return s->torque[0];
}

/* A TRIP from the supervisor latches: FAULT SUPERVISOR, setpoints ramp to 0 at each SYNC and stay
 * there; a RESET without a reason changes nothing, one with a reason restarts at the next SYNC. */
static void test_trip_latches_until_a_reset_with_a_reason(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_can_frame_t f;
    tbm_real_t last;
    int k;
    last = run_two_agents(&m, &s, 3);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&sup_tx, 0xFF, 2, 1, TBM_FAULT_BUS_ERROR, 77, &f));
    memset(&s, 0, sizeof(s));
    send_sup(&f, &s);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[1]));
    TEST_ASSERT_EQUAL_INT(1, s.faults[0][TBM_FAULT_SUPERVISOR]);
    TEST_ASSERT_EQUAL_INT(TBM_FAULT_BUS_ERROR, s.fault_detail[0][TBM_FAULT_SUPERVISOR]); /* the trip's code */
    TEST_ASSERT_EQUAL_INT(1, s.faults[1][TBM_FAULT_SUPERVISOR]);
    TEST_ASSERT_EQUAL_UINT16(TBM_FAULT_BUS_ERROR, nodes[0].trip_code);
    for (k = 3; k < 203; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_TRUE(s.setpoints[0] >= 1);
        TEST_ASSERT_TRUE(s.torque[0] <= last + 0.05f);
        TEST_ASSERT_EQUAL_INT(0, s.faults[0][TBM_FAULT_SUPERVISOR]); /* reported once */
        TEST_ASSERT_EQUAL_INT(0, s.seqs[0]); /* latched: no solve, no sequence */
        TEST_ASSERT_EQUAL_INT(0, s.seqs[1]);
    }
    TEST_ASSERT_TRUE(s.torque[0] == 0.0f && s.torque[1] == 0.0f && s.torque[2] == 0.0f);
    /* no reason: refused by the packer, and ignored by a node if forged */
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_reset(&sup_tx, 203, TBM_RESET_NONE, 0, &f));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_reset(&sup_tx, 203, TBM_RESET_OPERATOR, 5, &f));
    f.data[3] = 0u; /* Reason 0 */
    f.data[0] = tbm_proto_crc8(f.id, f.data, f.len);
    send_sup(&f, &s);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_reset(&sup_tx, 203, TBM_RESET_OPERATOR, 5, &f));
    send_sup(&f, &s);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[1]));
    /* the restart: one sample holding the drives' torques (0), then control from there */
    sample(203, &m, &s);
    TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
    TEST_ASSERT_TRUE(s.torque[0] == 0.0f);
    for (k = 204; k < 260; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[1]);
    }
    TEST_ASSERT_TRUE(s.torque[0] > 100.0f);
}

/* A trip raised by one agent (tbm_bus_trip) goes out as its TRIP and latches the others too (FAULT
 * TRIP_LATCHED, detail agent << 8 | code); the others count the frame. */
static void test_local_trip_latches_every_node(void)
{
    tbm_meas_t m;
    seen_t s;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    equilibrium_meas(&m, W0);
    sample(0, &m, &s);
    memset(&s, 0, sizeof(s));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SETTING, tbm_bus_trip(&nodes[1], TBM_FAULT_CODE_COUNT_, 0, now_us));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_trip(&nodes[1], TBM_FAULT_QP_NONFINITE, 9, now_us));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[1]));
    (void)pump(0, &s);
    TEST_ASSERT_EQUAL_INT(1, s.trips[1]);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(1, s.faults[0][TBM_FAULT_TRIP_LATCHED]);
    TEST_ASSERT_EQUAL_INT((1 << 8) | TBM_FAULT_QP_NONFINITE, s.fault_detail[0][TBM_FAULT_TRIP_LATCHED]);
    TEST_ASSERT_TRUE(nodes[0].faults_rx >= 1u);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_bus_trip(NULL, TBM_FAULT_NONE, 0, 0u));
}

/* ---- the trip rule of Remark 1 in the node (tbm_bus.h; tbm_superv.h) ------------------------------ */

/* Two sequential agents with CiA 402 drives (motors 1, 2: agent 1; 3, 4: agent 2) whose TPDOs
 * carry `pm` per mille of T_N = 1875 N m (0x6076 default). */
static void make_cia402_nodes(int16_t pm)
{
    int i;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    settings.drives = (int)TBM_DRIVES_CIA402;
    for (i = 0; i < M; ++i) {
        make_node(i);
    }
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_config_hash(&params, &settings, &hash));
    hash = tbm_proto_config_hash(hash);
    for (i = 0; i < N_MOT; ++i) {
        tpdo_pm[i] = pm;
        tpdo_sw[i] = 0x37u;
        tpdo_dv[i] = 0.0;
    }
    tpdo_on = 1;
}

/* make_cia402_nodes(pm) at the equilibrium measurement *m, then samples 0..samples-1 with every
 * trip counted into *trips (NULL: not counted). */
static void cia402_warm(int16_t pm, int samples, tbm_meas_t *m, seen_t *s, int *trips)
{
    int k;
    make_cia402_nodes(pm);
    equilibrium_meas(m, W0);
    for (k = 0; k < samples; ++k) {
        sample((uint16_t)k, m, s);
        if (trips != NULL) {
            *trips += s->trips[0] + s->trips[1];
        }
    }
}

/* ---- CiA 402 drives as the measurement and as what is applied (docs/cia402.md) --------------------- */

/* A drive that refuses its target torque (Switched on, not Operation enabled: its RPDO carries 0)
 * applies none: the node's model commits 0 N m for it, and the offered torque for the drive that
 * took it. */
static void test_cia402_refused_torque_is_committed_as_zero(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_real_t u[TBM_MAX_MOTORS];
    cia402_warm(400, 3, &m, &s, NULL);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_torques(&agents[0], u));
    TEST_ASSERT_TRUE(u[0] > (tbm_real_t)100 && u[1] > (tbm_real_t)100);
    tpdo_sw[0] = 0x23u; /* Switched on */
    sample(3, &m, &s);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_agent_last_torques(&agents[0], u));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, (float)u[0]);
    TEST_ASSERT_TRUE(u[1] > (tbm_real_t)100);
    TEST_ASSERT_TRUE(nodes[0].drive[0].refused >= 1u);
    TEST_ASSERT_EQUAL_UINT8(0u, nodes[0].drive[0].target_pm_sent);
    TEST_ASSERT_EQUAL_UINT8(1u, nodes[0].drive[1].target_pm_sent);
}

/* Above T_N at all (1001 per mille = 1876.9 N m > 1875 N m) trips PEAK at that SYNC, exactly T_N
 * does not: the node's TRIP names the motor and the cause, the node latches and so does the other
 * (TRIP_LATCHED); the node's other motor and the other node's motors are not tripped by the rule. */
static void test_node_rule_peak_trips_its_motor_at_once(void)
{
    tbm_meas_t m;
    seen_t s;
    int k, trips = 0;
    cia402_warm(400, 3, &m, &s, &trips);
    TEST_ASSERT_EQUAL_INT(0, trips);
    tpdo_pm[2] = 1000; /* exactly T_N */
    sample(3, &m, &s);
    TEST_ASSERT_EQUAL_INT(0, s.trips[1]);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[1]));
    tpdo_pm[2] = 1001;
    sample(4, &m, &s);
    TEST_ASSERT_EQUAL_INT(1, s.trips[1]);
    TEST_ASSERT_EQUAL_INT(1, s.faults[1][TBM_FAULT_DRIVE_TORQUE]);
    TEST_ASSERT_EQUAL_INT((2 << 8) | TBM_TRIP_PEAK, s.fault_detail[1][TBM_FAULT_DRIVE_TORQUE]);
    TEST_ASSERT_EQUAL_INT(4, s.fault_sample[1][TBM_FAULT_DRIVE_TORQUE]);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[1]));
    TEST_ASSERT_EQUAL_UINT16(TBM_FAULT_DRIVE_TORQUE, nodes[1].trip_code);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_PEAK, nodes[1].rule.cause[0]);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_NONE, nodes[1].rule.cause[1]);
    /* the other node latches the TRIP it received, its own rule did not trip */
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(0, s.trips[0]);
    TEST_ASSERT_EQUAL_INT((1 << 8) | TBM_FAULT_DRIVE_TORQUE, s.fault_detail[0][TBM_FAULT_TRIP_LATCHED]);
    TEST_ASSERT_EQUAL_INT(0, nodes[0].rule.tripped);
    /* latched: one TRIP, however long the torque stays above */
    for (k = 5; k < 20; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(0, s.trips[1]);
    }
}

/* Above 0.8 T_N (801 per mille = 1501.9 N m): the 500th sample above makes exactly 5 s and does not
 * trip, the 501st trips OVERLOAD; a sample at exactly 0.8 T_N restarts the count; a motor held at
 * exactly 0.8 T_N (800 per mille = 1500 N m) never trips. */
static void test_node_rule_overload_after_more_than_five_seconds(void)
{
    tbm_meas_t m;
    seen_t s;
    int k;
    make_cia402_nodes(800);
    equilibrium_meas(&m, W0);
    tpdo_pm[1] = 801;
    for (k = 0; k < 499; ++k) {
        sample((uint16_t)k, &m, &s);
    }
    tpdo_pm[1] = 800; /* 4.99 s above, then at the threshold: the count restarts */
    sample(499, &m, &s);
    tpdo_pm[1] = 801;
    for (k = 500; k < 1000; ++k) { /* 500 samples above: exactly 5 s */
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT_MESSAGE(0, s.trips[0], "tripped at 5 s or less");
    }
    TEST_ASSERT_EQUAL_UINT32(5000000u, nodes[0].rule.over_us[1]);
    TEST_ASSERT_EQUAL_UINT32(0u, nodes[0].rule.over_us[0]);
    sample(1000, &m, &s);
    TEST_ASSERT_EQUAL_INT(1, s.trips[0]);
    TEST_ASSERT_EQUAL_INT((1 << 8) | TBM_TRIP_OVERLOAD, s.fault_detail[0][TBM_FAULT_DRIVE_TORQUE]);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_OVERLOAD, nodes[0].rule.cause[1]);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_NONE, nodes[0].rule.cause[0]);
    TEST_ASSERT_EQUAL_INT(0, nodes[1].rule.tripped);
}

/* After the trip the setpoints ramp from the last ones to 0 within stop_time (1 s) and stay there;
 * the latch holds until a RESET with a reason, which clears the rule too: a torque still above T_N
 * trips again at the next SYNC. */
static void test_node_rule_trip_ramps_to_zero_and_latches_until_reset(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_can_frame_t f;
    tbm_real_t from;
    int k;
    cia402_warm(400, 5, &m, &s, NULL);
    from = nodes[0].last_setpoint_Nm[0];
    TEST_ASSERT_TRUE(from > 100.0f);
    tpdo_pm[0] = 1100;
    sample(5, &m, &s);
    TEST_ASSERT_EQUAL_INT(1, s.trips[0]);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] <= from);
    for (k = 6; k < 105; ++k) { /* 0.99 s after the trip: still ramping down */
        const tbm_real_t before = nodes[0].last_setpoint_Nm[0];
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] <= before);
    }
    TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] > 0.0f);
    sample(105, &m, &s); /* 1 s after the trip: 0 on both own motors */
    TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] == 0.0f && nodes[0].last_setpoint_Nm[1] == 0.0f);
    sample(106, &m, &s); /* the other node latched a few frames later: 0 at its next SYNC */
    TEST_ASSERT_TRUE(nodes[1].last_setpoint_Nm[0] == 0.0f && nodes[1].last_setpoint_Nm[1] == 0.0f);
    for (k = 107; k < 120; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(0, s.trips[0]);
        TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] == 0.0f);
    }
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_reset(&sup_tx, 120, TBM_RESET_OPERATOR, 0, &f));
    send_sup(&f, &s);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(0, nodes[0].rule.tripped);
    sample(120, &m, &s); /* still above T_N: trips again */
    TEST_ASSERT_EQUAL_INT(1, s.trips[0]);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_UINT32(2u, nodes[0].rule.trips);
}

/* Native drives: the node checks the drives' measured torques the supervisor's MEAS carries, and
 * its own setpoints only where no measurement exists (the MEAS says "not measured": NaN). T_N per
 * own motor, checked (finite, > 0, >= T_max, and below the MEAS torque range, which a clamped
 * torque could not exceed), only for the node's own motors. */
static void test_node_rule_native_checks_its_setpoints_and_rated_torque(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_real_t wire_max, before = (tbm_real_t)0;
    int k;
    (void)run_two_agents(&m, &s, 1);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_SIZE, tbm_bus_set_rated(&nodes[0], 2, (tbm_real_t)1875.0)); /* agent 2's */
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, tbm_bus_set_rated(&nodes[0], 1, (tbm_real_t)NAN));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, tbm_bus_set_rated(&nodes[0], 1, (tbm_real_t)INFINITY));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_PARAM, tbm_bus_set_rated(&nodes[0], 1, (tbm_real_t)-1.0));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_bus_set_rated(&nodes[0], 1, (tbm_real_t)1499.0)); /* < T_max */
    tbm_proto_drive_torque_range(NULL, &wire_max);
    TEST_ASSERT_EQUAL_INT(TBM_ERR_LIMITS, tbm_bus_set_rated(&nodes[0], 1, wire_max));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_set_rated(&nodes[0], 1, wire_max - (tbm_real_t)1.0));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_set_rated(&nodes[0], 1, (tbm_real_t)1875.0));
    TEST_ASSERT_EQUAL_INT(TBM_ERR_NULL, tbm_bus_set_rated(NULL, 1, (tbm_real_t)1875.0));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_set_rated(&nodes[1], 3, (tbm_real_t)1500.0)); /* = T_max */
    TEST_ASSERT_TRUE(nodes[1].rule_cfg.overload_Nm[1] == (tbm_real_t)1200.0);
    TEST_ASSERT_TRUE(nodes[1].rule_cfg.T_N_Nm[0] == (tbm_real_t)1875.0);
    /* not measured (lp_measure: NaN): the setpoints, <= T_max <= T_N, never a trip */
    for (k = 1; k < 50; ++k) {
        before = nodes[1].last_setpoint_Nm[1];
        sample((uint16_t)k, &m, &s);
    }
    TEST_ASSERT_EQUAL_INT(0, s.trips[0] + s.trips[1]);
    TEST_ASSERT_TRUE(nodes[1].rule_torque_Nm[1] > 100.0f);
    TEST_ASSERT_TRUE(nodes[1].rule_torque_Nm[1] == before); /* the setpoint of the sample before the SYNC */
}

/* Native drives, the gap of Remark 1 closed: drive 2 (agent 1's own motor 1) measures 1900 N m >
 * T_N = 1875 N m while every setpoint stays within [0, T_max]: its node trips PEAK from the
 * measured value, at the SYNC after the MEAS that carried it; the other node only latches the
 * TRIP. The rule checked the measured torque, not the setpoint, in every sample before. */
static void test_node_rule_native_trips_on_the_measured_torque(void)
{
    tbm_meas_t m;
    seen_t s;
    int i, k;
    (void)run_two_agents(&m, &s, 1);
    for (i = 0; i < N_MOT; ++i) {
        m.drive_torque_Nm[i] = (tbm_real_t)(1234.5 + 10.0 * i); /* measured, within T_N */
    }
    for (k = 1; k < 10; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(0, s.trips[0] + s.trips[1]);
    }
    /* the measured torques (0.1 N m on the wire), not the setpoints */
    TEST_ASSERT_FLOAT_WITHIN(0.051f, 1244.5f, (float)nodes[0].rule_torque_Nm[1]);
    TEST_ASSERT_FLOAT_WITHIN(0.051f, 1264.5f, (float)nodes[1].rule_torque_Nm[1]);
    TEST_ASSERT_TRUE(nodes[0].rule_torque_Nm[1] != nodes[0].last_setpoint_Nm[1]);
    m.drive_torque_Nm[1] = (tbm_real_t)1900.0;
    sample(10, &m, &s); /* the MEAS of sample 10 carries it: the rule sees it at SYNC 11 */
    TEST_ASSERT_EQUAL_INT(0, s.trips[0]);
    TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] <= 1500.0f && nodes[0].last_setpoint_Nm[1] <= 1500.0f);
    TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[1] >= 0.0f);
    sample(11, &m, &s);
    TEST_ASSERT_EQUAL_INT(1, s.trips[0]);
    TEST_ASSERT_EQUAL_INT(1, s.faults[0][TBM_FAULT_DRIVE_TORQUE]);
    TEST_ASSERT_EQUAL_INT((1 << 8) | TBM_TRIP_PEAK, s.fault_detail[0][TBM_FAULT_DRIVE_TORQUE]);
    TEST_ASSERT_EQUAL_INT(11, s.fault_sample[0][TBM_FAULT_DRIVE_TORQUE]);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_PEAK, nodes[0].rule.cause[1]);
    TEST_ASSERT_EQUAL_INT(TBM_TRIP_NONE, nodes[0].rule.cause[0]);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(0, s.trips[1]);
    TEST_ASSERT_EQUAL_INT(0, nodes[1].rule.tripped);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[1]));
}

/* Native drives, OVERLOAD from the measured torque: 1501 N m > 0.8 T_N measured (the setpoints
 * stay at the equilibrium's, below it) trips at the 501st sample above, not the 500th. */
static void test_node_rule_native_overload_from_the_measured_torque(void)
{
    tbm_meas_t m;
    seen_t s;
    int k;
    (void)run_two_agents(&m, &s, 1);
    m.drive_torque_Nm[0] = (tbm_real_t)1501.0;
    sample(1, &m, &s); /* the first MEAS above: the rule sees it from SYNC 2 on */
    for (k = 2; k < 502; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(0, s.trips[0]);
        TEST_ASSERT_TRUE(nodes[0].last_setpoint_Nm[0] < 1500.0f);
    }
    sample(502, &m, &s);
    TEST_ASSERT_EQUAL_INT(1, s.trips[0]);
    TEST_ASSERT_EQUAL_INT((0 << 8) | TBM_TRIP_OVERLOAD, s.fault_detail[0][TBM_FAULT_DRIVE_TORQUE]);
}

/* Bus-off (tbm_bus_bus_off, what tbm_node_pass calls on the port's report): the stop at once; a
 * SYNC that reaches the node while it is still off does not resume it; the restart sends FAULT
 * BUS_ERROR (TBM_BUS_FAULT_BUS_OFF) and the next valid SYNC resumes it. A watchdog stop becomes a
 * bus-off stop, a latched trip stays latched, a node without CONFIG only notes it. */
static void test_bus_off_stops_and_the_restart_resumes(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_can_frame_t f;
    tbm_real_t last;
    int k;
    last = run_two_agents(&m, &s, 3);
    TEST_ASSERT_TRUE(last > 100.0f);
    tbm_bus_bus_off(&nodes[0], 1, now_us);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, tbm_bus_events(&nodes[0])->stop_started);
    k = nodes[0].out_count;
    tbm_bus_bus_off(&nodes[0], 1, now_us + 5000u); /* the same report again: nothing (no new ramp) */
    TEST_ASSERT_EQUAL_INT(k, nodes[0].out_count);
    memset(&s, 0, sizeof(s));
    (void)pump(3, &s);
    TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]); /* the ramp's first setpoints (the port discards them) */
    TEST_ASSERT_FLOAT_WITHIN(0.05f, last, s.torque[0]);
    TEST_ASSERT_EQUAL_INT(0, s.faults[0][TBM_FAULT_BUS_ERROR]);
    /* still off: a SYNC (a port that let one through) keeps the numbering, no resume, no solve */
    for (k = 3; k < 6; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, tbm_bus_stop_state(&nodes[0]));
        TEST_ASSERT_EQUAL_INT(0, s.seqs[0]);
    }
    /* back on the bus: FAULT BUS_ERROR, then the next SYNC resumes */
    memset(&s, 0, sizeof(s));
    tbm_bus_bus_off(&nodes[0], 0, now_us);
    (void)pump(6, &s);
    TEST_ASSERT_EQUAL_INT(1, s.faults[0][TBM_FAULT_BUS_ERROR]);
    TEST_ASSERT_EQUAL_INT((int)TBM_BUS_FAULT_BUS_OFF, s.fault_detail[0][TBM_FAULT_BUS_ERROR]);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, tbm_bus_stop_state(&nodes[0]));
    sample(6, &m, &s);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    for (k = 7; k < 12; ++k) {
        sample((uint16_t)k, &m, &s);
        TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]);
        TEST_ASSERT_TRUE(s.seqs[0] > 0);
    }
    /* a watchdog stop becomes a bus-off stop; a latched trip stays latched */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[1], now_us + 3u * TS_US));
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_SYNC_LOSS, tbm_bus_stop_state(&nodes[1]));
    tbm_bus_bus_off(&nodes[1], 1, now_us + 3u * TS_US);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_BUS_OFF, tbm_bus_stop_state(&nodes[1]));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_trip(&nodes[0], TBM_FAULT_BUS_ERROR, 1, now_us));
    tbm_bus_bus_off(&nodes[0], 1, now_us);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    tbm_bus_bus_off(&nodes[0], 0, now_us);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_TRIP, tbm_bus_stop_state(&nodes[0]));
    /* a node that never saw its CONFIG: nothing to stop, nothing sent but the FAULT at the restart */
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    tbm_bus_bus_off(&nodes[0], 1, now_us);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0]));
    TEST_ASSERT_EQUAL_INT(0, tbm_bus_pop(&nodes[0], &f));
    tbm_bus_bus_off(NULL, 1, 0u);
}

/* FAULT frames of the other nodes are counted and handed to the port in the events. */
static void test_faults_of_other_nodes_are_counted(void)
{
    tbm_proto_tx_t other;
    tbm_can_frame_t f;
    const tbm_bus_events_t *ev;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    tbm_proto_tx_init(&other);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&other, 1, 0, 0, TBM_FAULT_MEAS_TIMEOUT, 3, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 100u));
    ev = tbm_bus_events(&nodes[0]);
    TEST_ASSERT_EQUAL_INT(1, ev->fault_rx);
    TEST_ASSERT_EQUAL_INT(1, ev->fault_source);
    TEST_ASSERT_EQUAL_INT(0, ev->fault_trip);
    TEST_ASSERT_EQUAL_INT(TBM_FAULT_MEAS_TIMEOUT, ev->fault_code);
    TEST_ASSERT_EQUAL_INT(3, ev->fault_detail);
    TEST_ASSERT_EQUAL_UINT32(1u, nodes[0].faults_rx);
    TEST_ASSERT_EQUAL_INT(TBM_BUS_STOP_NONE, tbm_bus_stop_state(&nodes[0])); /* a FAULT does not stop */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&other, 1, 0, 0, TBM_FAULT_BUS_ERROR, 0, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 200u));
    TEST_ASSERT_EQUAL_UINT32(2u, nodes[0].faults_rx);
}

/* ---- every fault code, where it belongs ---------------------------------------------------------- */

/* Each scenario makes node 0 emit its code; returns how many FAULTs of that code it sent. */
typedef int (*emit_fn)(void);

static int count_code(int node, tbm_fault_t code, uint16_t k)
{
    seen_t s;
    memset(&s, 0, sizeof(s));
    (void)pump(k, &s);
    return s.faults[node][code];
}

static int emit_meas_timeout(void)
{
    tbm_can_frame_t f;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, 0, hash, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 0u));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, 0, TBM_SYNC_FLAG_RESET, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 0u));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], nodes[0].set.meas_timeout_us));
    live[1] = 0;
    return count_code(0, TBM_FAULT_MEAS_TIMEOUT, 0);
}

static int emit_upstream_timeout(void)
{
    tbm_meas_t m;
    seen_t s;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    equilibrium_meas(&m, W0);
    live[1] = 0;
    sample(0, &m, &s);
    return s.faults[0][TBM_FAULT_UPSTREAM_TIMEOUT] > 0; /* one per iteration */
}

static int emit_qp_nonfinite(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_agent_cache_t *c;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    equilibrium_meas(&m, W0);
    sample(0, &m, &s);
    c = (tbm_agent_cache_t *)(void *)caches[0].bytes;
    c->A[0] = (tbm_real_t)NAN; /* the model's state, then the QP's gradient, is NaN */
    sample(1, &m, &s);
    sample(2, &m, &s);
    TEST_ASSERT_EQUAL_INT(1, s.setpoints[0]); /* the clamped warm start still goes out */
    TEST_ASSERT_TRUE(s.torque[0] >= 0.0f && s.torque[0] <= 1500.0f);
    return s.faults[0][TBM_FAULT_QP_NONFINITE] > 0;
}

static int emit_bus_error(void)
{
    tbm_meas_t m;
    seen_t s;
    int n;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    equilibrium_meas(&m, W0);
    sample(0, &m, &s);
    tbm_bus_count_bus_error(&nodes[0]);
    tbm_bus_count_bus_error(&nodes[0]); /* once per sample */
    n = count_code(0, TBM_FAULT_BUS_ERROR, 0);
    TEST_ASSERT_EQUAL_UINT8(2u, nodes[0].status.bus_errors);
    sample(1, &m, &s);
    tbm_bus_count_bus_error(&nodes[0]);
    return n + count_code(0, TBM_FAULT_BUS_ERROR, 1) - 1; /* 1 + 1 - 1 */
}

static int emit_rejects(void)
{
    tbm_meas_t m;
    seen_t s;
    tbm_can_frame_t f;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    equilibrium_meas(&m, W0);
    sample(0, &m, &s);
    TEST_ASSERT_EQUAL_INT(0, s.faults[0][TBM_FAULT_REJECTS]);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&sup_tx, 1, 0u, &f));
    f.data[2] ^= 0x10u; /* CRC no longer matches */
    to_live(&f, 0, &s);
    sample(1, &m, &s);
    TEST_ASSERT_EQUAL_INT(1, s.fault_detail[0][TBM_FAULT_REJECTS]);
    sample(2, &m, &s);
    TEST_ASSERT_EQUAL_INT(0, s.faults[0][TBM_FAULT_REJECTS]); /* nothing new: silent */
    return 1;
}

static int emit_config(void)
{
    tbm_can_frame_t f;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&sup_tx, 0, hash ^ 1u, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 0u));
    return count_code(0, TBM_FAULT_CONFIG, 0);
}

static int emit_supervisor(void)
{
    tbm_can_frame_t f;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&sup_tx, 0xFF, 0, 1, TBM_FAULT_SUPERVISOR, 0, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 0u));
    return count_code(0, TBM_FAULT_SUPERVISOR, 0);
}

static int emit_sync_timeout(void)
{
    tbm_meas_t m;
    seen_t s;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    equilibrium_meas(&m, W0);
    sample(0, &m, &s);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_poll(&nodes[0], nodes[0].last_sync_us + nodes[0].watchdog_us));
    return count_code(0, TBM_FAULT_SYNC_TIMEOUT, 0);
}

static int emit_agent_silent(void)
{
    tbm_meas_t m;
    seen_t s;
    int k, n = 0;
    make_nodes(2, TBM_MODE_PARALLEL);
    equilibrium_meas(&m, W0);
    live[1] = 0;
    for (k = 0; k < 4; ++k) {
        sample((uint16_t)k, &m, &s);
        n += s.faults[0][TBM_FAULT_AGENT_SILENT];
    }
    return n;
}

static int emit_trip_latched(void)
{
    tbm_proto_tx_t other;
    tbm_can_frame_t f;
    make_nodes(2, TBM_MODE_SEQUENTIAL);
    tbm_proto_tx_init(&other);
    live[1] = 0;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&other, 1, 0, 1, TBM_FAULT_BUS_ERROR, 0, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 0u));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&other, 1, 0, 1, TBM_FAULT_BUS_ERROR, 0, &f));
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 0u)); /* latched already: once */
    return count_code(0, TBM_FAULT_TRIP_LATCHED, 0);
}

static int emit_node_error(void)
{
    make_nodes(1, TBM_MODE_CENTRALIZED);
    tbm_bus_fail(&nodes[0], (uint16_t)TBM_ERR_NUMERIC);
    tbm_bus_fail(NULL, 0);
    return count_code(0, TBM_FAULT_NODE_ERROR, 0);
}

static int emit_plausibility(void)
{
    tbm_meas_t m, bad;
    seen_t s;
    int k, n = 0;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    equilibrium_meas(&m, W0);
    sample(0, &m, &s);
    bad = m;
    bad.omega_m_rad_s = (tbm_real_t)50.0; /* beyond plaus_omega_m_max_rad_s (14 rad/s) */
    for (k = 1; k <= 6; ++k) {            /* plaus_samples = 3 in a row: one raise */
        sample((uint16_t)k, &bad, &s);
        n += s.faults[0][TBM_FAULT_PLAUSIBILITY];
    }
    return n;
}

static int emit_drive(void)
{
    tbm_can_frame_t f;
    make_nodes(1, TBM_MODE_CENTRALIZED);
    settings.drives = (int)TBM_DRIVES_CIA402;
    make_node(0);
    memset(&f, 0, sizeof(f));
    f.id = tbm_cia402_tpdo_id(settings.drive_node_id_base + 1); /* motor 2's drive */
    f.len = 8u;
    f.data[0] = 0x08u; /* statusword: Fault */
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 0u));
    TEST_ASSERT_EQUAL_INT(2, tbm_bus_events(&nodes[0])->drive_fault);
    TEST_ASSERT_EQUAL_INT(TBM_OK, tbm_bus_on_frame(&nodes[0], &f, 0u)); /* the same episode: once */
    TEST_ASSERT_EQUAL_INT(0, tbm_bus_events(&nodes[0])->drive_fault);
    return count_code(0, TBM_FAULT_DRIVE, 0);
}

static int emit_drive_torque(void)
{
    tbm_meas_t m;
    seen_t s;
    make_cia402_nodes(400);
    tpdo_pm[0] = 1200; /* 2250 N m > T_N */
    equilibrium_meas(&m, W0);
    sample(0, &m, &s);
    return s.faults[0][TBM_FAULT_DRIVE_TORQUE];
}

/* One scenario per fault code, in the schema's order: a new code without one fails to compile. */
static const emit_fn EMITTERS[] = {
    NULL, /* NONE */
    emit_meas_timeout, emit_upstream_timeout, emit_qp_nonfinite, emit_bus_error, emit_rejects, emit_config,
    emit_supervisor, emit_sync_timeout, emit_agent_silent, emit_trip_latched, emit_node_error,
    emit_plausibility, emit_drive, emit_drive_torque,
};
typedef char emitters_cover_every_code[(sizeof(EMITTERS) / sizeof(EMITTERS[0]) == TBM_FAULT_CODE_COUNT_) ? 1 : -1];

static void test_every_fault_code_is_emitted(void)
{
    int code;
    for (code = 1; code < (int)TBM_FAULT_CODE_COUNT_; ++code) {
        char what[96];
        snprintf(what, sizeof(what), "fault code %d (%s)", code, tbm_fault_str((tbm_fault_t)code));
        TEST_ASSERT_EQUAL_INT_MESSAGE(1, EMITTERS[code](), what);
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_timeouts_are_derived_and_must_fit_in_the_sync_period);
    RUN_TEST(test_decentralized_timing_needs_only_the_measurements);
    RUN_TEST(test_sync_watchdog_stops_with_a_ramp_and_a_valid_sync_resumes);
    RUN_TEST(test_watchdog_waits_for_the_first_sync);
    RUN_TEST(test_one_far_future_sync_never_blinds_a_node);
    RUN_TEST(test_sync_window_and_confirmation);
    RUN_TEST(test_first_sync_of_a_node_takes_any_sample);
    RUN_TEST(test_dead_agent_the_others_go_on_and_it_rejoins);
    RUN_TEST(test_a_rejoin_keeps_a_failed_drives_limit);
    RUN_TEST(test_sync_finishes_an_unfinished_sample);
    RUN_TEST(test_trip_latches_until_a_reset_with_a_reason);
    RUN_TEST(test_local_trip_latches_every_node);
    RUN_TEST(test_cia402_refused_torque_is_committed_as_zero);
    RUN_TEST(test_node_rule_peak_trips_its_motor_at_once);
    RUN_TEST(test_node_rule_overload_after_more_than_five_seconds);
    RUN_TEST(test_node_rule_trip_ramps_to_zero_and_latches_until_reset);
    RUN_TEST(test_node_rule_native_checks_its_setpoints_and_rated_torque);
    RUN_TEST(test_node_rule_native_trips_on_the_measured_torque);
    RUN_TEST(test_node_rule_native_overload_from_the_measured_torque);
    RUN_TEST(test_faults_of_other_nodes_are_counted);
    RUN_TEST(test_bus_off_stops_and_the_restart_resumes);
    RUN_TEST(test_every_fault_code_is_emitted);
    return UNITY_END();
}

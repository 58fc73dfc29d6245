/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of tbm_proto.h (CAN protocol) and of the generated codec tbm_codec.[ch].
 *
 * Round trips compare with the input within one quantisation step of the DBC scaling (the step
 * is the signal's factor; rounding leaves at most half a step, the float build adds its own
 * rounding of the physical value, far below a step). Expected bit patterns of the Motorola test
 * were produced with cantools 45.1.0 (Signal('A', 7, 12, byte_order='big_endian'),
 * Signal('B', 11, 10, big endian, signed), Signal('C', 28, 7, little endian, signed); encode
 * {A: 0xABC, B: -347, C: -50} -> ab ca 94 e0 04 00 00 00).
 */
#include <math.h>
#include <string.h>

#include "unity.h"
#include "tbm/tbm.h"
#include "tbm/tbm_proto.h"
#include "../../firmware/src/tbm_codec.h"

#define STEP_W_M 0.001      /* rad/s, omega_m and reference */
#define STEP_W_P 0.002      /* rad/s, omega_p */
#define STEP_DRIVE_TORQUE 0.1 /* N m, a drive's measured torque */
#define STEP_LOAD 500.0     /* N m */
#define STEP_Z (1.0 / 65535.0)
#define STEP_T 0.05         /* N m, setpoints */
/* |got - want| <= half a step, plus the float rounding of the values themselves (8 ulp of float) */
#define WITHIN(step, want, got) \
    TEST_ASSERT_DOUBLE_WITHIN(0.5 * (step) + 1e-6 * fabs((double)(want)) + 1e-9, (double)(want), (double)(got))

static tbm_proto_tx_t tx;
static tbm_proto_rx_t rx;
static tbm_can_frame_t frames[64];
static tbm_msg_t msg;

void setUp(void)
{
    tbm_proto_tx_init(&tx);
    tbm_proto_rx_init(&rx);
    memset(frames, 0, sizeof(frames));
    memset(&msg, 0, sizeof(msg));
}

void tearDown(void) {}

/* The right-sized FD length of a chunk of `values` 16-bit values after the 4 header bytes
 * (ISO 11898-1 lengths; 64 at most): written out here, not taken from the packer. */
static int fd_len(int values)
{
    static const int lens[8] = {8, 12, 16, 20, 24, 32, 48, 64};
    int i;
    for (i = 0; i < 8; ++i) {
        if (lens[i] >= 4 + 2 * values) {
            return lens[i];
        }
    }
    return 64;
}

static int min_int(int a, int b)
{
    return a < b ? a : b;
}

static tbm_rx_class_t decode(const tbm_can_frame_t *f, uint16_t current)
{
    return tbm_proto_decode(&rx, f, current, &msg);
}

/* Re-compute the CRC after editing a frame (to reach the checks after the CRC). */
static void reseal(tbm_can_frame_t *f)
{
    f->data[0] = tbm_proto_crc8(f->id, f->data, f->len);
}

/* ---- CRC ------------------------------------------------------------------------------------- */

static void test_crc8_check_value(void)
{
    /* CRC-8/SAE-J1850 check value: "123456789" -> 0x4B. The identifier supplies the first two
     * bytes (little endian: 0x31 '1', 0x32 '2'), data[1..] the rest; data[0] is not covered. */
    const uint8_t data[8] = {0xEE, '3', '4', '5', '6', '7', '8', '9'};
    TEST_ASSERT_EQUAL_HEX8(0x4B, tbm_proto_crc8(0x3231u, data, 8));
    /* only the identifier: CRC of the two bytes 0x80 0x00 */
    TEST_ASSERT_EQUAL_HEX8(tbm_proto_crc8(0x080u, data, 1), tbm_proto_crc8(0x080u, NULL, 0));
    /* byte 0 is excluded, every other byte and the identifier are covered */
    {
        uint8_t d2[8];
        memcpy(d2, data, sizeof(d2));
        d2[0] ^= 0xFFu;
        TEST_ASSERT_EQUAL_HEX8(tbm_proto_crc8(0x3231u, data, 8), tbm_proto_crc8(0x3231u, d2, 8));
        d2[7] ^= 0x01u;
        TEST_ASSERT_TRUE(tbm_proto_crc8(0x3231u, data, 8) != tbm_proto_crc8(0x3231u, d2, 8));
        TEST_ASSERT_TRUE(tbm_proto_crc8(0x3231u, data, 8) != tbm_proto_crc8(0x3230u, data, 8));
    }
}

/* ---- codec ----------------------------------------------------------------------------------- */

static void test_codec_motorola_and_signed(void)
{
    const tbm_codec_signal_t a = {7, 12, TBM_CODEC_BIG_ENDIAN, -1, 1, 0, 0, 4095, 0, 4095};
    const tbm_codec_signal_t b = {11, 10, TBM_CODEC_BIG_ENDIAN | TBM_CODEC_SIGNED, -1, 1, 0, -512, 511, -512, 511};
    const tbm_codec_signal_t c = {28, 7, TBM_CODEC_SIGNED, -1, 1, 0, -64, 63, -64, 63};
    const uint8_t expect[8] = {0xab, 0xca, 0x94, 0xe0, 0x04, 0x00, 0x00, 0x00};
    uint8_t d[8] = {0};
    tbm_codec_put_raw(d, &a, 0xABCu);
    TEST_ASSERT_EQUAL_INT(0, tbm_codec_put(d, &b, (tbm_real_t)-347));
    TEST_ASSERT_EQUAL_INT(0, tbm_codec_put(d, &c, (tbm_real_t)-50));
    TEST_ASSERT_EQUAL_HEX8_ARRAY(expect, d, 8);
    TEST_ASSERT_EQUAL_UINT32(0xABCu, tbm_codec_get_raw(d, &a));
    TEST_ASSERT_EQUAL_INT32(-347, tbm_codec_get_int(d, &b));
    TEST_ASSERT_EQUAL_INT32(-50, tbm_codec_get_int(d, &c));
    /* saturation to the raw range, and a NaN */
    TEST_ASSERT_EQUAL_INT(1, tbm_codec_put(d, &c, (tbm_real_t)1000));
    TEST_ASSERT_EQUAL_INT32(63, tbm_codec_get_int(d, &c));
    TEST_ASSERT_EQUAL_INT(1, tbm_codec_put(d, &c, (tbm_real_t)-1000));
    TEST_ASSERT_EQUAL_INT32(-64, tbm_codec_get_int(d, &c));
    TEST_ASSERT_EQUAL_INT(1, tbm_codec_put(d, &c, (tbm_real_t)NAN));
    TEST_ASSERT_EQUAL_INT32(0, tbm_codec_get_int(d, &c));
    /* neighbours untouched */
    TEST_ASSERT_EQUAL_UINT32(0xABCu, tbm_codec_get_raw(d, &a));
    TEST_ASSERT_EQUAL_INT32(-347, tbm_codec_get_int(d, &b));
}

static void test_codec_tables_match_the_api(void)
{
    int i;
    /* frame table sorted, every identifier found, tbm_proto_id agrees with the DBC's identifiers */
    for (i = 0; i < TBM_CODEC_FRAME_COUNT; ++i) {
        const tbm_codec_frame_t *f = tbm_codec_find(tbm_codec_frames[i].id);
        TEST_ASSERT_NOT_NULL(f);
        TEST_ASSERT_EQUAL_PTR(&tbm_codec_frames[i], f);
        if (i > 0) {
            TEST_ASSERT_TRUE(tbm_codec_frames[i - 1].id < tbm_codec_frames[i].id);
        }
    }
    TEST_ASSERT_NULL(tbm_codec_find(0x7FFu));
    TEST_ASSERT_NULL(tbm_codec_find(0x000u));
    {
        /* the legacy plan is the DBC's: every identifier tbm_proto_plan_id gives is the DBC's frame */
        tbm_idplan_t lg;
        tbm_proto_plan_default(&lg, TBM_CAN_PROFILE_LEGACY, TBM_BUS_CLASSIC);
        TEST_ASSERT_EQUAL_UINT32(0x010u, tbm_proto_plan_id(&lg, TBM_MSG_TRIP, TBM_BUS_CLASSIC, 0xFF));
        TEST_ASSERT_EQUAL_UINT32(0x011u + 7u, tbm_proto_plan_id(&lg, TBM_MSG_FAULT, TBM_BUS_FD, 7));
        TEST_ASSERT_EQUAL_UINT32(0x080u, tbm_proto_plan_id(&lg, TBM_MSG_SYNC, TBM_BUS_CLASSIC, 0));
        TEST_ASSERT_EQUAL_UINT32(0x180u, tbm_proto_plan_id(&lg, TBM_MSG_MEAS, TBM_BUS_CLASSIC, 0));
        TEST_ASSERT_EQUAL_UINT32(0x1C0u, tbm_proto_plan_id(&lg, TBM_MSG_MEAS, TBM_BUS_FD, 0));
        TEST_ASSERT_EQUAL_UINT32(0x100u + 15u, tbm_proto_plan_id(&lg, TBM_MSG_SETPOINT, TBM_BUS_CLASSIC, 15));
        TEST_ASSERT_EQUAL_UINT32(0x140u + 3u, tbm_proto_plan_id(&lg, TBM_MSG_SETPOINT, TBM_BUS_FD, 3));
        TEST_ASSERT_EQUAL_UINT32(0x200u + 1u, tbm_proto_plan_id(&lg, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 1));
        TEST_ASSERT_EQUAL_UINT32(0x240u + 2u, tbm_proto_plan_id(&lg, TBM_MSG_SEQ, TBM_BUS_FD, 2));
        TEST_ASSERT_EQUAL_UINT32(0x600u + 9u, tbm_proto_plan_id(&lg, TBM_MSG_STATUS, TBM_BUS_FD, 9));
        TEST_ASSERT_EQUAL_UINT32(0u, tbm_proto_plan_id(&lg, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 16));
        TEST_ASSERT_EQUAL_UINT32(0u, tbm_proto_plan_id(&lg, TBM_MSG_NONE, TBM_BUS_CLASSIC, 0));
        for (i = 0; i < TBM_CODEC_FRAME_COUNT; ++i) {
            int src = -1, fd = -1;
            const tbm_codec_frame_t *f = &tbm_codec_frames[i];
            const tbm_msg_type_t t = tbm_proto_plan_find(&lg, f->id, tbm_codec_layouts[f->layout].fd, &src, &fd);
            TEST_ASSERT_TRUE(t != TBM_MSG_NONE);
            TEST_ASSERT_EQUAL_INT(f->source == 0xFFu ? 0xFF : (int)f->source, src);
            TEST_ASSERT_EQUAL_INT(tbm_codec_layouts[f->layout].fd, fd);
            TEST_ASSERT_EQUAL_UINT32(f->id, tbm_proto_plan_id(&lg, t, fd ? TBM_BUS_FD : TBM_BUS_CLASSIC, src));
        }
    }
    /* the CANopen default plan: agents are nodes 2.., the supervisor node 1 (docs/protocol.md) */
    TEST_ASSERT_EQUAL_UINT32(0x181u, tbm_proto_id(&tx, TBM_MSG_TRIP, TBM_BUS_CLASSIC, 0xFF));
    TEST_ASSERT_EQUAL_UINT32(0x201u, tbm_proto_id(&tx, TBM_MSG_CONFIG, TBM_BUS_CLASSIC, 0));
    TEST_ASSERT_EQUAL_UINT32(0x281u, tbm_proto_id(&tx, TBM_MSG_SYNC, TBM_BUS_CLASSIC, 0));
    TEST_ASSERT_EQUAL_UINT32(0x301u, tbm_proto_id(&tx, TBM_MSG_MEAS, TBM_BUS_FD, 0));
    TEST_ASSERT_EQUAL_UINT32(0x381u, tbm_proto_id(&tx, TBM_MSG_RESET, TBM_BUS_CLASSIC, 0));
    TEST_ASSERT_EQUAL_UINT32(0x180u + 2u + 7u, tbm_proto_id(&tx, TBM_MSG_FAULT, TBM_BUS_CLASSIC, 7));
    TEST_ASSERT_EQUAL_UINT32(0x280u + 2u + 15u, tbm_proto_id(&tx, TBM_MSG_SETPOINT, TBM_BUS_CLASSIC, 15));
    TEST_ASSERT_EQUAL_UINT32(0x380u + 2u + 3u, tbm_proto_id(&tx, TBM_MSG_SEQ, TBM_BUS_FD, 3));
    TEST_ASSERT_EQUAL_UINT32(0x380u + 2u + 3u, tbm_proto_id(&tx, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 3));
    TEST_ASSERT_EQUAL_UINT32(0x480u + 2u, tbm_proto_id(&tx, TBM_MSG_STATUS, TBM_BUS_CLASSIC, 0));
    /* the legacy priority order: CONFIG, SYNC, MEAS, SEQ of the supervisor and agent 0 */
    TEST_ASSERT_TRUE(tbm_proto_id(&tx, TBM_MSG_CONFIG, TBM_BUS_FD, 0) < tbm_proto_id(&tx, TBM_MSG_SYNC, TBM_BUS_FD, 0));
    TEST_ASSERT_TRUE(tbm_proto_id(&tx, TBM_MSG_SYNC, TBM_BUS_FD, 0) < tbm_proto_id(&tx, TBM_MSG_SETPOINT, TBM_BUS_FD, 0));
    TEST_ASSERT_TRUE(tbm_proto_id(&tx, TBM_MSG_MEAS, TBM_BUS_FD, 0) < tbm_proto_id(&tx, TBM_MSG_SEQ, TBM_BUS_FD, 0));
    TEST_ASSERT_EQUAL_UINT32(0u, tbm_proto_id(&tx, TBM_MSG_SEQ, TBM_BUS_CLASSIC, 16));
    for (i = 0; i < TBM_BUS_MAX_AGENTS; ++i) {
        int src = -1, fd = -1;
        TEST_ASSERT_EQUAL_INT(TBM_MSG_SEQ, tbm_proto_plan_find(&tx.plan, tbm_proto_id(&tx, TBM_MSG_SEQ, TBM_BUS_FD, i),
                                                                1, &src, &fd));
        TEST_ASSERT_EQUAL_INT(i, src);
        TEST_ASSERT_EQUAL_INT(1, fd);
        TEST_ASSERT_EQUAL_INT(TBM_MSG_SEQ, tbm_proto_plan_find(&tx.plan, tbm_proto_id(&tx, TBM_MSG_SEQ, TBM_BUS_FD, i),
                                                                0, &src, &fd));
        TEST_ASSERT_EQUAL_INT(0, fd);
    }
    /* frames needed */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_SYNC, 0));
    TEST_ASSERT_EQUAL_INT(TBM_PROTO_STATUS_PAGES, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_STATUS, 0));
    /* MEAS: 3 + 2n values (per motor its pinion speed and its drive's torque) */
    TEST_ASSERT_EQUAL_INT(2 + 4, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_MEAS, 4));
    TEST_ASSERT_EQUAL_INT(2 + 32, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_MEAS, 32));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_MEAS, 13));
    TEST_ASSERT_EQUAL_INT(2, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_MEAS, 14));
    TEST_ASSERT_EQUAL_INT(3, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_MEAS, 32));
    TEST_ASSERT_EQUAL_INT(TBM_PROTO_MAX_FRAMES, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_MEAS, TBM_MAX_MOTORS));
    TEST_ASSERT_EQUAL_INT(10, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_SEQ, 20));
    TEST_ASSERT_EQUAL_INT(32, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_SEQ, 64));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_SEQ, 65));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_SEQ, 30));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_SEQ, 0));
    TEST_ASSERT_EQUAL_INT(2, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_SETPOINT, 31));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_frames_needed((tbm_bus_kind_t)2, TBM_MSG_SEQ, 2));
}

/* ---- round trips ----------------------------------------------------------------------------- */

static void test_roundtrip_sync_and_fault(void)
{
    int i;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&tx, 1234, TBM_SYNC_FLAG_RESET, &frames[0]));
    TEST_ASSERT_EQUAL_UINT8(4, frames[0].len);
    TEST_ASSERT_EQUAL_UINT8(0, frames[0].fd);
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 1233));
    TEST_ASSERT_EQUAL_INT(TBM_MSG_SYNC, msg.type);
    TEST_ASSERT_EQUAL_UINT16(1234, msg.sample);
    TEST_ASSERT_EQUAL_UINT8(TBM_SYNC_FLAG_RESET, msg.flags);
    TEST_ASSERT_EQUAL_UINT8(0xFF, msg.source);
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_sync(&tx, 1, 0x2, &frames[0]));

    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&tx, 0xFF, 77, 1, TBM_FAULT_SUPERVISOR, 0xBEEF, &frames[0]));
    TEST_ASSERT_EQUAL_UINT32(tbm_proto_id(&tx, TBM_MSG_TRIP, TBM_BUS_CLASSIC, 0xFF), frames[0].id);
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 77));
    TEST_ASSERT_EQUAL_INT(TBM_MSG_TRIP, msg.type);
    TEST_ASSERT_EQUAL_UINT8(1, msg.flags);
    TEST_ASSERT_EQUAL_UINT16(TBM_FAULT_SUPERVISOR, msg.code);
    TEST_ASSERT_EQUAL_UINT16(0xBEEF, msg.detail);
    TEST_ASSERT_EQUAL_UINT16(77, msg.sample);
    for (i = 0; i < TBM_BUS_MAX_AGENTS; ++i) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&tx, i, 300, 0, TBM_FAULT_UPSTREAM_TIMEOUT, (uint16_t)i, &frames[0]));
        TEST_ASSERT_EQUAL_UINT8(6, frames[0].len);
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 300));
        TEST_ASSERT_EQUAL_INT(TBM_MSG_FAULT, msg.type);
        TEST_ASSERT_EQUAL_UINT8(i, msg.source);
        TEST_ASSERT_EQUAL_UINT8(0, msg.flags);
        TEST_ASSERT_EQUAL_UINT16(300 & 0xFF, msg.sample);
        TEST_ASSERT_EQUAL_UINT16(i, msg.detail);
    }
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_fault(&tx, 16, 0, 0, TBM_FAULT_CONFIG, 0, &frames[0]));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_fault(&tx, 0, 0, 0, TBM_FAULT_CODE_COUNT_, 0, &frames[0]));
}

static void fill_meas(tbm_meas_t *m, int n)
{
    int i;
    memset(m, 0, sizeof(*m));
    m->omega_m_rad_s = (tbm_real_t)4.0123;
    m->omega_ref_rad_s = (tbm_real_t)4.2047;
    m->load_Nm = (tbm_real_t)90321.0;
    for (i = 0; i < n; ++i) {
        m->omega_p_rad_s[i] = (tbm_real_t)(20.0 + 0.0137 * i - 0.3 * (i % 3));
        /* every third drive's torque not measured (NaN); the others up to 1.5 T_N */
        m->drive_torque_Nm[i] = i % 3 == 2 ? (tbm_real_t)NAN : (tbm_real_t)(1170.3 + 53.1 * i);
    }
}

static void check_meas(const tbm_meas_t *got, const tbm_meas_t *want, int n)
{
    int i;
    WITHIN(STEP_W_M, want->omega_m_rad_s, got->omega_m_rad_s);
    WITHIN(STEP_W_M, want->omega_ref_rad_s, got->omega_ref_rad_s);
    WITHIN(STEP_LOAD, want->load_Nm, got->load_Nm);
    for (i = 0; i < n; ++i) {
        WITHIN(STEP_W_P, want->omega_p_rad_s[i], got->omega_p_rad_s[i]);
        if (isnan(want->drive_torque_Nm[i])) {
            TEST_ASSERT_TRUE(isnan(got->drive_torque_Nm[i])); /* "not measured" arrives as such */
        } else {
            WITHIN(STEP_DRIVE_TORQUE, want->drive_torque_Nm[i], got->drive_torque_Nm[i]);
        }
    }
}

/* Pack the measurements of n motors, decode every frame, reassemble; returns the frames used. */
static int meas_roundtrip(tbm_bus_kind_t kind, int n, uint16_t sample, int reverse)
{
    tbm_meas_t m;
    tbm_meas_asm_t a;
    int k, nf, complete = 0;
    fill_meas(&m, n);
    nf = tbm_proto_pack_meas(&tx, kind, sample, &m, n, frames, 64);
    TEST_ASSERT_EQUAL_INT(tbm_proto_frames_needed(kind, TBM_MSG_MEAS, n), nf);
    tbm_proto_meas_begin(&a, (uint8_t)(sample & 0xFFu), n);
    for (k = 0; k < nf; ++k) {
        const tbm_can_frame_t *f = &frames[reverse ? nf - 1 - k : k];
        const int ck = reverse ? nf - 1 - k : k;
        TEST_ASSERT_EQUAL_UINT8(kind == TBM_BUS_FD ? fd_len(min_int(30, 2 * n + 3 - 30 * ck)) : 8, f->len);
        TEST_ASSERT_EQUAL_UINT8(kind == TBM_BUS_FD ? 1 : 0, f->fd);
        if (reverse) {
            /* a receiver seeing the chunks in reverse order: the alive counter goes backwards */
            tbm_proto_rx_init(&rx);
        }
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(f, sample));
        TEST_ASSERT_EQUAL_INT(TBM_MSG_MEAS, msg.type);
        TEST_ASSERT_EQUAL_UINT8(reverse ? nf - 1 - k : k, msg.chunk);
        TEST_ASSERT_EQUAL_INT(0, complete);
        complete = tbm_proto_meas_add(&a, &msg);
        TEST_ASSERT_EQUAL_INT(k == nf - 1 ? 1 : 0, complete);
    }
    check_meas(&a.meas, &m, n);
    /* once complete, a repeated chunk does not complete it again */
    TEST_ASSERT_EQUAL_INT(0, tbm_proto_meas_add(&a, &msg));
    return nf;
}

static void test_meas_reassembly_n1_n4_n32(void)
{
    static const int ns[3] = {1, 4, 32};
    int i;
    for (i = 0; i < 3; ++i) {
        TEST_ASSERT_EQUAL_INT(2 + ns[i], meas_roundtrip(TBM_BUS_CLASSIC, ns[i], (uint16_t)(100 + i), 0));
        TEST_ASSERT_EQUAL_INT((2 * ns[i] + 3 + 29) / 30, meas_roundtrip(TBM_BUS_FD, ns[i], (uint16_t)(200 + i), 0));
        (void)meas_roundtrip(TBM_BUS_CLASSIC, ns[i], (uint16_t)(300 + i), 1);
        (void)meas_roundtrip(TBM_BUS_FD, ns[i], (uint16_t)(400 + i), 1);
    }
}

static void test_meas_assembly_ignores_others(void)
{
    tbm_meas_t m;
    tbm_meas_asm_t a;
    int nf, k;
    fill_meas(&m, 4);
    nf = tbm_proto_pack_meas(&tx, TBM_BUS_CLASSIC, 50, &m, 4, frames, 64);
    tbm_proto_meas_begin(&a, 51, 4);   /* another sample */
    for (k = 0; k < nf; ++k) {
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[k], 50));
        TEST_ASSERT_EQUAL_INT(0, tbm_proto_meas_add(&a, &msg));
    }
    tbm_proto_meas_begin(&a, 50, 0);   /* invalid motor count: never completes */
    TEST_ASSERT_EQUAL_INT(0, tbm_proto_meas_add(&a, &msg));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_meas(&tx, TBM_BUS_CLASSIC, 50, &m, 4, frames, nf - 1));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_meas(&tx, TBM_BUS_CLASSIC, 50, &m, 0, frames, 64));
    /* a chunk of the other bus kind restarts the collection */
    tbm_proto_meas_begin(&a, 52, 4);
    nf = tbm_proto_pack_meas(&tx, TBM_BUS_CLASSIC, 52, &m, 4, frames, 64);
    for (k = 0; k < nf - 1; ++k) {   /* all but the last: incomplete (and the shared alive counter in step) */
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[k], 52));
        TEST_ASSERT_EQUAL_INT(0, tbm_proto_meas_add(&a, &msg));
    }
    (void)decode(&frames[nf - 1], 52);   /* received, not added */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_meas(&tx, TBM_BUS_FD, 52, &m, 4, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 52));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_meas_add(&a, &msg));
    check_meas(&a.meas, &m, 4);
}

static void seq_roundtrip(tbm_bus_kind_t kind, int agent, int n_z)
{
    tbm_real_t z[64];
    int i, k, nf, slots = kind == TBM_BUS_FD ? TBM_PROTO_VALUES_FD : TBM_PROTO_VALUES_CLASSIC;
    for (i = 0; i < n_z; ++i) {
        z[i] = (tbm_real_t)(i % 7 == 0 ? 0.0 : (i % 11 == 0 ? 1.0 : 0.5 + 0.37 * sin(0.9 * i)));
    }
    nf = tbm_proto_pack_seq(&tx, kind, agent, 513, 3, TBM_SEQ_FLAG_CONVERGED | TBM_SEQ_FLAG_FINAL, z, n_z, frames, 64);
    TEST_ASSERT_EQUAL_INT((n_z + slots - 1) / slots, nf);
    for (k = 0; k < nf; ++k) {
        TEST_ASSERT_EQUAL_UINT32(tbm_proto_id(&tx, TBM_MSG_SEQ, kind, agent), frames[k].id);
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[k], 513));
        TEST_ASSERT_EQUAL_INT(TBM_MSG_SEQ, msg.type);
        TEST_ASSERT_EQUAL_UINT8(agent, msg.source);
        TEST_ASSERT_EQUAL_UINT8(k, msg.chunk);
        TEST_ASSERT_EQUAL_UINT8(3, msg.iteration);
        TEST_ASSERT_EQUAL_UINT8(TBM_SEQ_FLAG_CONVERGED | TBM_SEQ_FLAG_FINAL, msg.flags);
        TEST_ASSERT_EQUAL_UINT16(513 & 0xFF, msg.sample);
        if (kind == TBM_BUS_FD) {
            /* right-sized: the chunk's values, in the smallest FD length that holds them */
            TEST_ASSERT_EQUAL_UINT8(fd_len(min_int(slots, n_z - k * slots)), frames[k].len);
            TEST_ASSERT_EQUAL_UINT8(min_int(slots, (frames[k].len - 4) / 2), msg.n_values);
        } else {
            TEST_ASSERT_EQUAL_UINT8(slots, msg.n_values);
        }
        for (i = 0; i < (int)msg.n_values; ++i) {
            const int g = k * slots + i;
            WITHIN(STEP_Z, g < n_z ? z[g] : 0.0, msg.values[i]);
        }
    }
}

static void test_roundtrip_seq_classic_fd(void)
{
    seq_roundtrip(TBM_BUS_CLASSIC, 0, 20);
    seq_roundtrip(TBM_BUS_CLASSIC, 15, 1);
    seq_roundtrip(TBM_BUS_CLASSIC, 7, 64);
    seq_roundtrip(TBM_BUS_FD, 0, 20);
    seq_roundtrip(TBM_BUS_FD, 15, 64);
}

static void test_seq_argument_checks(void)
{
    tbm_real_t z[2] = {0.5f, 0.5f};
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 0, 1, 0, 0, z, 2, frames, 64));   /* p = 0 */
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 0, 1, 16, 0, z, 2, frames, 64));  /* p = 16 */
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 16, 1, 1, 0, z, 2, frames, 64));  /* agent */
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 0, 1, 1, 0x01, z, 2, frames, 64)); /* flags */
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 0, 1, 1, 0, z, 2, frames, 0));    /* max */
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 0, 1, 1, 0, NULL, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 0, 1, 15, 0, z, 2, frames, 64));
}

static void setpoint_roundtrip(tbm_bus_kind_t kind, int agent, int count)
{
    tbm_real_t t[TBM_MAX_MOTORS];
    int i, k, nf, slots = kind == TBM_BUS_FD ? TBM_PROTO_VALUES_FD : TBM_PROTO_VALUES_CLASSIC;
    for (i = 0; i < count; ++i) {
        t[i] = (tbm_real_t)(i == 0 ? 0.0 : (i == 1 ? 1500.0 : 771.09 + 13.37 * i));
    }
    nf = tbm_proto_pack_setpoint(&tx, kind, agent, 9, t, count, frames, 64);
    TEST_ASSERT_EQUAL_INT((count + slots - 1) / slots, nf);
    for (k = 0; k < nf; ++k) {
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[k], 9));
        TEST_ASSERT_EQUAL_INT(TBM_MSG_SETPOINT, msg.type);
        TEST_ASSERT_EQUAL_UINT8(agent, msg.source);
        TEST_ASSERT_EQUAL_UINT8(kind == TBM_BUS_FD, msg.fd);
        TEST_ASSERT_EQUAL_UINT8(k, msg.chunk);
        TEST_ASSERT_EQUAL_UINT8(kind == TBM_BUS_FD ? fd_len(min_int(slots, count - k * slots)) : 8, frames[k].len);
        for (i = 0; i < slots && k * slots + i < count; ++i) {
            WITHIN(STEP_T, t[k * slots + i], msg.values[i]);
        }
    }
}

static void test_roundtrip_setpoint_classic_fd(void)
{
    setpoint_roundtrip(TBM_BUS_CLASSIC, 0, 2);
    setpoint_roundtrip(TBM_BUS_CLASSIC, 3, 5);
    setpoint_roundtrip(TBM_BUS_CLASSIC, 15, TBM_MAX_MOTORS);
    setpoint_roundtrip(TBM_BUS_FD, 1, 2);
    setpoint_roundtrip(TBM_BUS_FD, 2, TBM_MAX_MOTORS);
}

static void test_roundtrip_status_pages(void)
{
    tbm_status_t st, got;
    int k, c;
    memset(&st, 0, sizeof(st));
    st.mode = TBM_MODE_PARALLEL;
    st.iterations_used = 3;
    st.converged = 1;
    st.conv_residual_Nm = (tbm_real_t)0.1234;
    st.qp_residual = (tbm_real_t)2.5e-5;
    st.compute_us = 1234;
    st.compute_count = 987654321u;
    for (c = 1; c < TBM_RX_CLASS_COUNT_; ++c) {
        st.rejects[c] = (uint8_t)(10 * c);
    }
    st.timeouts = 4;
    st.substituted = 5;
    st.bus_errors = 6;
    st.faults = 7;
    st.saturated = 8;
    TEST_ASSERT_EQUAL_INT(TBM_PROTO_STATUS_PAGES, tbm_proto_pack_status(&tx, 5, 40, &st, frames, 64));
    memset(&got, 0, sizeof(got));
    for (k = 0; k < TBM_PROTO_STATUS_PAGES; ++k) {
        TEST_ASSERT_EQUAL_UINT8(8, frames[k].len);
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[k], 40));
        TEST_ASSERT_EQUAL_INT(TBM_MSG_STATUS, msg.type);
        TEST_ASSERT_EQUAL_UINT8(5, msg.source);
        TEST_ASSERT_EQUAL_UINT8(k, msg.chunk);
        /* merge the page's fields */
        got.mode |= msg.status.mode;
        got.iterations_used |= msg.status.iterations_used;
        got.converged |= msg.status.converged;
        got.conv_residual_Nm += msg.status.conv_residual_Nm;
        got.qp_residual += msg.status.qp_residual;
        got.compute_us |= msg.status.compute_us;
        got.compute_count |= msg.status.compute_count;
        for (c = 0; c < TBM_RX_CLASS_COUNT_; ++c) {
            got.rejects[c] = (uint8_t)(got.rejects[c] | msg.status.rejects[c]);
        }
        got.timeouts |= msg.status.timeouts;
        got.substituted |= msg.status.substituted;
        got.bus_errors |= msg.status.bus_errors;
        got.faults |= msg.status.faults;
        got.saturated |= msg.status.saturated;
    }
    TEST_ASSERT_EQUAL_UINT8(st.mode, got.mode);
    TEST_ASSERT_EQUAL_UINT8(3, got.iterations_used);
    TEST_ASSERT_EQUAL_UINT8(1, got.converged);
    WITHIN(0.01, 0.1234, got.conv_residual_Nm);
    WITHIN(1e-6, 2.5e-5, got.qp_residual);
    TEST_ASSERT_EQUAL_UINT32(1234, got.compute_us);
    TEST_ASSERT_EQUAL_UINT32(987654321u, got.compute_count);
    for (c = 1; c < TBM_RX_CLASS_COUNT_; ++c) {
        TEST_ASSERT_EQUAL_UINT8(10 * c, got.rejects[c]);
    }
    TEST_ASSERT_EQUAL_UINT8(4, got.timeouts);
    TEST_ASSERT_EQUAL_UINT8(5, got.substituted);
    TEST_ASSERT_EQUAL_UINT8(6, got.bus_errors);
    TEST_ASSERT_EQUAL_UINT8(7, got.faults);
    TEST_ASSERT_EQUAL_UINT8(8, got.saturated);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_status_page(&tx, 5, 41, 4, &st, &frames[0]));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_status_page(&tx, 5, 41, TBM_PROTO_STATUS_PAGES, &st, &frames[0]));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_pack_status(&tx, 5, 41, &st, frames, TBM_PROTO_STATUS_PAGES - 1));
}

/* ---- saturation ------------------------------------------------------------------------------ */

static void test_saturation_on_overflow(void)
{
    tbm_meas_t m;
    tbm_real_t z[2] = {(tbm_real_t)1.7, (tbm_real_t)-0.2};
    tbm_real_t t[2] = {(tbm_real_t)5000.0, (tbm_real_t)-5000.0};
    tbm_status_t st;
    tbm_real_t lo, hi;
    int k;
    memset(&m, 0, sizeof(m));
    m.omega_m_rad_s = (tbm_real_t)4.0;         /* in range: not counted */
    m.omega_ref_rad_s = (tbm_real_t)4.1;
    m.load_Nm = (tbm_real_t)9.0e4;
    m.omega_p_rad_s[0] = (tbm_real_t)20.0;
    m.omega_p_rad_s[1] = (tbm_real_t)-20.0;
    TEST_ASSERT_EQUAL_INT(4, tbm_proto_pack_meas(&tx, TBM_BUS_CLASSIC, 1, &m, 2, frames, 64));
    TEST_ASSERT_EQUAL_UINT32(0u, tx.saturated);
    m.omega_m_rad_s = (tbm_real_t)50.0;        /* > 32.767 */
    m.omega_ref_rad_s = (tbm_real_t)-50.0;
    m.load_Nm = (tbm_real_t)4.0e7;             /* > 16.38 MN m */
    m.omega_p_rad_s[0] = (tbm_real_t)100.0;    /* > 65.534 */
    m.omega_p_rad_s[1] = (tbm_real_t)NAN;
    m.drive_torque_Nm[0] = (tbm_real_t)5000.0; /* > 3276.7 */
    m.drive_torque_Nm[1] = (tbm_real_t)NAN;    /* not measured: its own raw value, not counted */
    TEST_ASSERT_EQUAL_INT(4, tbm_proto_pack_meas(&tx, TBM_BUS_CLASSIC, 1, &m, 2, frames, 64));
    for (k = 0; k < 4; ++k) {
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[k], 1));
        if (k == 0) {
            TEST_ASSERT_DOUBLE_WITHIN(1e-4, 32.767, msg.values[0]);
            TEST_ASSERT_DOUBLE_WITHIN(1e-4, -32.768, msg.values[1]);
        } else if (k == 1) {
            TEST_ASSERT_DOUBLE_WITHIN(1.0, 32767.0 * 500.0, msg.values[0]);
        } else if (k == 2) {
            TEST_ASSERT_DOUBLE_WITHIN(1e-4, 65.534, msg.values[0]);
            TEST_ASSERT_DOUBLE_WITHIN(1e-2, 3276.7, msg.values[1]);
        } else {
            TEST_ASSERT_DOUBLE_WITHIN(1e-9, 0.0, msg.values[0]);   /* NaN is sent as 0 */
            TEST_ASSERT_TRUE(isnan(msg.values[1]));                /* a drive torque: "not measured" */
        }
    }
    TEST_ASSERT_EQUAL_UINT32(6u, tx.saturated);   /* every clamped value and the NaN speed counted */
    /* below the range: the lowest finite value, counted (the raw value below it means "not measured") */
    m.drive_torque_Nm[1] = (tbm_real_t)-5000.0;
    TEST_ASSERT_EQUAL_INT(4, tbm_proto_pack_meas(&tx, TBM_BUS_CLASSIC, 1, &m, 2, frames, 64));
    for (k = 0; k < 4; ++k) {
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[k], 1));
    }
    tbm_proto_drive_torque_range(&lo, &hi);
    TEST_ASSERT_DOUBLE_WITHIN(1e-2, -3276.7, lo);
    TEST_ASSERT_DOUBLE_WITHIN(1e-2, 3276.7, hi);
    TEST_ASSERT_DOUBLE_WITHIN(1e-2, lo, msg.values[1]);
    TEST_ASSERT_EQUAL_UINT32(6u + 7u, tx.saturated); /* again the 6 of above, and -5000 */
    tx.saturated = 5u; /* the counts below as before the drive torques */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 0, 1, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 1));
    TEST_ASSERT_DOUBLE_WITHIN(1e-9, 1.0, msg.values[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-9, 0.0, msg.values[1]);
    TEST_ASSERT_EQUAL_UINT32(7u, tx.saturated);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_setpoint(&tx, TBM_BUS_CLASSIC, 0, 1, t, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 1));
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 1638.35, msg.values[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, -1638.4, msg.values[1]);
    TEST_ASSERT_EQUAL_UINT32(9u, tx.saturated);
    /* the range tbm_bus_init() checks the limits against is where the frames clamp (FD too) */
    tbm_proto_setpoint_range(&lo, &hi);
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, -1638.4, lo);
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 1638.35, hi);
    t[0] = hi;
    t[1] = lo;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_setpoint(&tx, TBM_BUS_FD, 0, 1, t, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 1));
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, hi, msg.values[0]);
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, lo, msg.values[1]);
    TEST_ASSERT_EQUAL_UINT32(9u, tx.saturated);
    memset(&st, 0, sizeof(st));
    st.conv_residual_Nm = (tbm_real_t)1e4;     /* > 655.35 */
    st.iterations_used = 200;
    st.qp_residual = (tbm_real_t)1.0;          /* > 0.065535 */
    st.compute_us = 1000000u;                  /* > 65535 */
    st.mode = 3;
    TEST_ASSERT_EQUAL_INT(TBM_PROTO_STATUS_PAGES, tbm_proto_pack_status(&tx, 0, 1, &st, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 1));
    TEST_ASSERT_DOUBLE_WITHIN(1e-3, 655.35, msg.status.conv_residual_Nm);
    TEST_ASSERT_EQUAL_UINT8(200, msg.status.iterations_used);
    TEST_ASSERT_EQUAL_UINT8(3, msg.status.mode);
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[1], 1));
    TEST_ASSERT_DOUBLE_WITHIN(1e-7, 0.065535, msg.status.qp_residual);
    TEST_ASSERT_EQUAL_UINT32(65535u, msg.status.compute_us);
    TEST_ASSERT_EQUAL_UINT32(9u, tx.saturated);   /* status values saturate by design: not counted */
}

/* ---- receiver checks ------------------------------------------------------------------------- */

static void expect_counts(const uint32_t *want)
{
    int c;
    for (c = 0; c < TBM_RX_CLASS_COUNT_; ++c) {
        TEST_ASSERT_EQUAL_UINT32_MESSAGE(want[c], rx.rejects[c], tbm_rx_class_str((tbm_rx_class_t)c));
    }
}

static void test_every_rejection_class_counted_separately(void)
{
    uint32_t want[TBM_RX_CLASS_COUNT_] = {0};
    tbm_real_t z[2] = {0.25f, 0.75f};
    tbm_can_frame_t f;
    int i;
    /* accepted */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 10, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 10));
    want[TBM_RX_OK]++;
    expect_counts(want);
    /* repeated counter: the same frame again */
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_COUNTER, decode(&frames[0], 10));
    want[TBM_RX_BAD_COUNTER]++;
    expect_counts(want);
    /* bad CRC: one payload bit flipped */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 10, 1, 0, z, 2, frames, 64));
    f = frames[0];
    f.data[5] ^= 0x10u;
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_CRC, decode(&f, 10));
    want[TBM_RX_BAD_CRC]++;
    f = frames[0];
    f.data[0] ^= 0x01u;
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_CRC, decode(&f, 10));
    want[TBM_RX_BAD_CRC]++;
    expect_counts(want);
    /* the intact frame is still accepted (a rejected frame does not advance the counter) */
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 10));
    want[TBM_RX_OK]++;
    /* stale counter: skip 4 frames (delta 5), then the next one is accepted (resynchronised) */
    for (i = 0; i < 4; ++i) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 10, 1, 0, z, 2, frames, 64));
    }
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 10, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_STALE_COUNTER, decode(&frames[0], 10));
    want[TBM_RX_STALE_COUNTER]++;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 10, 1, 0, z, 2, frames + 1, 63));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[1], 10));
    want[TBM_RX_OK]++;
    /* an old frame (counter one behind: delta 15) is stale too */
    TEST_ASSERT_EQUAL_INT(TBM_RX_STALE_COUNTER, decode(&frames[0], 10));
    want[TBM_RX_STALE_COUNTER]++;
    expect_counts(want);
    /* up to two lost frames (delta 3) are accepted */
    setUp();
    memset(want, 0, sizeof(want));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 10, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 10));
    for (i = 0; i < 3; ++i) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 10, 1, 0, z, 2, frames, 64));
    }
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 10));
    want[TBM_RX_OK] = 2;
    expect_counts(want);
    /* unknown identifiers: unused, extended, beyond 11 bits */
    f = frames[0];
    f.id = 0x7FFu;
    reseal(&f);
    TEST_ASSERT_EQUAL_INT(TBM_RX_UNKNOWN_ID, decode(&f, 10));
    f.id = 0x210u;   /* SEQ range of agent 16 */
    reseal(&f);
    TEST_ASSERT_EQUAL_INT(TBM_RX_UNKNOWN_ID, decode(&f, 10));
    f = frames[0];
    f.id = 0x80000000u | frames[0].id;   /* extended: never the standard identifier with these low bits */
    TEST_ASSERT_EQUAL_INT(TBM_RX_UNKNOWN_ID, decode(&f, 10));
    want[TBM_RX_UNKNOWN_ID] += 3;
    expect_counts(want);
    /* unknown multiplexer value: a MEAS chunk the DBC does not define */
    {
        tbm_meas_t m;
        fill_meas(&m, 1);
        TEST_ASSERT_EQUAL_INT(3, tbm_proto_pack_meas(&tx, TBM_BUS_CLASSIC, 10, &m, 1, frames, 64));
        f = frames[2];
        f.data[3] = 0xF0u;
        reseal(&f);
        TEST_ASSERT_EQUAL_INT(TBM_RX_UNKNOWN_ID, decode(&f, 10));
        want[TBM_RX_UNKNOWN_ID]++;
    }
    /* wrong length: a classic SEQ frame of 7 bytes, an FD SEQ frame of 10 */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 10, 1, 0, z, 2, frames, 64));
    f = frames[0];
    f.len = 7;
    reseal(&f);
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_LENGTH, decode(&f, 10));
    f = frames[0];
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_FD, 2, 10, 1, 0, z, 2, &f, 1));
    f.len = 10; /* not an FD length (right-sized FD frames take 8, 12, .., 64 bytes) */
    reseal(&f);
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_LENGTH, decode(&f, 10));
    want[TBM_RX_BAD_LENGTH] += 2;
    expect_counts(want);
    /* wrong FD flag: a classic-only message (STATUS, CONFIG) as FD frame. (Under the CANOPEN plan
     * SEQ, SETPOINT and MEAS share one identifier between their variants and the FD flag picks the
     * layout: a wrong flag there fails the length check; test_canopen.c checks the LEGACY case.) */
    {
        tbm_status_t st;
        memset(&st, 0, sizeof(st));
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_status_page(&tx, 2, 10, 0, &st, &f));
    }
    f.fd = 1;
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_FD, decode(&f, 10));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&tx, 10, 0x1234u, &f));
    f.fd = 1;
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_FD, decode(&f, 10));
    want[TBM_RX_BAD_FD] += 2;
    expect_counts(want);
    /* the intact classic frame after all this */
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 10));
    want[TBM_RX_OK]++;
    /* past sample: sample 9 when the receiver is at 10; 8-bit wrap (255 at 256 + 3 is past, 2 at 255 is not) */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 9, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, decode(&frames[0], 10));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 255, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, decode(&frames[0], 256 + 3));
    want[TBM_RX_PAST_SAMPLE] += 2;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 258, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 255));   /* a future frame is accepted */
    want[TBM_RX_OK]++;
    /* the boundary: 128 samples back is past, 127 ahead is not */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 200 - 128, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, decode(&frames[0], 200));
    want[TBM_RX_PAST_SAMPLE]++;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 2, 200 + 127, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 200));
    want[TBM_RX_OK]++;
    /* SYNC must be newer (16 bit), unless it resets */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&tx, 10, 0, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, decode(&frames[0], 10));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&tx, 0xFFFF, 0, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, decode(&frames[0], 3));
    want[TBM_RX_PAST_SAMPLE] += 2;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&tx, 2, 0, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 0xFFFE));   /* wraps: newer */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&tx, 0, TBM_SYNC_FLAG_RESET, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 500));      /* reset: any sample */
    want[TBM_RX_OK] += 2;
    /* TRIP and FAULT are never rejected for their sample: sample 100 at 200 is in the past (8-bit
     * distance 156), where a SEQ would be rejected */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&tx, 0xFF, 100, 1, TBM_FAULT_SUPERVISOR, 0, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 200));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&tx, 4, 100, 0, TBM_FAULT_REJECTS, 0, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 200));
    want[TBM_RX_OK] += 2;
    expect_counts(want);
    /* NULL arguments are not counted */
    TEST_ASSERT_EQUAL_INT(TBM_RX_UNKNOWN_ID, tbm_proto_decode(&rx, NULL, 0, &msg));
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_COUNTER, tbm_proto_decode(&rx, &frames[0], 200, NULL));   /* msg may be NULL */
    want[TBM_RX_BAD_COUNTER]++;
    expect_counts(want);
}

static void test_restarted_sender_recovers(void)
{
    tbm_proto_tx_t tx2;
    tbm_real_t z[2] = {0.5f, 0.5f};
    int i;
    for (i = 0; i < 7; ++i) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx, TBM_BUS_CLASSIC, 1, 20, 1, 0, z, 2, frames, 64));
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 20));
    }
    /* the sender restarts: its counters start at 0 again (last seen: 6, delta 10) */
    tbm_proto_tx_init(&tx2);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx2, TBM_BUS_CLASSIC, 1, 21, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_STALE_COUNTER, decode(&frames[0], 21));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx2, TBM_BUS_CLASSIC, 1, 21, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 21));
    /* the counter wraps mod 16 */
    for (i = 0; i < 40; ++i) {
        TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx2, TBM_BUS_CLASSIC, 1, 21, 1, 0, z, 2, frames, 64));
        TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 21));
    }
    /* identifiers are independent: agent 2's counter is its own */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_seq(&tx2, TBM_BUS_CLASSIC, 2, 21, 1, 0, z, 2, frames, 64));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, decode(&frames[0], 21));
}

static void test_messages(void)
{
    int c;
    for (c = 0; c <= TBM_RX_CLASS_COUNT_; ++c) {
        TEST_ASSERT_NOT_NULL(tbm_rx_class_str((tbm_rx_class_t)c));
    }
    TEST_ASSERT_EQUAL_STRING("unknown receive verdict", tbm_rx_class_str(TBM_RX_CLASS_COUNT_));
    for (c = 0; c <= TBM_FAULT_CODE_COUNT_; ++c) {
        TEST_ASSERT_NOT_NULL(tbm_fault_str((tbm_fault_t)c));
    }
    TEST_ASSERT_EQUAL_STRING("unknown fault", tbm_fault_str(TBM_FAULT_CODE_COUNT_));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_crc8_check_value);
    RUN_TEST(test_codec_motorola_and_signed);
    RUN_TEST(test_codec_tables_match_the_api);
    RUN_TEST(test_roundtrip_sync_and_fault);
    RUN_TEST(test_meas_reassembly_n1_n4_n32);
    RUN_TEST(test_meas_assembly_ignores_others);
    RUN_TEST(test_roundtrip_seq_classic_fd);
    RUN_TEST(test_seq_argument_checks);
    RUN_TEST(test_roundtrip_setpoint_classic_fd);
    RUN_TEST(test_roundtrip_status_pages);
    RUN_TEST(test_saturation_on_overflow);
    RUN_TEST(test_every_rejection_class_counted_separately);
    RUN_TEST(test_restarted_sender_recovers);
    RUN_TEST(test_messages);
    return UNITY_END();
}

/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of the receiver's E2E checks (tbm_proto.h, checks 1..7) at the edges the other
 * protocol tests do not reach: frames longer than their identifier's length, the fail-safe
 * frames (TRIP, FAULT, CONFIG) of a sample that lies in the past, and the chunk limit of a
 * sequence. Written for the mutants of tools/mutants.toml that survived test_proto.c.
 */
#include <string.h>

#include "unity.h"
#include "tbm/tbm.h"

static tbm_proto_tx_t tx;
static tbm_proto_rx_t rx;
static tbm_can_frame_t frames[TBM_PROTO_MAX_FRAMES];
static tbm_msg_t msg;

void setUp(void)
{
    tbm_proto_tx_init(&tx);
    tbm_proto_rx_init(&rx);
}
void tearDown(void) {}

/* A frame with its payload extended to len bytes (zeros) and a valid CRC over them. */
static tbm_can_frame_t lengthened(const tbm_can_frame_t *f, uint8_t len)
{
    tbm_can_frame_t g = *f;
    g.len = len;
    g.data[0] = tbm_proto_crc8(g.id, g.data, g.len);
    return g;
}

/* The length is the identifier's, exactly: a longer frame is not the frame the DBC defines
 * (its extra bytes would be ignored silently), whatever its CRC says. */
static void test_frames_longer_than_their_identifier_are_rejected(void)
{
    tbm_meas_t m;
    tbm_can_frame_t g;
    memset(&m, 0, sizeof(m));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&tx, 5, 0, &frames[0])); /* 4 bytes */
    g = lengthened(&frames[0], 8);
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_LENGTH, tbm_proto_decode(&rx, &g, 4, &msg));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&tx, 0xFF, 5, 1, TBM_FAULT_SUPERVISOR, 0, &frames[0])); /* 6 */
    g = lengthened(&frames[0], 7);
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_LENGTH, tbm_proto_decode(&rx, &g, 4, &msg));
    TEST_ASSERT_TRUE(tbm_proto_pack_meas(&tx, TBM_BUS_FD, 5, &m, 4, frames, TBM_PROTO_MAX_FRAMES) == 1);
    g = frames[0];
    g.len = 10; /* not an FD length */
    g.data[0] = tbm_proto_crc8(g.id, g.data, g.len);
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_LENGTH, tbm_proto_decode(&rx, &g, 4, &msg));
    TEST_ASSERT_EQUAL_UINT32(3u, rx.rejects[TBM_RX_BAD_LENGTH]);
    /* the frames as packed are fine */
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &frames[0], 4, &msg));
}

/* Right-sized FD frames: the packer sends the smallest FD length that holds a chunk's values; the
 * receiver accepts any FD length up to the DBC's for MEAS_FD, SEQ_FD and SETPOINT_FD (only), and
 * a consumer ignores a chunk shorter than its values. */
static void test_fd_frames_are_right_sized(void)
{
    tbm_meas_t m;
    tbm_msg_t got;
    tbm_meas_asm_t a;
    tbm_can_frame_t g;
    const tbm_real_t t[2] = {100.0f, 200.0f};
    memset(&m, 0, sizeof(m));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_setpoint(&tx, TBM_BUS_FD, 3, 5, t, 2, frames, TBM_PROTO_MAX_FRAMES));
    TEST_ASSERT_EQUAL_UINT8(8, frames[0].len); /* 4 header bytes + 2 x 16 bit */
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &frames[0], 4, &got));
    TEST_ASSERT_EQUAL_UINT8(2, got.n_values);
    /* padded to 64 bytes (and resealed): still accepted, the padding decodes as zero values */
    g = lengthened(&frames[0], 64);
    tbm_proto_rx_init(&rx); /* the same alive counter again */
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &g, 4, &got));
    TEST_ASSERT_EQUAL_UINT8(30, got.n_values);
    /* 32 motors: 67 values, chunks 0 and 1 full (64 bytes), chunk 2 the 7 left (20 bytes) */
    TEST_ASSERT_EQUAL_INT(3, tbm_proto_pack_meas(&tx, TBM_BUS_FD, 5, &m, 32, frames, TBM_PROTO_MAX_FRAMES));
    TEST_ASSERT_EQUAL_UINT8(64, frames[0].len);
    TEST_ASSERT_EQUAL_UINT8(64, frames[1].len);
    TEST_ASSERT_EQUAL_UINT8(20, frames[2].len);
    /* a chunk cut short (8 bytes: 2 of its 7 values, resealed) does not complete the set */
    tbm_proto_meas_begin(&a, 5, 32);
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &frames[0], 4, &got));
    TEST_ASSERT_EQUAL_INT(0, tbm_proto_meas_add(&a, &got));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &frames[1], 4, &got));
    TEST_ASSERT_EQUAL_INT(0, tbm_proto_meas_add(&a, &got));
    g = frames[2];
    g.len = 8;
    g.data[0] = tbm_proto_crc8(g.id, g.data, g.len);
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &g, 4, &got));
    TEST_ASSERT_EQUAL_INT(0, tbm_proto_meas_add(&a, &got));
    /* classic and the fixed FD frames keep their one length: a SYNC of 8 bytes is rejected */
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_sync(&tx, 5, 0, &frames[0]));
    g = lengthened(&frames[0], 8);
    TEST_ASSERT_EQUAL_INT(TBM_RX_BAD_LENGTH, tbm_proto_decode(&rx, &g, 4, &got));
}

/* TRIP and FAULT are never rejected for their sample (a stop must get through), nor is CONFIG
 * (not sample data): here 100 samples behind the receiver (8-bit distance 156, in the past),
 * where a SETPOINT is rejected. */
static void test_fail_safe_frames_of_a_past_sample_are_accepted(void)
{
    const tbm_real_t T[2] = {(tbm_real_t)100.0, (tbm_real_t)200.0};
    const uint16_t current = 200u, old = 100u;
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_setpoint(&tx, TBM_BUS_CLASSIC, 1, old, T, 2, frames, TBM_PROTO_MAX_FRAMES));
    TEST_ASSERT_EQUAL_INT(TBM_RX_PAST_SAMPLE, tbm_proto_decode(&rx, &frames[0], current, &msg));
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&tx, 0xFF, old, 1, TBM_FAULT_SUPERVISOR, 7, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &frames[0], current, &msg));
    TEST_ASSERT_EQUAL_INT(TBM_MSG_TRIP, msg.type);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&tx, 1, old, 1, TBM_FAULT_QP_NONFINITE, 3, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &frames[0], current, &msg));
    TEST_ASSERT_EQUAL_INT(TBM_MSG_TRIP, msg.type);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_fault(&tx, 1, old, 0, TBM_FAULT_REJECTS, 3, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &frames[0], current, &msg));
    TEST_ASSERT_EQUAL_INT(TBM_MSG_FAULT, msg.type);
    TEST_ASSERT_EQUAL_INT(1, tbm_proto_pack_config(&tx, old, 0x12345678u, &frames[0]));
    TEST_ASSERT_EQUAL_INT(TBM_RX_OK, tbm_proto_decode(&rx, &frames[0], current, &msg));
    TEST_ASSERT_EQUAL_INT(TBM_MSG_CONFIG, msg.type);
    TEST_ASSERT_EQUAL_UINT32(0x12345678u, msg.hash);
}

/* A sequence has at most 32 chunks (the 5-bit chunk index): one value more has no frames. */
static void test_sequence_chunk_limit(void)
{
    TEST_ASSERT_EQUAL_INT(32, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_SEQ, 32 * TBM_PROTO_VALUES_CLASSIC));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_frames_needed(TBM_BUS_CLASSIC, TBM_MSG_SEQ, 32 * TBM_PROTO_VALUES_CLASSIC + 1));
    TEST_ASSERT_EQUAL_INT(32, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_SEQ, 32 * TBM_PROTO_VALUES_FD));
    TEST_ASSERT_EQUAL_INT(-1, tbm_proto_frames_needed(TBM_BUS_FD, TBM_MSG_SEQ, 32 * TBM_PROTO_VALUES_FD + 1));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_frames_longer_than_their_identifier_are_rejected);
    RUN_TEST(test_fd_frames_are_right_sized);
    RUN_TEST(test_fail_safe_frames_of_a_past_sample_are_accepted);
    RUN_TEST(test_sequence_chunk_limit);
    return UNITY_END();
}

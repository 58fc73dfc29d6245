/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Unit tests of tbm_slcan.h: the SLCAN (Lawicel ASCII) codec and the adapter's commands.
 * Expected lines are written out by hand from the Lawicel format and the CAN FD DLC table
 * (ISO 11898-1); they are the lines python-can's slcan interface writes for the same frames.
 */
#include <string.h>

#include "unity.h"
#include "tbm/tbm_slcan.h"

void setUp(void) {}
void tearDown(void) {}

static tbm_can_frame_t frame(uint32_t id, int len, int fd)
{
    tbm_can_frame_t f;
    int i;
    memset(&f, 0, sizeof(f));
    f.id = id;
    f.len = (uint8_t)len;
    f.fd = (uint8_t)fd;
    for (i = 0; i < len; ++i) {
        f.data[i] = (uint8_t)(0x11 * (i + 1) + i / 16);
    }
    return f;
}

static void roundtrip(const tbm_can_frame_t *f, unsigned flags)
{
    char line[TBM_SLCAN_LINE_MAX + 2];
    tbm_can_frame_t g;
    unsigned gf = 99u;
    const int n = tbm_slcan_encode(f, flags, line, (int)sizeof(line));
    TEST_ASSERT_GREATER_THAN_INT(0, n);
    TEST_ASSERT_EQUAL_CHAR('\r', line[n - 1]);
    TEST_ASSERT_EQUAL_CHAR('\0', line[n]);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_FRAME, tbm_slcan_decode(line, n - 1, &g, &gf));
    TEST_ASSERT_EQUAL_UINT(flags, gf);
    TEST_ASSERT_EQUAL_UINT32(f->id, g.id);
    TEST_ASSERT_EQUAL_UINT8(f->len, g.len);
    TEST_ASSERT_EQUAL_UINT8(f->fd, g.fd);
    if ((flags & TBM_SLCAN_F_RTR) == 0u && f->len > 0u) {
        TEST_ASSERT_EQUAL_UINT8_ARRAY(f->data, g.data, f->len);
    }
}

static void test_classic_lines_exact(void)
{
    char line[64];
    tbm_can_frame_t f = frame(0x123, 3, 0);
    TEST_ASSERT_EQUAL_INT(12, tbm_slcan_encode(&f, 0u, line, (int)sizeof(line)));
    TEST_ASSERT_EQUAL_STRING("t1233112233\r", line);
    TEST_ASSERT_EQUAL_INT(17, tbm_slcan_encode(&f, TBM_SLCAN_F_EXT, line, (int)sizeof(line)));
    TEST_ASSERT_EQUAL_STRING("T000001233112233\r", line);
    f = frame(0x7FF, 0, 0);
    TEST_ASSERT_EQUAL_INT(6, tbm_slcan_encode(&f, 0u, line, (int)sizeof(line)));
    TEST_ASSERT_EQUAL_STRING("t7FF0\r", line);
    f = frame(0x100, 2, 0);
    TEST_ASSERT_EQUAL_INT(6, tbm_slcan_encode(&f, TBM_SLCAN_F_RTR, line, (int)sizeof(line)));
    TEST_ASSERT_EQUAL_STRING("r1002\r", line);
}

static void test_fd_lines_exact(void)
{
    char line[TBM_SLCAN_LINE_MAX + 2];
    tbm_can_frame_t f = frame(0x2A5, 12, 1);
    TEST_ASSERT_EQUAL_INT(30, tbm_slcan_encode(&f, 0u, line, (int)sizeof(line)));
    TEST_ASSERT_EQUAL_STRING("d2A59112233445566778899AABBCC\r", line);
    TEST_ASSERT_EQUAL_INT(30, tbm_slcan_encode(&f, TBM_SLCAN_F_BRS, line, (int)sizeof(line)));
    TEST_ASSERT_EQUAL_CHAR('b', line[0]);
    TEST_ASSERT_EQUAL_INT(35, tbm_slcan_encode(&f, TBM_SLCAN_F_BRS | TBM_SLCAN_F_EXT, line, (int)sizeof(line)));
    TEST_ASSERT_EQUAL_CHAR('B', line[0]);
    TEST_ASSERT_EQUAL_CHAR('9', line[9]);
    f = frame(0x1, 64, 1);
    TEST_ASSERT_EQUAL_INT(1 + 3 + 1 + 128 + 1, tbm_slcan_encode(&f, 0u, line, (int)sizeof(line)));
    TEST_ASSERT_EQUAL_CHAR('F', line[4]);
    /* the longest line fits TBM_SLCAN_LINE_MAX */
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_LINE_MAX + 1,
                          tbm_slcan_encode(&f, TBM_SLCAN_F_EXT | TBM_SLCAN_F_BRS, line, (int)sizeof(line)));
}

static void test_dlc_codes(void)
{
    static const int lens[16] = { 0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64 };
    int c, len, valid = 0;
    for (c = 0; c < 16; ++c) {
        TEST_ASSERT_EQUAL_INT(lens[c], tbm_slcan_len_of_dlc(c));
        TEST_ASSERT_EQUAL_INT(c, tbm_slcan_dlc_of_len(lens[c]));
    }
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_len_of_dlc(-1));
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_len_of_dlc(16));
    for (len = 0; len <= 70; ++len) {
        valid += tbm_slcan_dlc_of_len(len) >= 0;
    }
    TEST_ASSERT_EQUAL_INT(16, valid);
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_dlc_of_len(9));
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_dlc_of_len(63));
}

static void test_roundtrips_every_length(void)
{
    int c, len;
    for (len = 0; len <= 8; ++len) {
        tbm_can_frame_t f = frame(0x7FF - (uint32_t)len, len, 0);
        roundtrip(&f, 0u);
        f.id = 0x1FFFFFFFu - (uint32_t)len;
        roundtrip(&f, TBM_SLCAN_F_EXT);
        f.id = (uint32_t)len;
        roundtrip(&f, TBM_SLCAN_F_RTR);
    }
    for (c = 0; c < 16; ++c) {
        tbm_can_frame_t f = frame(0x600 + (uint32_t)c, tbm_slcan_len_of_dlc(c), 1);
        roundtrip(&f, 0u);
        roundtrip(&f, TBM_SLCAN_F_BRS);
        roundtrip(&f, TBM_SLCAN_F_EXT);
        roundtrip(&f, TBM_SLCAN_F_EXT | TBM_SLCAN_F_BRS);
    }
}

static void test_decode_lower_case(void)
{
    tbm_can_frame_t f;
    unsigned fl;
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_FRAME, tbm_slcan_decode("t7ff2abcd", 9, &f, &fl));
    TEST_ASSERT_EQUAL_UINT32(0x7FF, f.id);
    TEST_ASSERT_EQUAL_UINT8(0xAB, f.data[0]);
    TEST_ASSERT_EQUAL_UINT8(0xCD, f.data[1]);
    TEST_ASSERT_EQUAL_UINT(0u, fl);
}

static void test_encode_rejects(void)
{
    char line[TBM_SLCAN_LINE_MAX + 2];
    tbm_can_frame_t f = frame(0x800, 1, 0);
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(&f, 0u, line, (int)sizeof(line)));      /* 12 bits, standard */
    f.id = 0x20000000u;
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(&f, TBM_SLCAN_F_EXT, line, (int)sizeof(line)));
    f = frame(0x10, 9, 0);
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(&f, 0u, line, (int)sizeof(line)));      /* classic > 8 */
    f = frame(0x10, 9, 1);
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(&f, 0u, line, (int)sizeof(line)));      /* no FD length */
    f = frame(0x10, 8, 0);
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(&f, TBM_SLCAN_F_BRS, line, (int)sizeof(line)));  /* BRS classic */
    f.fd = 1u;
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(&f, TBM_SLCAN_F_RTR, line, (int)sizeof(line)));  /* FD remote */
    f = frame(0x10, 2, 0);
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(&f, 0u, line, 10));   /* needs 11 with the NUL */
    TEST_ASSERT_EQUAL_INT(10, tbm_slcan_encode(&f, 0u, line, 11));
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(NULL, 0u, line, 11));
    TEST_ASSERT_EQUAL_INT(-1, tbm_slcan_encode(&f, 0u, NULL, 11));
}

static void test_malformed_lines_rejected(void)
{
    static const char *bad[] = {
        "t12",          /* no DLC */
        "t1231",        /* DLC 1, no data */
        "t1231123",     /* one digit too many */
        "t12390011223344556677",  /* classic DLC 9, 8 bytes */
        "t1239001122334455667788",  /* classic DLC 9 with its 9 bytes */
        "t12G1AA",      /* non-hex identifier */
        "t1231AG",      /* non-hex data */
        "t8001AA",      /* 12-bit identifier */
        "T200000001AA", /* 30-bit identifier */
        "d12391122334455667788",  /* DLC 9 = 12 bytes, only 9 given */
        "b123F",        /* DLC F = 64 bytes, none given */
        "r1232AA",      /* remote frame with data */
        "",
    };
    size_t i;
    for (i = 0; i < sizeof(bad) / sizeof(bad[0]); ++i) {
        tbm_can_frame_t f;
        unsigned fl;
        TEST_ASSERT_EQUAL_INT_MESSAGE(TBM_SLCAN_INVALID, tbm_slcan_decode(bad[i], (int)strlen(bad[i]), &f, &fl),
                                      bad[i]);
    }
    {
        tbm_can_frame_t f;
        unsigned fl;
        TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_decode(NULL, 3, &f, &fl));
        TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_decode("t1230", 5, NULL, &fl));
        TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_decode("O", 1, &f, &fl));
        TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_decode("S6", 2, &f, &fl));
    }
}

static void test_adapter_commands(void)
{
    tbm_slcan_adapter_t ad;
    tbm_can_frame_t f;
    unsigned fl;
    char reply[TBM_SLCAN_REPLY_MAX];
    tbm_slcan_adapter_init(&ad);
    TEST_ASSERT_EQUAL_UINT8(0u, ad.open);
    /* a frame before O is refused */
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "t1230", 5, &f, &fl, reply));
    TEST_ASSERT_EQUAL_STRING("\a", reply);
    /* what python-can's slcan interface sends at open: C, S6, Y5 (FD), O */
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_adapter_line(&ad, "C", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_STRING("\r", reply);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_adapter_line(&ad, "S8", 2, &f, &fl, reply));
    TEST_ASSERT_EQUAL_UINT8('8', ad.bitrate);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_adapter_line(&ad, "Y5", 2, &f, &fl, reply));
    TEST_ASSERT_EQUAL_UINT8('5', ad.data_bitrate);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "S9", 2, &f, &fl, reply));
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "Y3", 2, &f, &fl, reply));
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_adapter_line(&ad, "O", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_STRING("\r", reply);
    TEST_ASSERT_EQUAL_UINT8(1u, ad.open);
    /* open: bit rate changes and a second O are refused, frames pass */
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "S6", 2, &f, &fl, reply));
    TEST_ASSERT_EQUAL_STRING("\a", reply);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "O", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_FRAME, tbm_slcan_adapter_line(&ad, "d1239112233445566778899AABBCC", 29, &f, &fl,
                                                                  reply));
    TEST_ASSERT_EQUAL_STRING("", reply);
    TEST_ASSERT_EQUAL_UINT8(12u, f.len);
    TEST_ASSERT_EQUAL_UINT8(1u, f.fd);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "t12", 3, &f, &fl, reply));
    TEST_ASSERT_EQUAL_STRING("\a", reply);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_adapter_line(&ad, "V", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_STRING("V0100\r", reply);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_adapter_line(&ad, "N", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_adapter_line(&ad, "F", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_STRING("F00\r", reply);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "L", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "Ox", 2, &f, &fl, reply));
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "Q", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_COMMAND, tbm_slcan_adapter_line(&ad, "C", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_UINT8(0u, ad.open);
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(NULL, "O", 1, &f, &fl, reply));
    TEST_ASSERT_EQUAL_INT(TBM_SLCAN_INVALID, tbm_slcan_adapter_line(&ad, "O", 1, &f, &fl, NULL));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_classic_lines_exact);
    RUN_TEST(test_fd_lines_exact);
    RUN_TEST(test_dlc_codes);
    RUN_TEST(test_roundtrips_every_length);
    RUN_TEST(test_decode_lower_case);
    RUN_TEST(test_encode_rejects);
    RUN_TEST(test_malformed_lines_rejected);
    RUN_TEST(test_adapter_commands);
    return UNITY_END();
}

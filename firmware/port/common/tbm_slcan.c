/* SPDX-License-Identifier: Apache-2.0 */
/* SLCAN (Lawicel ASCII) text codec and adapter commands: tbm/tbm_slcan.h. */
#include <string.h>

#include "tbm/tbm_slcan.h"

/* CAN FD payload length of each DLC code (ISO 11898-1). */
static const uint8_t dlc_len[16] = { 0u, 1u, 2u, 3u, 4u, 5u, 6u, 7u, 8u, 12u, 16u, 20u, 24u, 32u, 48u, 64u };

int tbm_slcan_dlc_of_len(int len)
{
    int c;
    for (c = 0; c < 16; ++c) {
        if ((int)dlc_len[c] == len) {
            return c;
        }
    }
    return -1;
}

int tbm_slcan_len_of_dlc(int dlc)
{
    return (dlc >= 0 && dlc < 16) ? (int)dlc_len[dlc] : -1;
}

/* Value of one hex digit, -1 if c is none. */
static int hex_value(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    return -1;
}

/* n hex digits at s as a number; -1 on a non-digit (n <= 8, so the value fits 32 bits). */
static int64_t hex_field(const char *s, int n)
{
    int64_t v = 0;
    int i;
    for (i = 0; i < n; ++i) {
        const int d = hex_value(s[i]);
        if (d < 0) {
            return -1;
        }
        v = (v << 4) | (int64_t)d;
    }
    return v;
}

/* The upper-case hex digit of the low four bits of v. */
static char hex_char(uint32_t v)
{
    static const char digit[16] = { '0', '1', '2', '3', '4', '5', '6', '7',
                                    '8', '9', 'A', 'B', 'C', 'D', 'E', 'F' };
    return digit[v & 0xFu];
}

int tbm_slcan_encode(const tbm_can_frame_t *f, unsigned flags, char *line, int max)
{
    const int ext = (flags & TBM_SLCAN_F_EXT) != 0u;
    const int id_digits = ext ? 8 : 3;
    int dlc, need, pos = 0, i;
    char letter;

    if (f == NULL || line == NULL) {
        return -1;
    }
    if (f->id > (ext ? 0x1FFFFFFFu : 0x7FFu) || (int)f->len > TBM_CAN_MAX_LEN) {
        return -1;
    }
    if (f->fd != 0u) {
        if ((flags & TBM_SLCAN_F_RTR) != 0u) {
            return -1; /* CAN FD has no remote frames */
        }
        dlc = tbm_slcan_dlc_of_len((int)f->len);
        if (dlc < 0) {
            return -1;
        }
        letter = ((flags & TBM_SLCAN_F_BRS) != 0u) ? (ext ? 'B' : 'b') : (ext ? 'D' : 'd');
    } else {
        if (f->len > 8u || (flags & TBM_SLCAN_F_BRS) != 0u) {
            return -1;
        }
        dlc = (int)f->len;
        letter = ((flags & TBM_SLCAN_F_RTR) != 0u) ? (ext ? 'R' : 'r') : (ext ? 'T' : 't');
    }
    /* letter, identifier, DLC, data (none for a remote frame), '\r', NUL */
    need = 1 + id_digits + 1 + (((flags & TBM_SLCAN_F_RTR) != 0u) ? 0 : 2 * (int)f->len) + 2;
    if (max < need) {
        return -1;
    }
    line[pos] = letter;
    pos++;
    for (i = id_digits - 1; i >= 0; --i) {
        line[pos] = hex_char(f->id >> (4u * (unsigned)i));
        pos++;
    }
    line[pos] = hex_char((uint32_t)dlc);
    pos++;
    if ((flags & TBM_SLCAN_F_RTR) == 0u) {
        for (i = 0; i < (int)f->len; ++i) {
            line[pos] = hex_char((uint32_t)f->data[i] >> 4u);
            line[pos + 1] = hex_char((uint32_t)f->data[i]);
            pos += 2;
        }
    }
    line[pos] = '\r';
    line[pos + 1] = '\0';
    return pos + 1;
}

tbm_slcan_kind_t tbm_slcan_decode(const char *line, int len, tbm_can_frame_t *f, unsigned *flags)
{
    unsigned fl = 0u;
    int id_digits, fd = 0, dlc, n, i;
    int64_t id;

    if (line == NULL || f == NULL || flags == NULL || len <= 0) {
        return TBM_SLCAN_INVALID;
    }
    switch (line[0]) {
    case 't': break;
    case 'T': fl = TBM_SLCAN_F_EXT; break;
    case 'r': fl = TBM_SLCAN_F_RTR; break;
    case 'R': fl = TBM_SLCAN_F_EXT | TBM_SLCAN_F_RTR; break;
    case 'd': fd = 1; break;
    case 'D': fd = 1; fl = TBM_SLCAN_F_EXT; break;
    case 'b': fd = 1; fl = TBM_SLCAN_F_BRS; break;
    case 'B': fd = 1; fl = TBM_SLCAN_F_EXT | TBM_SLCAN_F_BRS; break;
    default: return TBM_SLCAN_COMMAND;
    }
    id_digits = 3;
    if ((fl & TBM_SLCAN_F_EXT) != 0u) {
        id_digits = 8;
    }
    if (len < 1 + id_digits + 1) {
        return TBM_SLCAN_INVALID;
    }
    id = hex_field(line + 1, id_digits);
    dlc = hex_value(line[1 + id_digits]);
    if (id < 0 || dlc < 0 || id > (((fl & TBM_SLCAN_F_EXT) != 0u) ? 0x1FFFFFFF : 0x7FF)) {
        return TBM_SLCAN_INVALID;
    }
    if (!fd && dlc > 8) {
        return TBM_SLCAN_INVALID; /* Lawicel: a classic DLC is one digit 0..8 */
    }
    n = fd ? (int)dlc_len[dlc] : dlc;
    if (len != 1 + id_digits + 1 + (((fl & TBM_SLCAN_F_RTR) != 0u) ? 0 : 2 * n)) {
        return TBM_SLCAN_INVALID;
    }
    memset(f, 0, sizeof(*f));
    if ((fl & TBM_SLCAN_F_RTR) == 0u) {
        for (i = 0; i < n; ++i) {
            const int64_t b = hex_field(line + 2 + id_digits + 2 * i, 2);
            if (b < 0) {
                return TBM_SLCAN_INVALID;
            }
            f->data[i] = (uint8_t)b;
        }
    }
    f->id = (uint32_t)id;
    f->len = (uint8_t)n;
    f->fd = (uint8_t)fd;
    *flags = fl;
    return TBM_SLCAN_FRAME;
}

void tbm_slcan_adapter_init(tbm_slcan_adapter_t *ad)
{
    if (ad != NULL) {
        ad->open = 0u;
        ad->bitrate = (uint8_t)'6';
        ad->data_bitrate = (uint8_t)'0';
    }
}

/* reply = s (s is at most TBM_SLCAN_REPLY_MAX - 1 characters). */
static tbm_slcan_kind_t answer(char *reply, const char *s, tbm_slcan_kind_t kind)
{
    size_t n = strlen(s);
    if (n >= (size_t)TBM_SLCAN_REPLY_MAX) {
        n = (size_t)TBM_SLCAN_REPLY_MAX - 1u;
    }
    memcpy(reply, s, n);
    reply[n] = '\0';
    return kind;
}

tbm_slcan_kind_t tbm_slcan_adapter_line(tbm_slcan_adapter_t *ad, const char *line, int len,
                                        tbm_can_frame_t *f, unsigned *flags, char *reply)
{
    tbm_slcan_kind_t k;

    if (reply == NULL) {
        return TBM_SLCAN_INVALID;
    }
    reply[0] = '\0';
    if (ad == NULL) {
        return answer(reply, "\a", TBM_SLCAN_INVALID);
    }
    k = tbm_slcan_decode(line, len, f, flags);
    if (k == TBM_SLCAN_FRAME) {
        return ad->open ? TBM_SLCAN_FRAME : answer(reply, "\a", TBM_SLCAN_INVALID);
    }
    if (k == TBM_SLCAN_INVALID) {
        return answer(reply, "\a", TBM_SLCAN_INVALID);
    }
    /* A command: its letter and at most one argument character. */
    switch (line[0]) {
    case 'O':
        if (len != 1 || ad->open) {
            break;
        }
        ad->open = 1u;
        return answer(reply, "\r", TBM_SLCAN_COMMAND);
    case 'C':
        if (len != 1) {
            break;
        }
        ad->open = 0u;
        return answer(reply, "\r", TBM_SLCAN_COMMAND);
    case 'S':
        if (len != 2 || ad->open || line[1] < '0' || line[1] > '8') {
            break;
        }
        ad->bitrate = (uint8_t)line[1];
        return answer(reply, "\r", TBM_SLCAN_COMMAND);
    case 'Y':
        if (len != 2 || ad->open || (line[1] != '2' && line[1] != '5')) {
            break;
        }
        ad->data_bitrate = (uint8_t)line[1];
        return answer(reply, "\r", TBM_SLCAN_COMMAND);
    case 'V':
        if (len != 1) {
            break;
        }
        return answer(reply, "V0100\r", TBM_SLCAN_COMMAND);
    case 'N':
        if (len != 1) {
            break;
        }
        return answer(reply, "N0001\r", TBM_SLCAN_COMMAND);
    case 'F':
        if (len != 1) {
            break;
        }
        return answer(reply, "F00\r", TBM_SLCAN_COMMAND);
    default:
        break; /* L (listen-only) and everything else: refused */
    }
    return answer(reply, "\a", TBM_SLCAN_INVALID);
}

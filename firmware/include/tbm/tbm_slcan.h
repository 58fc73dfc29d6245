/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_slcan.h
 * @brief SLCAN (the Lawicel ASCII protocol of serial CAN adapters) as a text codec: one
 *        tbm_can_frame_t <-> one line, and the command set an adapter answers.
 *
 * A line is one of (hex digits upper or lower case on input, upper case on output; every line
 * ends with a carriage return, '\r', which the functions below never see on input):
 *
 *     tIIILDD..        classic frame, 11-bit identifier III, length L = 0..8, L data bytes
 *     TIIIIIIIILDD..   classic frame, 29-bit identifier
 *     rIIIL / RIIIIIIIIL  remote frames (decoded, flagged TBM_SLCAN_F_RTR; no data)
 *     dIIIC.. / DIIIIIIIIC..  CAN FD frame without bit-rate switch, C = the DLC code 0..F
 *     bIIIC.. / BIIIIIIIIC..  CAN FD frame with bit-rate switch
 *
 * The DLC code of an FD frame is the CAN FD one: 0..8 are the length, 9..F are 12, 16, 20, 24,
 * 32, 48, 64 bytes. Commands (one letter and arguments): O open, C close, L open listen-only
 * (refused: the node always transmits), S0..S8 nominal bit rate (10 k .. 1 Mbit/s), Y2 / Y5 the
 * FD data bit rate (2 / 5 Mbit/s, as in the CANable 2.0 firmware that python-can's slcan
 * interface follows), V version, N serial number, F status flags. An adapter answers '\r' (OK)
 * or '\a' (BEL: error); a frame line from the host is answered with nothing (as the CANable
 * firmware does; the Lawicel 'z' acknowledgement is not sent).
 *
 * Portable C99, no I/O: the board port (firmware/port/mps2) moves the characters, python-can's
 * `slcan` interface is the other end (hil/src/tbmhil/bus/pil.py). Unit tests: tests/unit/test_slcan.c.
 */
#ifndef TBM_SLCAN_H
#define TBM_SLCAN_H

#include <stdint.h>
#include "tbm/tbm_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Longest line without its '\r': 'B', 8 identifier digits, the DLC code, 64 bytes as 128 digits. */
#define TBM_SLCAN_LINE_MAX 138
/** Room a reply needs (the longest: "V0100\r" and its NUL). */
#define TBM_SLCAN_REPLY_MAX 8

/** Flags of a frame beyond tbm_can_frame_t. */
#define TBM_SLCAN_F_EXT 0x1u  /**< 29-bit identifier (T, R, D, B) */
#define TBM_SLCAN_F_BRS 0x2u  /**< CAN FD bit-rate switch (b, B) */
#define TBM_SLCAN_F_RTR 0x4u  /**< remote frame (r, R): len is the requested DLC, no data */

/** What a line is (tbm_slcan_decode) or what the adapter did with it (tbm_slcan_adapter_line). */
typedef enum {
    TBM_SLCAN_FRAME = 0,  /**< a frame: *f and *flags filled */
    TBM_SLCAN_COMMAND,    /**< a command (decode: not a frame line; adapter: executed, reply '\r' or data) */
    TBM_SLCAN_INVALID,    /**< malformed, or a command the adapter refuses (adapter: reply '\a') */
    TBM_SLCAN_KIND_COUNT_ /**< number of kinds (not a kind) */
} tbm_slcan_kind_t;

/** The adapter's state: what the host set with the commands. */
typedef struct {
    uint8_t open;          /**< 1 after O, 0 after C (and at reset) */
    uint8_t bitrate;       /**< the digit of the last S command ('6' = 500 kbit/s at reset) */
    uint8_t data_bitrate;  /**< the digit of the last Y command ('0': none set) */
} tbm_slcan_adapter_t;

/** CAN FD DLC code (0..15) of a payload length; -1 if len is not a CAN FD length. */
int tbm_slcan_dlc_of_len(int len);

/** Payload length of a CAN FD DLC code 0..15; -1 outside. */
int tbm_slcan_len_of_dlc(int dlc);

/**
 * Write f as one line with its '\r' and a terminating NUL into line[0 .. max-1]. f->fd selects
 * d/b (D/B with TBM_SLCAN_F_EXT; b/B with TBM_SLCAN_F_BRS) over t/T. Returns the characters
 * written without the NUL, or -1 (nothing usable written) if an argument is NULL, the identifier
 * does not fit 11 (29) bits, the length is not valid for the frame kind (classic: 0..8; FD: a CAN
 * FD length), the flags ask for RTR or BRS without FD, or max is too small.
 */
int tbm_slcan_encode(const tbm_can_frame_t *f, unsigned flags, char *line, int max);

/**
 * Decode one line (len characters, without the '\r'). A frame line (t T r R d D b B) of exactly
 * the right length, hex digits only, classic length 0..8, FD DLC code 0..F: TBM_SLCAN_FRAME, *f
 * and *flags filled. Any other first letter: TBM_SLCAN_COMMAND (nothing filled). Anything else
 * (a frame line of the wrong length or with a non-hex digit, an empty line, NULL): TBM_SLCAN_INVALID.
 */
tbm_slcan_kind_t tbm_slcan_decode(const char *line, int len, tbm_can_frame_t *f, unsigned *flags);

/** The adapter at reset: closed, 500 kbit/s, no data bit rate. */
void tbm_slcan_adapter_init(tbm_slcan_adapter_t *ad);

/**
 * Handle one line from the host as an adapter would. A valid frame line while open:
 * TBM_SLCAN_FRAME (*f, *flags: the frame to put on the bus; reply ""). A command it knows and
 * accepts (O and S/Y only while closed, C always): TBM_SLCAN_COMMAND, reply "\r" or the answer
 * ("V0100\r", "N0001\r", "F00\r"). Anything else (a malformed line, a frame while closed, an
 * unknown or refused command): TBM_SLCAN_INVALID, reply "\a". reply (at least
 * TBM_SLCAN_REPLY_MAX bytes) is always NUL-terminated.
 */
tbm_slcan_kind_t tbm_slcan_adapter_line(tbm_slcan_adapter_t *ad, const char *line, int len,
                                        tbm_can_frame_t *f, unsigned *flags, char *reply);

#ifdef __cplusplus
}
#endif

#endif /* TBM_SLCAN_H */

/* SPDX-License-Identifier: Apache-2.0 */
/**
 * @file tbm_port.h
 * @brief Port interface: every OS / hardware access of an agent node (CAN, time) behind one API.
 *
 * The library (firmware/src) never touches a socket, a CAN controller or a clock; a program that
 * runs an agent node over CAN (the daemon firmware/app/tbm-agent.c, the bare-metal image
 * firmware/cross/main.c) does it through these few functions, in the manner of CANopenNode's
 * driver port. One implementation is linked per target, never part of libtbm:
 *
 * - firmware/port/linux/tbm_port_socketcan.c: SocketCAN raw socket (classic or CAN FD), kernel
 *   receive filters on exactly the node's identifiers, error frames, poll() timeouts,
 *   CLOCK_MONOTONIC;
 * - firmware/port/baremetal/tbm_port_stub.c: a blank MCU port (no frames, time from a counter a
 *   timer interrupt advances), the place where a board's CAN driver goes.
 *
 * The port struct is caller-owned and sized at compile time (no heap). Functions never print:
 * a failure returns TBM_PORT_FAILURE and leaves the failing step (failed_op) and the OS / driver
 * error code (os_error: errno on Linux) in the struct; tbm_port_op_str() and tbm_port_hint()
 * give text for the caller to print.
 *
 * Typical loop (what tbm-agent runs, with tbm_bus.h):
 *
 *     tbm_port_open(&port, &cfg);                 // cfg.rx_ids from tbm_bus_rx_ids()
 *     for (;;) {
 *         now = tbm_port_time_us();
 *         st = tbm_port_recv(&port, &f, tbm_bus_next_deadline(&node, now));
 *         if (st == TBM_PORT_FRAME)       tbm_bus_on_frame(&node, &f, tbm_port_time_us());
 *         if (st == TBM_PORT_ERROR_FRAME) tbm_bus_count_bus_error(&node);   // and tbm_port_bus_state():
 *                                                                         // tbm_bus_bus_off on a change
 *         if (st == TBM_PORT_FAILURE)     break;
 *         tbm_bus_poll(&node, tbm_port_time_us());
 *         while (tbm_bus_pop(&node, &f))  tbm_port_send(&port, &f);
 *     }
 *     tbm_port_close(&port);
 */
#ifndef TBM_PORT_H
#define TBM_PORT_H

#include <stdint.h>
#include "tbm/tbm_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Most receive identifiers one port filters (a node of 16 agents needs 3 + 2 * 15 = 33). */
#define TBM_PORT_MAX_IDS 64
/** Longest interface name, terminating NUL included (Linux IFNAMSIZ). */
#define TBM_PORT_IFNAME_MAX 16
/** How long tbm_port_send() waits for room in a full transmit queue before dropping the frame, us. */
#define TBM_PORT_TX_WAIT_US 10000u

/** Bits of tbm_port_t.flags. */
#define TBM_PORT_F_OPEN 0x1u        /**< the port is open */
#define TBM_PORT_F_FD 0x2u          /**< CAN FD frames enabled (send and receive) */
#define TBM_PORT_F_ERR_FRAMES 0x4u  /**< error frames are delivered by tbm_port_recv() */

/** Results of the port functions (one set for all of them; each function documents its own). */
typedef enum {
    TBM_PORT_OK = 0,        /**< open / send: done */
    TBM_PORT_FRAME,         /**< recv: a data frame was received into *f */
    TBM_PORT_TIMEOUT,       /**< recv: nothing arrived within the timeout */
    TBM_PORT_ERROR_FRAME,   /**< recv: the controller reported a bus error (an error frame); see last_error_class */
    TBM_PORT_INTERRUPTED,   /**< recv: a signal interrupted the wait (Linux EINTR); nothing received */
    TBM_PORT_TX_FULL,       /**< send: the transmit queue stayed full for TBM_PORT_TX_WAIT_US; frame dropped */
    TBM_PORT_FAILURE,       /**< any: the port failed; see failed_op and os_error */
    TBM_PORT_STATUS_COUNT_  /**< number of results (not a result) */
} tbm_port_status_t;

/** The CAN controller's error state (ISO 11898-1 fault confinement), as the port last saw it
 *  (tbm_port_bus_state). */
typedef enum {
    TBM_PORT_BUS_ACTIVE = 0,   /**< error-active (error counters below 128, warning level included): normal */
    TBM_PORT_BUS_PASSIVE,      /**< error-passive (a counter >= 128): still sends, the bus is in trouble */
    TBM_PORT_BUS_OFF,          /**< bus-off (TEC > 255): sends and receives nothing until the controller
                                    restarts (Linux: `ip link set DEV type can restart-ms MS`, or a manual
                                    `ip link set DEV type can restart`) */
    TBM_PORT_BUS_STATE_COUNT_  /**< number of states (not a state) */
} tbm_port_bus_state_t;

/** The step of the port that failed (for messages). */
typedef enum {
    TBM_PORT_OP_NONE = 0,   /**< no failure */
    TBM_PORT_OP_ARGS,       /**< bad arguments (NULL, name too long, too many ids, frame not valid for the port) */
    TBM_PORT_OP_SOCKET,     /**< creating the CAN socket / claiming the controller */
    TBM_PORT_OP_IFINDEX,    /**< finding the interface by name */
    TBM_PORT_OP_IFSTATE,    /**< the interface is down, or not CAN FD capable when FD was asked */
    TBM_PORT_OP_FD,         /**< enabling CAN FD frames */
    TBM_PORT_OP_FILTER,     /**< installing the receive filters */
    TBM_PORT_OP_ERR_FILTER, /**< subscribing to error frames */
    TBM_PORT_OP_BIND,       /**< binding to the interface / starting the controller */
    TBM_PORT_OP_POLL,       /**< waiting for a frame */
    TBM_PORT_OP_READ,       /**< reading a frame */
    TBM_PORT_OP_WRITE,      /**< sending a frame */
    TBM_PORT_OP_CLOSED,     /**< the port is not open */
    TBM_PORT_OP_COUNT_      /**< number of steps (not a step) */
} tbm_port_op_t;

/** What to open. */
typedef struct {
    const char *ifname;        /**< interface name (Linux: "vcan0", "can0"; an MCU port may ignore it) */
    tbm_bus_kind_t kind;       /**< classic CAN or CAN FD */
    const uint32_t *rx_ids;    /**< standard identifiers to receive (tbm_bus_rx_ids()); all others are filtered out */
    int n_rx_ids;              /**< 0..TBM_PORT_MAX_IDS; 0 receives no data frames */
    int error_frames;          /**< 1: deliver the controller's error frames (TBM_PORT_ERROR_FRAME) */
} tbm_port_config_t;

/** One open CAN interface. Caller-owned; members common to Linux and an MCU. */
typedef struct {
    int handle;                  /**< Linux: the socket descriptor; MCU: the controller index; -1 when closed */
    unsigned flags;              /**< TBM_PORT_F_* */
    tbm_port_op_t failed_op;     /**< step of the last failure (TBM_PORT_OP_NONE: none) */
    int os_error;                /**< error code of the last failure: errno on Linux, driver-specific on an MCU; 0 none */
    uint32_t last_error_class;   /**< error class of the last error frame (Linux: CAN_ERR_* bits of linux/can/error.h) */
    uint32_t rx_frames;          /**< data frames received */
    uint32_t rx_error_frames;    /**< error frames received */
    uint32_t rx_ignored;         /**< frames received and dropped by the port (extended / remote frames, bad length) */
    uint32_t tx_frames;          /**< frames sent */
    uint32_t tx_dropped;         /**< frames dropped because the transmit queue stayed full (TBM_PORT_TX_FULL) */
    tbm_port_bus_state_t bus_state; /**< the controller's state as the port last saw it (tbm_port_bus_state) */
    char ifname[TBM_PORT_IFNAME_MAX];  /**< the interface name, for messages */
} tbm_port_t;

/**
 * Open the CAN interface of cfg: classic or FD frames, receive filters on exactly cfg->rx_ids
 * (standard data frames only), error frames if cfg->error_frames. The port struct needs no
 * initialisation. Returns TBM_PORT_OK, or TBM_PORT_FAILURE with failed_op / os_error set and
 * nothing left open.
 */
tbm_port_status_t tbm_port_open(tbm_port_t *port, const tbm_port_config_t *cfg);

/**
 * Send one frame (standard identifier; f->fd only on an FD port; f->len <= 8 classic, a valid
 * FD length otherwise). Returns TBM_PORT_OK, TBM_PORT_TX_FULL (the transmit queue stayed full
 * for TBM_PORT_TX_WAIT_US: the frame is dropped and counted in tx_dropped; the port stays
 * usable), or TBM_PORT_FAILURE.
 */
tbm_port_status_t tbm_port_send(tbm_port_t *port, const tbm_can_frame_t *f);

/**
 * Wait up to timeout_us for a frame (0: do not wait; the Linux port rounds up to whole
 * milliseconds). Returns TBM_PORT_FRAME (*f filled), TBM_PORT_TIMEOUT, TBM_PORT_ERROR_FRAME
 * (a bus error: *f holds the error class in id and the controller's details in data[0..7];
 * last_error_class is set; the caller counts it, tbm_bus_count_bus_error()),
 * TBM_PORT_INTERRUPTED (a signal; treat as an early timeout) or TBM_PORT_FAILURE.
 */
tbm_port_status_t tbm_port_recv(tbm_port_t *port, tbm_can_frame_t *f, uint32_t timeout_us);

/**
 * The CAN controller's error state. The Linux port follows the error frames tbm_port_recv returns
 * (tbm_port_error_state: CAN_ERR_CRTL passive / active, CAN_ERR_BUSOFF, CAN_ERR_RESTARTED); an MCU
 * port reads its controller's status (e.g. bxCAN ESR: BOFF, EPVF); the blank stub and the PIL port
 * (SLCAN over a UART, no bus errors) always report TBM_PORT_BUS_ACTIVE. A port that is not open
 * reports TBM_PORT_BUS_ACTIVE. tbm_node_pass stops the node on bus-off (tbm_bus_bus_off).
 */
tbm_port_bus_state_t tbm_port_bus_state(const tbm_port_t *port);

/**
 * For ports that receive SocketCAN-style error frames (the Linux port; the same encoding an MCU
 * driver may produce): the state after an error frame of class err_class (CAN_ERR_* bits of
 * linux/can/error.h) and data[0..7] (data[1]: the CAN_ERR_CRTL_* bits), given the state before.
 * CAN_ERR_BUSOFF gives bus-off; CAN_ERR_RESTARTED, or CAN_ERR_CRTL_ACTIVE, error-active again;
 * CAN_ERR_CRTL with RX / TX passive gives error-passive unless the controller is bus-off (only a
 * restart ends that). Any other frame leaves the state as it was.
 */
tbm_port_bus_state_t tbm_port_error_state(tbm_port_bus_state_t prev, uint32_t err_class, const uint8_t *data);

/** Name of a bus state, e.g. "bus-off"; never NULL. */
const char *tbm_port_bus_state_str(tbm_port_bus_state_t st);

/** Close the port (idempotent: a closed port, one whose open failed or a zero-initialised one is left alone). */
void tbm_port_close(tbm_port_t *port);

/** Monotonic time in microseconds, any epoch, wrapping at 2^32 (about 71.6 minutes). */
uint32_t tbm_port_time_us(void);

/**
 * A free-running count of the core's work, wrapping at 2^32, for the compute measurement of
 * tbm_node_pass (STATUS page 5): executed instructions where the port can count them (the PIL
 * port of firmware/port/mps2: QEMU -icount shift=0, a timer calibrated in instructions), core
 * cycles on an MCU with a cycle counter (DWT CYCCNT); always 0 where the port has no such counter
 * (the Linux port, the blank stub), and then no count goes on the bus.
 */
uint32_t tbm_port_instructions(void);

/** Name of a port step, e.g. "socket(PF_CAN, SOCK_RAW, CAN_RAW)"; never NULL. */
const char *tbm_port_op_str(tbm_port_op_t op);

/**
 * For port implementations (firmware/port/): the checks every tbm_port_open() starts with. Clears
 * *port (handle -1), checks cfg (receive identifiers, bus kind, interface name length) and copies
 * the interface name. TBM_PORT_OK, or TBM_PORT_FAILURE with failed_op TBM_PORT_OP_ARGS and
 * os_error = args_error (the port's own code for bad arguments); a NULL port gives TBM_PORT_FAILURE.
 */
tbm_port_status_t tbm_port_open_begin(tbm_port_t *port, const tbm_port_config_t *cfg, int args_error);

/** Name of a port result, e.g. "timeout"; never NULL. */
const char *tbm_port_status_str(tbm_port_status_t st);

/**
 * What the last failure of the port most likely means and what to do (e.g. for EAFNOSUPPORT on
 * Linux: "this kernel has no SocketCAN; ..."), or "" when there is nothing to add to the error
 * code; never NULL.
 */
const char *tbm_port_hint(const tbm_port_t *port);

/**
 * Bare-metal ports only: advance the time of tbm_port_time_us() by elapsed_us. The MCU's timer
 * interrupt calls it (e.g. SysTick at 1 kHz: tbm_port_tick_us(1000)). The Linux port does not
 * define it (its time is CLOCK_MONOTONIC).
 */
void tbm_port_tick_us(uint32_t elapsed_us);

#ifdef __cplusplus
}
#endif

#endif /* TBM_PORT_H */

/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Bare-metal port of tbm_port.h: a blank MCU port. It opens "successfully", delivers no frames,
 * discards what it is given to send, and keeps time with a counter that the MCU's timer
 * interrupt advances (tbm_port_tick_us). It lets the cross image link and size the whole node
 * (protocol + bus state machine + agent) exactly as the daemon runs it.
 *
 * Every function below is the place where a board's CAN driver goes (e.g. STM32 bxCAN / FDCAN,
 * NXP FlexCAN, a vendor HAL); the comments say what a real driver does there. No libc I/O, no
 * heap, no OS: only <stdint.h> / <string.h>.
 */
#include <string.h>

#include "tbm/tbm_port.h"

/* Driver-specific error codes for os_error (a real port uses its HAL's codes). */
#define STUB_ERR_ARGS 1
#define STUB_ERR_CLOSED 2

/* Microseconds since boot, advanced by the timer interrupt (wraps at 2^32). */
static volatile uint32_t stub_time_us;

static tbm_port_status_t fail(tbm_port_t *port, tbm_port_op_t op, int err)
{
    port->failed_op = op;
    port->os_error = err;
    return TBM_PORT_FAILURE;
}

/*
 * Board driver: enable the CAN peripheral clock and pins, set the nominal (and for FD the data)
 * bit timing, program the acceptance filters with exactly cfg->rx_ids (standard identifiers,
 * mask 0x7FF, data frames only), enable the error / bus-off interrupts if cfg->error_frames,
 * leave initialisation mode and wait for bus synchronisation (TBM_PORT_OP_BIND on a timeout).
 * The stub only records the request.
 */
tbm_port_status_t tbm_port_open(tbm_port_t *port, const tbm_port_config_t *cfg)
{
    if (tbm_port_open_begin(port, cfg, STUB_ERR_ARGS) != TBM_PORT_OK) {
        return TBM_PORT_FAILURE;
    }
    port->handle = 0; /* controller index */
    port->flags = TBM_PORT_F_OPEN;
    if (cfg->kind == TBM_BUS_FD) {
        port->flags |= TBM_PORT_F_FD;
    }
    if (cfg->error_frames) {
        port->flags |= TBM_PORT_F_ERR_FRAMES;
    }
    return TBM_PORT_OK;
}

/*
 * Board driver: put the frame in a free transmit mailbox / FIFO slot (FD: set the FDF bit, BRS
 * as the bus is configured, the DLC of f->len); if none is free, wait for a transmit-complete
 * interrupt up to TBM_PORT_TX_WAIT_US, then count tx_dropped and return TBM_PORT_TX_FULL.
 * The stub discards the frame (there is no bus).
 */
tbm_port_status_t tbm_port_send(tbm_port_t *port, const tbm_can_frame_t *f)
{
    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    if ((port->flags & TBM_PORT_F_OPEN) == 0u) {
        return fail(port, TBM_PORT_OP_CLOSED, STUB_ERR_CLOSED);
    }
    if (f == NULL || f->id > 0x7FFu || f->len > TBM_CAN_MAX_LEN || (f->fd == 0u && f->len > 8u) ||
        (f->fd != 0u && (port->flags & TBM_PORT_F_FD) == 0u)) {
        return fail(port, TBM_PORT_OP_ARGS, STUB_ERR_ARGS);
    }
    port->tx_frames++;
    return TBM_PORT_OK;
}

/*
 * Board driver: take the oldest frame from the receive FIFO the CAN interrupt fills (copy id,
 * length, FD flag, data; TBM_PORT_FRAME), or report a pending error / bus-off event
 * (TBM_PORT_ERROR_FRAME, last_error_class from the error status register); otherwise sleep
 * (WFI) until an interrupt, returning TBM_PORT_TIMEOUT once timeout_us have passed on
 * tbm_port_time_us(). The stub has no bus: it returns TBM_PORT_TIMEOUT at once (the caller's
 * loop idles).
 */
tbm_port_status_t tbm_port_recv(tbm_port_t *port, tbm_can_frame_t *f, uint32_t timeout_us)
{
    (void)timeout_us;
    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    if ((port->flags & TBM_PORT_F_OPEN) == 0u) {
        return fail(port, TBM_PORT_OP_CLOSED, STUB_ERR_CLOSED);
    }
    if (f == NULL) {
        return fail(port, TBM_PORT_OP_ARGS, STUB_ERR_ARGS);
    }
    return TBM_PORT_TIMEOUT;
}

/* Board driver: disable the CAN interrupts and put the controller back in initialisation mode. */
void tbm_port_close(tbm_port_t *port)
{
    if (port == NULL || (port->flags & TBM_PORT_F_OPEN) == 0u) {
        return;
    }
    port->handle = -1;
    port->flags = 0u;
}

/*
 * Board driver: a free-running microsecond time base, e.g. a 32-bit timer at 1 MHz (then read
 * its counter register here) or the counter below that SysTick advances.
 */
/*
 * Board driver: read the controller's error state (bxCAN ESR: BOFF -> bus-off, EPVF -> passive;
 * FDCAN PSR: BO, EP; FlexCAN ESR1: FLTCONF), or keep bus_state up to date from the error / bus-off
 * interrupt. Recovery from bus-off is the controller's (bxCAN ABOM: automatic after 128 x 11
 * recessive bits) or the driver's (leave and re-enter initialisation mode after a delay). The stub
 * has no bus: always error-active.
 */
tbm_port_bus_state_t tbm_port_bus_state(const tbm_port_t *port)
{
    (void)port;
    return TBM_PORT_BUS_ACTIVE;
}

uint32_t tbm_port_time_us(void)
{
    return stub_time_us;
}

/* Called by the timer interrupt (the only writer of stub_time_us; reads are single 32-bit loads). */
void tbm_port_tick_us(uint32_t elapsed_us)
{
    stub_time_us = stub_time_us + elapsed_us;
}

/*
 * Board driver: the core's cycle counter, e.g. on a Cortex-M3/M4/M7 DWT->CYCCNT (enable TRCENA in
 * CoreDebug->DEMCR, then CYCCNT in DWT->CTRL). The stub has none: 0, so no count goes on the bus.
 */
uint32_t tbm_port_instructions(void)
{
    return 0u;
}

const char *tbm_port_op_str(tbm_port_op_t op)
{
    switch (op) {
    case TBM_PORT_OP_NONE: return "no failure";
    case TBM_PORT_OP_ARGS: return "invalid arguments";
    case TBM_PORT_OP_SOCKET: return "claim the CAN controller";
    case TBM_PORT_OP_IFINDEX: return "find the CAN controller";
    case TBM_PORT_OP_IFSTATE: return "controller state";
    case TBM_PORT_OP_FD: return "enable CAN FD";
    case TBM_PORT_OP_FILTER: return "acceptance filters";
    case TBM_PORT_OP_ERR_FILTER: return "error interrupts";
    case TBM_PORT_OP_BIND: return "start the controller";
    case TBM_PORT_OP_POLL: return "wait for a frame";
    case TBM_PORT_OP_READ: return "read a frame";
    case TBM_PORT_OP_WRITE: return "send a frame";
    case TBM_PORT_OP_CLOSED: return "port not open";
    case TBM_PORT_OP_COUNT_:
    default: return "unknown step";
    }
}

/* Board driver: explain its own error codes. */
const char *tbm_port_hint(const tbm_port_t *port)
{
    (void)port;
    return "";
}

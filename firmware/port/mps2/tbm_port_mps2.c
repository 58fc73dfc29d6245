/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Port of tbm_port.h for the emulated ARM MPS2 boards (QEMU mps2-an386: Cortex-M4F; mps2-an500:
 * Cortex-M7), the port of the processor-in-the-loop image (`tbm-hil run --pil`, docs/hil.md):
 *
 * - CAN over the board's UART0 (CMSDK APB UART, 0x40004000; QEMU connects it to -serial) as
 *   SLCAN: the image acts as a serial CAN adapter (tbm/tbm_slcan.h: frame lines t/T/d/D/b/B,
 *   the O/C/S/Y/V/N/F commands answered as an adapter does). The host side is python-can's
 *   `slcan` interface (hil/src/tbmhil/bus/pil.py). Frames go to the host only while it has the
 *   channel open (O); received frames are filtered on exactly the node's identifiers, as the
 *   Linux port's kernel filters do (extended and remote frames, FD frames on a classic port,
 *   lengths above 8 on classic frames are dropped and counted in rx_ignored).
 * - Time from the CMSDK APB timer 0 (0x40000000, 32-bit down counter at the 25 MHz SYSCLK, no
 *   interrupt), extended in software (read at least once per 2^32 ticks = 171 s; the node loop
 *   reads it on every wake-up).
 * - tbm_port_instructions(): the same timer in instructions. Under `qemu -icount shift=0` the
 *   virtual clock advances 1 ns per instruction, so one 25 MHz tick is 40 instructions; the port
 *   calibrates that at open with a loop of known length (as firmware/bench/bench.c does) and
 *   reports 0 (no count on the bus) when the timer does not count instructions exactly (QEMU
 *   without -icount). Resolution: one tick per reading.
 * - Waiting: WFI with PRIMASK set (no handler ever runs, so nothing interrupts a counted region):
 *   the UART's receive interrupt (IRQ 0) and SysTick (every 1 ms) only wake the core; the port
 *   clears them and polls. Under -icount the virtual clock follows the host clock while the core
 *   sleeps, so QEMU uses no host CPU while the node waits for frames.
 * - Lockstep clock (tbm_image_lockstep_clock = 1, written into the ELF by the PIL harness): the
 *   port's clock counts only the instructions the core executes (1 ns each under -icount
 *   shift=0), not the time it sleeps in WFI. That sleep is the host's time: how long the other
 *   QEMU images, the relay and the harness took to deliver the next character, which grows with
 *   the number of images per host core and with the host's load. In a lockstep run the supervisor
 *   paces the samples, so no timeout of the node may depend on it: with this clock a timeout
 *   measures the node's own work while it waits (receiving frames), never the host's speed.
 *   SysTick is then off, since it could only wake the core into a clock that did not move; the
 *   UART alone wakes it. 0 (the default): the board's clock is QEMU's virtual time, sleep included,
 *   as on a real board.
 *
 * No libc I/O, no heap: <stdint.h> / <string.h> only.
 */
#include <string.h>

#include "tbm/tbm_port.h"
#include "tbm/tbm_slcan.h"

#ifndef MPS2_SYSCLK_HZ
#define MPS2_SYSCLK_HZ 25000000u /* QEMU hw/arm/mps2.c: SYSCLK of AN385/AN386/AN500 */
#endif
#define TICKS_PER_US (MPS2_SYSCLK_HZ / 1000000u)

/* CMSDK APB UART0 */
#define UART_DATA (*(volatile uint32_t *)0x40004000u)
#define UART_STATE (*(volatile uint32_t *)0x40004004u)
#define UART_CTRL (*(volatile uint32_t *)0x40004008u)
#define UART_INTCLEAR (*(volatile uint32_t *)0x4000400Cu)
#define UART_BAUDDIV (*(volatile uint32_t *)0x40004010u)
#define UART_STATE_TXFULL 0x1u
#define UART_STATE_RXFULL 0x2u
#define UART_CTRL_TX_EN 0x1u
#define UART_CTRL_RX_EN 0x2u
#define UART_CTRL_RX_INT_EN 0x8u
#define UART_INT_RX 0x2u
#define UART_IRQ_RX 0u /* QEMU mps2.c: UART0 RX interrupt line */

/* CMSDK APB timer 0 */
#define TIMER_CTRL (*(volatile uint32_t *)0x40000000u)
#define TIMER_VALUE (*(volatile uint32_t *)0x40000004u)
#define TIMER_RELOAD (*(volatile uint32_t *)0x40000008u)

/* System control space */
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define NVIC_ISER0 (*(volatile uint32_t *)0xE000E100u)
#define NVIC_ICPR0 (*(volatile uint32_t *)0xE000E280u)
#define SCB_ICSR (*(volatile uint32_t *)0xE000ED04u)
#define SCB_ICSR_PENDSTCLR (1u << 25)

/* Driver-specific error codes for os_error. */
#define MPS2_ERR_ARGS 1
#define MPS2_ERR_CLOSED 2

/* Calibration loop lengths (iterations of subs + bne, two instructions each). */
#define CAL_SHORT 10000u
#define CAL_LONG 20000u

/* 1: the lockstep clock (see above; the PIL harness sets it in its copy of the image, as the agent
 * index); 0: the board's clock. volatile: read at boot, never folded into the code. */
const volatile uint32_t tbm_image_lockstep_clock = 0u;

static int hw_ready;
static int lockstep_clock;       /* tbm_image_lockstep_clock as read at hw_init */
static uint32_t last_ticks;      /* timer reading of the last update (down counter) */
static uint32_t ticks_total;     /* ticks since hw_init, wrapping */
static uint32_t time_us;         /* microseconds since hw_init, wrapping */
static uint32_t rem_ticks;       /* ticks not yet counted in time_us (< TICKS_PER_US) */
static uint32_t time_offset_us;  /* tbm_port_tick_us */
static uint32_t instr_per_tick;  /* calibrated; 0: the timer does not count instructions */

static tbm_slcan_adapter_t adapter;
static char line[TBM_SLCAN_LINE_MAX + 1];
static int line_len;
static int line_overflow;
static uint32_t filter_ids[TBM_PORT_MAX_IDS];
static int n_filter_ids;

/* The timer's ticks since the last update, folded into the totals. */
static void update_time(void)
{
    const uint32_t now = TIMER_VALUE;
    const uint32_t d = last_ticks - now; /* down counter over the full 2^32 range: wraps correctly */
    last_ticks = now;
    ticks_total += d;
    time_us += d / TICKS_PER_US;
    rem_ticks += d % TICKS_PER_US;
    time_us += rem_ticks / TICKS_PER_US;
    rem_ticks %= TICKS_PER_US;
}

static void spin(uint32_t iterations)
{
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(iterations) : : "cc");
}

/* Instructions per timer tick: two loop lengths, so that the call and reading overhead cancels. */
static uint32_t calibrate(void)
{
    uint32_t t0, a, b, d;
    t0 = TIMER_VALUE;
    spin(CAL_SHORT);
    a = t0 - TIMER_VALUE;
    t0 = TIMER_VALUE;
    spin(CAL_LONG);
    b = t0 - TIMER_VALUE;
    d = b - a;
    if (b <= a || ((2u * (CAL_LONG - CAL_SHORT)) % d) != 0u) {
        return 0u;
    }
    return (2u * (CAL_LONG - CAL_SHORT)) / d;
}

static void hw_init(void)
{
    if (hw_ready) {
        return;
    }
    __asm__ volatile("cpsid i" ::: "memory"); /* wake-ups only: no handler runs */
    TIMER_CTRL = 0u;
    TIMER_RELOAD = 0xFFFFFFFFu;
    TIMER_VALUE = 0xFFFFFFFFu;
    TIMER_CTRL = 1u; /* enable, no interrupt */
    last_ticks = TIMER_VALUE;
    instr_per_tick = calibrate();
    update_time();
    UART_BAUDDIV = MPS2_SYSCLK_HZ / 115200u; /* QEMU needs a valid divider (>= 16); no baud timing */
    UART_CTRL = UART_CTRL_TX_EN | UART_CTRL_RX_EN | UART_CTRL_RX_INT_EN;
    NVIC_ISER0 = 1u << UART_IRQ_RX;
    lockstep_clock = tbm_image_lockstep_clock != 0u;
    SYST_CSR = 0u;
    if (!lockstep_clock) {
        SYST_RVR = MPS2_SYSCLK_HZ / 1000u - 1u; /* 1 ms */
        SYST_CVR = 0u;
        SYST_CSR = 7u; /* ENABLE | TICKINT | CLKSOURCE: pends every 1 ms, wakes WFI */
    }
    tbm_slcan_adapter_init(&adapter);
    line_len = 0;
    line_overflow = 0;
    hw_ready = 1;
}

static void uart_put(const char *s, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        while ((UART_STATE & UART_STATE_TXFULL) != 0u) {
        }
        UART_DATA = (uint32_t)(uint8_t)s[i];
    }
}

/* Sleep until the UART has a byte or SysTick pends (at most 1 ms; the lockstep clock: the UART
 * only, and the sleep's ticks are not counted). */
static void wait_event(void)
{
    UART_INTCLEAR = UART_INT_RX;
    NVIC_ICPR0 = 1u << UART_IRQ_RX;
    SCB_ICSR = SCB_ICSR_PENDSTCLR;
    if ((UART_STATE & UART_STATE_RXFULL) == 0u) {
        if (lockstep_clock) {
            update_time(); /* the ticks up to the sleep count ... */
        }
        __asm__ volatile("dsb\n\twfi" ::: "memory");
        if (lockstep_clock) {
            last_ticks = TIMER_VALUE; /* ... the sleep's do not (the host's time) */
        }
    }
}

static int wanted(uint32_t id)
{
    int i;
    for (i = 0; i < n_filter_ids; ++i) {
        if (filter_ids[i] == id) {
            return 1;
        }
    }
    return 0;
}

static tbm_port_status_t fail(tbm_port_t *port, tbm_port_op_t op, int err)
{
    port->failed_op = op;
    port->os_error = err;
    return TBM_PORT_FAILURE;
}

tbm_port_status_t tbm_port_open(tbm_port_t *port, const tbm_port_config_t *cfg)
{
    if (tbm_port_open_begin(port, cfg, MPS2_ERR_ARGS) != TBM_PORT_OK) {
        return TBM_PORT_FAILURE;
    }
    hw_init();
    if (cfg->n_rx_ids > 0) {
        memcpy(filter_ids, cfg->rx_ids, (size_t)cfg->n_rx_ids * sizeof(uint32_t));
    }
    n_filter_ids = cfg->n_rx_ids;
    port->handle = 0; /* UART0 */
    port->flags = TBM_PORT_F_OPEN;
    if (cfg->kind == TBM_BUS_FD) {
        port->flags |= TBM_PORT_F_FD;
    }
    if (cfg->error_frames) {
        port->flags |= TBM_PORT_F_ERR_FRAMES; /* SLCAN carries none: never delivered */
    }
    return TBM_PORT_OK;
}

tbm_port_status_t tbm_port_send(tbm_port_t *port, const tbm_can_frame_t *f)
{
    char out[TBM_SLCAN_LINE_MAX + 2];
    int n;
    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    if ((port->flags & TBM_PORT_F_OPEN) == 0u) {
        return fail(port, TBM_PORT_OP_CLOSED, MPS2_ERR_CLOSED);
    }
    if (f == NULL || f->id > 0x7FFu || f->len > TBM_CAN_MAX_LEN || (f->fd == 0u && f->len > 8u) ||
        (f->fd != 0u && (port->flags & TBM_PORT_F_FD) == 0u)) {
        return fail(port, TBM_PORT_OP_ARGS, MPS2_ERR_ARGS);
    }
    /* FD frames with bit-rate switch: the project's FD bus runs 1 Mbit/s nominal, 5 Mbit/s data. */
    n = tbm_slcan_encode(f, f->fd != 0u ? TBM_SLCAN_F_BRS : 0u, out, (int)sizeof(out));
    if (n < 0) {
        return fail(port, TBM_PORT_OP_ARGS, MPS2_ERR_ARGS);
    }
    if (!adapter.open) {
        /* The host has not opened the channel: like a controller without bus, the frame is lost. */
        port->tx_dropped++;
        return TBM_PORT_TX_FULL;
    }
    uart_put(out, n);
    port->tx_frames++;
    return TBM_PORT_OK;
}

/* One complete line from the host: a frame for the node (1, *f), or handled here (0). */
static int on_line(tbm_port_t *port, tbm_can_frame_t *f)
{
    char reply[TBM_SLCAN_REPLY_MAX];
    unsigned flags = 0u;
    tbm_slcan_kind_t k;
    if (line_overflow) {
        line_overflow = 0;
        uart_put("\a", 1);
        return 0;
    }
    k = tbm_slcan_adapter_line(&adapter, line, line_len, f, &flags, reply);
    if (reply[0] != '\0') {
        uart_put(reply, (int)strlen(reply));
    }
    if (k != TBM_SLCAN_FRAME) {
        return 0;
    }
    if ((flags & (TBM_SLCAN_F_EXT | TBM_SLCAN_F_RTR)) != 0u ||
        (f->fd != 0u && (port->flags & TBM_PORT_F_FD) == 0u)) {
        port->rx_ignored++;
        return 0;
    }
    if (!wanted(f->id)) {
        return 0; /* the acceptance filter: not seen, not counted */
    }
    port->rx_frames++;
    return 1;
}

tbm_port_status_t tbm_port_recv(tbm_port_t *port, tbm_can_frame_t *f, uint32_t timeout_us)
{
    uint32_t start;
    if (port == NULL) {
        return TBM_PORT_FAILURE;
    }
    if ((port->flags & TBM_PORT_F_OPEN) == 0u) {
        return fail(port, TBM_PORT_OP_CLOSED, MPS2_ERR_CLOSED);
    }
    if (f == NULL) {
        return fail(port, TBM_PORT_OP_ARGS, MPS2_ERR_ARGS);
    }
    start = tbm_port_time_us();
    for (;;) {
        while ((UART_STATE & UART_STATE_RXFULL) != 0u) {
            const char c = (char)(UART_DATA & 0xFFu);
            if (c == '\r') {
                const int got = on_line(port, f);
                line_len = 0;
                if (got) {
                    return TBM_PORT_FRAME;
                }
            } else if (c == '\n') {
                /* some hosts end lines with CR LF */
            } else if (line_len < TBM_SLCAN_LINE_MAX) {
                line[line_len++] = c;
            } else {
                line_overflow = 1;
            }
        }
        if ((uint32_t)(tbm_port_time_us() - start) >= timeout_us) {
            return TBM_PORT_TIMEOUT;
        }
        wait_event();
    }
}

void tbm_port_close(tbm_port_t *port)
{
    if (port == NULL || (port->flags & TBM_PORT_F_OPEN) == 0u) {
        return;
    }
    port->handle = -1;
    port->flags = 0u;
}

/* SLCAN over the UART (the PIL bus) has no CAN controller and no bus errors: always error-active. */
tbm_port_bus_state_t tbm_port_bus_state(const tbm_port_t *port)
{
    (void)port;
    return TBM_PORT_BUS_ACTIVE;
}

uint32_t tbm_port_time_us(void)
{
    hw_init();
    update_time();
    return time_us + time_offset_us;
}

uint32_t tbm_port_instructions(void)
{
    hw_init();
    update_time();
    return ticks_total * instr_per_tick; /* differences are exact modulo 2^32 */
}

void tbm_port_tick_us(uint32_t elapsed_us)
{
    time_offset_us += elapsed_us;
}

const char *tbm_port_op_str(tbm_port_op_t op)
{
    switch (op) {
    case TBM_PORT_OP_NONE: return "no failure";
    case TBM_PORT_OP_ARGS: return "invalid arguments";
    case TBM_PORT_OP_SOCKET: return "claim the UART";
    case TBM_PORT_OP_IFINDEX: return "find the UART";
    case TBM_PORT_OP_IFSTATE: return "UART state";
    case TBM_PORT_OP_FD: return "enable CAN FD";
    case TBM_PORT_OP_FILTER: return "acceptance filters";
    case TBM_PORT_OP_ERR_FILTER: return "error frames";
    case TBM_PORT_OP_BIND: return "open the SLCAN channel";
    case TBM_PORT_OP_POLL: return "wait for a frame";
    case TBM_PORT_OP_READ: return "read a frame";
    case TBM_PORT_OP_WRITE: return "send a frame";
    case TBM_PORT_OP_CLOSED: return "port not open";
    case TBM_PORT_OP_COUNT_:
    default: return "unknown step";
    }
}

const char *tbm_port_hint(const tbm_port_t *port)
{
    (void)port;
    return "";
}

/* SPDX-License-Identifier: Apache-2.0 */
/*
 * firmware/bench/bench_hw.c -- SysTick, semihosting output and exit for the bench on QEMU's
 * mps2-an386. Under -icount shift=0 the virtual clock advances 1 ns per executed instruction and
 * the board's 25 MHz SYSCLK drives SysTick (CLKSOURCE = core clock), so one tick is 40
 * instructions; bench.c calibrates that with bench_spin() instead of assuming it.
 */
#include "bench_hw.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SYST_MASK 0x00FFFFFFu

#define SEMI_SYS_WRITE0 0x04u
#define SEMI_SYS_EXIT 0x18u
#define SEMI_EXIT_OK 0x20026u      /* ADP_Stopped_ApplicationExit */
#define SEMI_EXIT_FAIL 0x20023u    /* ADP_Stopped_RunTimeErrorUnknown: QEMU exits with status 1 */

static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void bench_counter_start(void)
{
    SYST_CSR = 0u;
    SYST_RVR = SYST_MASK;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* ENABLE | CLKSOURCE (core clock), no TICKINT */
}

uint32_t bench_counter_read(void)
{
    return SYST_CVR & SYST_MASK;
}

uint32_t bench_counter_since(uint32_t start)
{
    /* down counter */
    return (start - bench_counter_read()) & SYST_MASK;
}

void bench_spin(uint32_t iterations)
{
    if (iterations == 0u) {
        return;
    }
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(iterations) : : "cc");
}

void bench_puts(const char *s)
{
    (void)semihost(SEMI_SYS_WRITE0, s);
}

void bench_put_u32(uint32_t v)
{
    char buf[12];
    int i = 11;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v != 0u && i > 0);
    bench_puts(buf + i);
}

void bench_put_i32(int32_t v)
{
    if (v < 0) {
        bench_puts("-");
        bench_put_u32((uint32_t)(-(v + 1)) + 1u);
    } else {
        bench_put_u32((uint32_t)v);
    }
}

void bench_put_fixed(uint32_t v, int decimals)
{
    uint32_t p = 1u;
    uint32_t frac;
    char buf[12];
    int i;
    for (i = 0; i < decimals; ++i) {
        p *= 10u;
    }
    bench_put_u32(v / p);
    if (decimals <= 0) {
        return;
    }
    frac = v % p;
    buf[decimals + 1] = '\0';
    buf[0] = '.';
    for (i = decimals; i >= 1; --i) {
        buf[i] = (char)('0' + (int)(frac % 10u));
        frac /= 10u;
    }
    bench_puts(buf);
}

void bench_exit(int failed)
{
    (void)semihost(SEMI_SYS_EXIT, (const void *)(uintptr_t)(failed ? SEMI_EXIT_FAIL : SEMI_EXIT_OK));
    for (;;) {
    }
}

/* SPDX-License-Identifier: Apache-2.0 */
/*
 * firmware/bench/bench_hw.h -- what the instruction-count bench needs from the emulated board
 * (QEMU mps2-an386 under -icount shift=0): a counter, text output and exit. Not part of libtbm.
 */
#ifndef BENCH_HW_H
#define BENCH_HW_H

#include <stdint.h>

/* Start SysTick free-running from the core clock (24-bit down counter, no interrupt). */
void bench_counter_start(void);

/* SysTick ticks since `start` (a value of bench_counter_read), modulo 2^24. */
uint32_t bench_counter_read(void);
uint32_t bench_counter_since(uint32_t start);

/* Run a loop of exactly 2 * iterations Thumb instructions (subs + bne), for the calibration. */
void bench_spin(uint32_t iterations);

/* Semihosting output (SYS_WRITE0) and exit (SYS_EXIT: 0 = success). */
void bench_puts(const char *s);
void bench_put_u32(uint32_t v);
void bench_put_i32(int32_t v);
/* v / 10^decimals with that many digits after the point (v >= 0). */
void bench_put_fixed(uint32_t v, int decimals);
void bench_exit(int failed);

#endif /* BENCH_HW_H */

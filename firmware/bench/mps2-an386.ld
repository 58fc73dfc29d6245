/* SPDX-License-Identifier: Apache-2.0 */
/*
 * firmware/bench/mps2-an386.ld -- the instruction-count bench on QEMU's mps2-an386 (Cortex-M4F):
 * code in ZBT SSRAM1 at 0x00000000 (where the core fetches its vector table), data in
 * SSRAM2/3 at 0x20000000. Sizes kept at the cross image's (firmware/cross/cortex-m4f.ld) order of
 * magnitude, but the bench holds two agents, so RAM is larger than an STM32F42x's.
 */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4096K
    RAM   (rw)  : ORIGIN = 0x20000000, LENGTH = 4096K
}

__stack_size = DEFINED(__stack_size) ? __stack_size : 32K;

INCLUDE sections.ld

/* SPDX-License-Identifier: Apache-2.0 */
/*
 * firmware/port/mps2/mps2.ld -- the PIL images on QEMU's MPS2 boards (mps2-an386: Cortex-M4F,
 * mps2-an500: Cortex-M7; docs/hil.md): code in ZBT SSRAM1 at 0x00000000 (where the core fetches
 * its vector table), data in ZBT SSRAM2/3 at 0x20000000 (4 MiB each on both boards, QEMU
 * hw/arm/mps2.c). The sizes against a real part's memory are those of build/cross/<target>/tbm.elf
 * (`make cross`), which links the same code with the part's linker script.
 */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4096K
    RAM   (rw)  : ORIGIN = 0x20000000, LENGTH = 4096K
}

__stack_size = DEFINED(__stack_size) ? __stack_size : 32K;

INCLUDE sections.ld

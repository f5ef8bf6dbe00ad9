/* Cortex-M4F image for QEMU's mps2-an386: code at 0x00000000, data SRAM at
 * 0x20000000 (the board has more of both than this uses). */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 1M
}
ENTRY(reset_handler)
SECTIONS
{
  .text : {
    KEEP(*(.vectors))
    *(.text*)
    *(.rodata*)
    . = ALIGN(8);
  } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  __data_load = LOADADDR(.data);
  .data : ALIGN(8) {
    __data_start = .;
    *(.data*)
    . = ALIGN(8);
    __data_end = .;
  } > RAM AT > FLASH
  .bss (NOLOAD) : ALIGN(8) {
    __bss_start = .;
    *(.bss*)
    *(COMMON)
    . = ALIGN(8);
    __bss_end = .;
  } > RAM
  /* newlib's sbrk grows the heap from `end` (printf's buffers). */
  end = .;
  __stack_top = ORIGIN(RAM) + LENGTH(RAM);
}

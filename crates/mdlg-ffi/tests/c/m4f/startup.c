/* A minimal Cortex-M4F start-up for the C tests under QEMU (mps2-an386):
 * enable the FPU, copy .data, zero .bss, open the semihosting handles,
 * exit(main()). newlib's own rdimon crt0 faulted on this board. Also the
 * instruction counter the test reads: CMSDK APB timer 0 (25 MHz) counting
 * down, which under `qemu -icount shift=0` advances once per 40
 * instructions. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_top;
extern void initialise_monitor_handles(void);
int main(void);
void reset_handler(void);
void fault_handler(void);

#define TIMER0_CTRL (*(volatile uint32_t *)0x40000000u)
#define TIMER0_VALUE (*(volatile uint32_t *)0x40000004u)
#define TIMER0_RELOAD (*(volatile uint32_t *)0x40000008u)
#define CPACR (*(volatile uint32_t *)0xE000ED88u)

#define FAULT ((uintptr_t)fault_handler)
__attribute__((section(".vectors"), used)) static const uintptr_t vectors[16] = {
    (uintptr_t)&__stack_top, (uintptr_t)reset_handler, FAULT, FAULT, FAULT, FAULT, FAULT, 0, 0, 0,
    0, FAULT, FAULT, 0, FAULT, FAULT,
};

void fault_handler(void) { exit(3); }

uint32_t mdlg_counter(void) { return TIMER0_VALUE; }

/* Timer counts of a loop of exactly 200001 instructions (a `mov`, then
 * 100000 × `subs` + `bne`): the counter's scale, measured. */
uint32_t mdlg_calibrate(void) {
    uint32_t c0 = TIMER0_VALUE;
    __asm volatile("ldr r0, =100000\n1: subs r0, #1\n bne 1b" ::: "r0", "cc");
    return c0 - TIMER0_VALUE;
}

void reset_handler(void) {
    CPACR |= 0xFu << 20; /* CP10, CP11: full access to the FPU */
    __asm volatile("dsb\n isb");
    memcpy(&__data_start, &__data_load, (size_t)((char *)&__data_end - (char *)&__data_start));
    memset(&__bss_start, 0, (size_t)((char *)&__bss_end - (char *)&__bss_start));
    initialise_monitor_handles();
    TIMER0_RELOAD = 0xFFFFFFFFu;
    TIMER0_VALUE = 0xFFFFFFFFu;
    TIMER0_CTRL = 1u;
    exit(main());
}

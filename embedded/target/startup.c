/*
 * Minimal start-up for the closed-loop test on an emulated Cortex-M4 board
 * (QEMU mps2-an386): vector table, FPU enable, .data/.bss set-up, semihosting
 * stdio (newlib's librdimon), main(), exit code to the host. Test harness only;
 * firmware has its own start-up.
 */
#include <stdlib.h>

extern unsigned long _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);
extern void initialise_monitor_handles(void);

void Reset_Handler(void);
void Fault_Handler(void);
void _init(void);
void _fini(void);

/* crti/crtn are not linked (-nostartfiles): newlib's init/fini arrays call these. */
void _init(void) {}
void _fini(void) {}

void Reset_Handler(void) {
  unsigned long *src = &_sidata, *dst = &_sdata;
  /* CP10/CP11 full access (FPU), before any floating-point instruction */
  *(volatile unsigned long *)0xE000ED88ul |= 0xFul << 20;
  __asm volatile("dsb\n\tisb" ::: "memory");
  while (dst < &_edata) *dst++ = *src++;
  for (dst = &_sbss; dst < &_ebss;) *dst++ = 0;
  initialise_monitor_handles();
  exit(main());
}

void Fault_Handler(void) { _Exit(99); }

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
  (void (*)(void))&_estack, Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
  Fault_Handler, 0, 0, 0, 0, Fault_Handler, Fault_Handler, 0, Fault_Handler, Fault_Handler,
};

/*
 * The smallest firmware around one controller: vector table, start-up, the model's default
 * settings, init and the RK-NARMA-L2 step called once per (simulated) sample, nothing else
 * (no libc stdio). Linked with --gc-sections, its flash and RAM are what the controller costs
 * an application (`make -C embedded m4-min`, docs/embedding.md).
 *
 * With -DMIN_FW_PROBE it also paints the stack, runs steps and prints, through semihosting,
 * the deepest stack the init and the steps reached (then it is no longer minimal: the size is
 * taken from the build without the probe).
 */
#include "rkctl_ctrl.h"

#ifdef MIN_FW_PROBE
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
extern void initialise_monitor_handles(void);
void _init(void);
void _fini(void);
void _init(void) {}
void _fini(void) {}
#endif

extern unsigned long _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void Reset_Handler(void);
void Fault_Handler(void);

static RKCTL_PREFIX(ctrl) ctrl;
/* the plant's I/O, as a driver would hand them over */
volatile casadi_real io_m[RKCTL_NM];
volatile casadi_real io_r[RKCTL_K * RKCTL_NY];
volatile casadi_real io_u[RKCTL_NU];
volatile int io_flags;

static int setup(void) {
  RKCTL_PREFIX(ctrl_params) p;
  RKCTL_PREFIX(ctrl_default_params)(&p);
  return RKCTL_PREFIX(ctrl_init)(&ctrl, &p);
}

static void sample(void) {
  casadi_real m[RKCTL_NM], r[RKCTL_K * RKCTL_NY], u[RKCTL_NU];
  int i;
  for (i = 0; i < RKCTL_NM; ++i) m[i] = io_m[i];
  for (i = 0; i < RKCTL_K * RKCTL_NY; ++i) r[i] = io_r[i];
  io_flags = RKCTL_PREFIX(narma_l2_step)(&ctrl, m, r, u);
  for (i = 0; i < RKCTL_NU; ++i) io_u[i] = u[i];
}

#ifdef MIN_FW_PROBE
#define PAINT 0xA5A5A5A5ul
#define PAINT_WORDS 4096 /* 16 KB below the top of the stack */
static unsigned long depth(void) {
  unsigned long top = (unsigned long)&_estack;
  volatile unsigned long *q = (volatile unsigned long *)(top - 4ul * PAINT_WORDS);
  while ((unsigned long)q < top && *q == PAINT) ++q;
  return top - (unsigned long)q;
}
static void paint(void) {
  unsigned long top = (unsigned long)&_estack, here = 0;
  volatile unsigned long *q = (volatile unsigned long *)(top - 4ul * PAINT_WORDS);
  while ((unsigned long)q < (unsigned long)&here - 64ul) *q++ = PAINT; /* up to just below this frame */
}
#endif

int main(void) {
  int n;
  for (n = 0; n < RKCTL_NM; ++n) io_m[n] = (casadi_real)0.1;
  for (n = 0; n < RKCTL_K * RKCTL_NY; ++n) io_r[n] = (casadi_real)0.2;
#ifdef MIN_FW_PROBE
  {
    unsigned long d_init, d_step;
    int err;
    initialise_monitor_handles();
    paint();
    err = setup();
    d_init = depth();
    paint();
    for (n = 0; n < 20; ++n) {
      io_m[0] = n % 3 == 1 ? (casadi_real)NAN : (casadi_real)(0.1 + 0.01 * n); /* a missing value now and then */
      sample();
    }
    d_step = depth();
    printf("stack init %lu step %lu err %d flags %d\n", d_init, d_step, err, io_flags);
    exit(0);
  }
#else
  if (setup() != 0) {
    for (;;) {
    }
  }
  for (;;) {
    sample();
  }
#endif
  return 0;
}

void Reset_Handler(void) {
  unsigned long *src = &_sidata, *dst = &_sdata;
  *(volatile unsigned long *)0xE000ED88ul |= 0xFul << 20; /* FPU: CP10/CP11 full access */
  __asm volatile("dsb\n\tisb" ::: "memory");
  while (dst < &_edata) *dst++ = *src++;
  for (dst = &_sbss; dst < &_ebss;) *dst++ = 0;
  (void)main();
  for (;;) {
  }
}

void Fault_Handler(void) {
  for (;;) {
  }
}

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
  (void (*)(void))&_estack, Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
  Fault_Handler, 0, 0, 0, 0, Fault_Handler, Fault_Handler, 0, Fault_Handler, Fault_Handler,
};

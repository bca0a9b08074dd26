/*
 * Host timing of one controller step. For each run of RKCTL_CASES_HEADER (see
 * closed_loop.c) the closed loop is run once against the C plant to record the
 * measurements; then the controller alone replays them (init + every sample),
 * which repeats exactly the closed loop's controller computations, ROUNDS times.
 *
 *   bench_step [ROUNDS]      prints: <run name> <median ns/step> <min ns/step> <steps>
 *
 * With ROUNDS = 1 it is the workload for callgrind's instruction count
 * (--toggle-collect=<model>_narma_l2_step).
 *
 * Built with -DBENCH_SYSTICK for a Cortex-M (QEMU mps2-an386), it counts SysTick
 * ticks (processor clock) instead, one round, and first prints
 * "calibration <ticks for 100000 nop>"; under `qemu -icount shift=0` the
 * virtual clock advances one step per instruction, so ticks * 100000 / calibration
 * is the number of instructions executed (not cycles: QEMU models no timing).
 * It also counts every sample: for each run, the closed loop's replay ("nominal") and the
 * same replay with faults injected ("faults": missing, infinite and implausible readings,
 * all channels missing, an unreachable and a non-finite reference, a stuck channel, an offset,
 * a dropout run: the fallback, saturation, rejection and sensor-FDI paths), printing
 *   wcet <run> <variant> <median> <max> <sample of the max> <min> <OR of the step flags> <m...> <r...>
 * in ticks per step, with the measurements and the next reference of the slowest sample; each
 * includes one SysTick read and the loop, which "overhead <median> <max>" (the same loop around
 * a step that does nothing) measures.
 */
#ifndef BENCH_SYSTICK
#define _POSIX_C_SOURCE 199309L
#include <time.h>
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "plant_sim.h"
#include "rkctl_ctrl.h"

typedef struct {
  const char *name;
  int gpc;
  int steps;
  const double *settings;
  const double *x0;
  const double *plant_p;
  int plant_p_rows;
  const double *noise;
  const double *ref;
} case_run;

#include RKCTL_CASES_HEADER

#define MAX_STEPS 5000
typedef RKCTL_PREFIX(ctrl) ctrl_t;
typedef RKCTL_PREFIX(ctrl_params) params_t;
typedef int (*step_fn)(ctrl_t *, const casadi_real *, const casadi_real *, casadi_real *);

static ctrl_t ctrl;
static casadi_real M[MAX_STEPS][RKCTL_NM], R[MAX_STEPS][RKCTL_K * RKCTL_NY];
#ifdef BENCH_SYSTICK
static casadi_real MF[MAX_STEPS][RKCTL_NM], RF[MAX_STEPS][RKCTL_K * RKCTL_NY];
static double per_step[MAX_STEPS], sorted[MAX_STEPS];
#endif

#ifdef BENCH_SYSTICK
#define SYST_CSR (*(volatile unsigned long *)0xE000E010ul)
#define SYST_RVR (*(volatile unsigned long *)0xE000E014ul)
#define SYST_CVR (*(volatile unsigned long *)0xE000E018ul)
static unsigned long ticks_hi; /* 24-bit down-counter unwrapped by polling often enough */
static unsigned long last_cvr;
static double now_ns(void) { /* SysTick ticks, not ns */
  unsigned long v = SYST_CVR;
  ticks_hi += (last_cvr - v) & 0xFFFFFFul;
  last_cvr = v;
  return (double)ticks_hi;
}
static void timer_start(void) {
  SYST_RVR = 0xFFFFFFul;
  SYST_CVR = 0;
  SYST_CSR = 5; /* enable, processor clock, no interrupt */
  last_cvr = SYST_CVR;
  ticks_hi = 0;
}
#else
static double now_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}
#endif

static int cmp(const void *a, const void *b) {
  double d = *(const double *)a - *(const double *)b;
  return (d > 0) - (d < 0);
}

/* The settings struct from its entries in flat order (<model>_ctrl_params_entry; the harness writes them so). */
static void load_params(params_t *p, const double *s) {
  int i;
  for (i = 0; i < RKCTL_PARAMS_N; ++i) *RKCTL_PREFIX(ctrl_params_entry)(p, i) = (casadi_real)s[i];
}

static step_fn pick(int gpc) {
#if RKCTL_HAS_NARMA_L2 && RKCTL_HAS_GPC
  return gpc ? RKCTL_PREFIX(gpc_step) : RKCTL_PREFIX(narma_l2_step);
#elif RKCTL_HAS_GPC
  (void)gpc;
  return RKCTL_PREFIX(gpc_step);
#else
  (void)gpc;
  return RKCTL_PREFIX(narma_l2_step);
#endif
}

#ifdef BENCH_SYSTICK
/* The recorded inputs with faults injected, deterministically (the paths a nominal run never takes). */
static void inject_faults(int N) {
  int n, i;
  for (n = 0; n < N; ++n) {
    for (i = 0; i < RKCTL_NM; ++i) MF[n][i] = M[n][i];
    for (i = 0; i < RKCTL_K * RKCTL_NY; ++i) RF[n][i] = R[n][i];
    switch (n % 20) {
      case 3: MF[n][0] = (casadi_real)NAN; break;                      /* one reading missing */
      case 7: for (i = 0; i < RKCTL_NM; ++i) MF[n][i] = (casadi_real)NAN; break; /* all missing */
      case 11: MF[n][RKCTL_NM - 1] = (casadi_real)INFINITY; break;     /* infinite */
      case 13: MF[n][0] += (casadi_real)0.2; break;                    /* a jump beyond the gate */
      case 15: MF[n][RKCTL_NM - 1] = (casadi_real)-5; break;           /* implausible: out of range */
      case 17: for (i = 0; i < RKCTL_K * RKCTL_NY; ++i) RF[n][i] = (casadi_real)5; break; /* unreachable: saturation */
      case 19: RF[n][0] = (casadi_real)NAN; break;                     /* non-finite reference: fallback */
      default: break;
    }
    if (n >= 200 && n < 260) MF[n][0] = M[199][0];                     /* stuck: FDI */
    if (n >= 400 && n < 480) MF[n][RKCTL_NM > 1 ? 1 : 0] += (casadi_real)0.05; /* an offset: FDI bias */
    if (n >= 600 && n < 612) MF[n][RKCTL_NM - 1] = (casadi_real)NAN;   /* a dropout run: FDI dropout */
  }
}

/* Every sample of one replay, ticks per step: median, max (and its sample), min, OR of the flags. */
static void replay_per_sample(const case_run *cr, const params_t *p, step_fn step, int N,
                              casadi_real (*m)[RKCTL_NM], casadi_real (*r)[RKCTL_K * RKCTL_NY], const char *variant) {
  int n, arg = 0;
  unsigned flags = 0;
  double prev, cur;
  casadi_real u[RKCTL_NU];
  RKCTL_PREFIX(ctrl_init)(&ctrl, p);
  prev = now_ns();
  for (n = 0; n < N; ++n) {
    int f = step(&ctrl, m[n], r[n], u);
    if (f > 0) flags |= (unsigned)f;
    cur = now_ns();
    per_step[n] = cur - prev;
    prev = cur;
  }
  for (n = 0; n < N; ++n) {
    sorted[n] = per_step[n];
    if (per_step[n] > per_step[arg]) arg = n;
  }
  qsort(sorted, (size_t)N, sizeof sorted[0], cmp);
  printf("wcet %s %s %.0f %.0f %d %.0f %u", cr->name, variant, sorted[N / 2], sorted[N - 1], arg, sorted[0], flags);
  for (n = 0; n < RKCTL_NM; ++n) printf(" %.9g", (double)m[arg][n]); /* the inputs of the slowest sample */
  for (n = 0; n < RKCTL_NY; ++n) printf(" %.9g", (double)r[arg][n]);
  printf("\n");
}

/* The same loop around a step that does nothing: the ticks the measurement itself adds per sample. */
static int __attribute__((noinline)) nop_step(ctrl_t *c, const casadi_real *m, const casadi_real *r, casadi_real *u) {
  (void)c;
  (void)m;
  (void)r;
  u[0] = (casadi_real)0;
  return 0;
}
static void overhead(void) {
  int n, N = 200;
  double prev, cur;
  casadi_real u[RKCTL_NU];
  prev = now_ns();
  for (n = 0; n < N; ++n) {
    (void)nop_step(&ctrl, M[n], R[n], u);
    cur = now_ns();
    per_step[n] = cur - prev;
    prev = cur;
  }
  for (n = 0; n < N; ++n) sorted[n] = per_step[n];
  qsort(sorted, (size_t)N, sizeof sorted[0], cmp);
  printf("overhead %.0f %.0f\n", sorted[N / 2], sorted[N - 1]);
}

int main(void) {
  int rounds = 1, c;
  static double t[1000];
  double c0;
  volatile int k;
  timer_start();
  c0 = now_ns();
  for (k = 0; k < 100; ++k) __asm volatile(".rept 1000\n\tnop\n\t.endr" ::: "memory");
  printf("calibration %.0f\n", now_ns() - c0); /* 100,000 nop (+ ~0.5 % loop) */
  overhead();
#else
int main(int argc, char **argv) {
  int rounds = argc > 1 ? atoi(argv[1]) : 15, c;
  static double t[1000];
#endif
  if (rounds < 1 || rounds > 1000) return 2;
  for (c = 0; c < CASES_NRUNS; ++c) {
    const case_run *cr = &CASES[c];
    step_fn step = pick(cr->gpc);
    params_t p;
    double x[RKCTL_NX], xn[RKCTL_NX], y[RKCTL_NY], mt[RKCTL_NM], ud[RKCTL_NU];
    casadi_real u[RKCTL_NU];
    int n, i, k, rd, N = cr->steps < MAX_STEPS ? cr->steps : MAX_STEPS;
    volatile double sink = 0;
    RKCTL_PREFIX(ctrl_default_params)(&p);
    load_params(&p, cr->settings);
    if (RKCTL_PREFIX(ctrl_init)(&ctrl, &p)) return 1;
    for (i = 0; i < RKCTL_NX; ++i) x[i] = cr->x0[i];
    for (i = 0; i < RKCTL_NU; ++i) ud[i] = (double)p.u_init[i];
    for (n = 0; n < N; ++n) { /* record the closed loop's measurements and references */
      plant_sim_output(x, ud, y, mt);
      for (i = 0; i < RKCTL_NM; ++i) M[n][i] = (casadi_real)(cr->noise ? mt[i] + cr->noise[n * RKCTL_NM + i] : mt[i]);
      for (k = 1; k <= RKCTL_K; ++k) {
        int row = n + k < cr->steps ? n + k : cr->steps - 1;
        for (i = 0; i < RKCTL_NY; ++i) R[n][(k - 1) * RKCTL_NY + i] = (casadi_real)cr->ref[row * RKCTL_NY + i];
      }
      step(&ctrl, M[n], R[n], u);
      for (i = 0; i < RKCTL_NU; ++i) ud[i] = (double)u[i];
      plant_sim_step(x, ud, cr->plant_p + (cr->plant_p_rows > 1 ? n : 0) * CASES_NPLANT, xn);
      for (i = 0; i < RKCTL_NX; ++i) x[i] = xn[i];
    }
    for (rd = 0; rd < rounds; ++rd) { /* replay: the controller alone */
      double t0;
      RKCTL_PREFIX(ctrl_init)(&ctrl, &p);
      t0 = now_ns();
      for (n = 0; n < N; ++n) {
        step(&ctrl, M[n], R[n], u);
        sink += (double)u[0];
#ifdef BENCH_SYSTICK
        (void)now_ns(); /* unwrap the counter every step */
#endif
      }
      t[rd] = (now_ns() - t0) / N;
    }
    qsort(t, (size_t)rounds, sizeof t[0], cmp);
    printf("%s %.1f %.1f %d\n", cr->name, t[rounds / 2], t[0], N);
#ifdef BENCH_SYSTICK
    replay_per_sample(cr, &p, step, N, M, R, "nominal");
    inject_faults(N);
    replay_per_sample(cr, &p, step, N, MF, RF, "faults");
#endif
  }
  return 0;
}

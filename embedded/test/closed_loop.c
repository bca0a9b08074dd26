/*
 * Closed-loop test program: the controller library (rkctl_ctrl.c + the generated
 * fused step) against the true plant simulated in C (plant_sim.c), on the runs
 * listed in RKCTL_CASES_HEADER (written by embedded/harness.py from the Python
 * runtime's scenario: settings, true initial state, true-plant parameters per
 * sample, measurement noise per sample, reference). The same source runs on the
 * host and on an emulated Cortex-M4 (semihosting for stdout).
 *
 * The loop is the one of rkctl.runner.run_closed_loop:
 *   y[n], m[n] = plant outputs; m[n] += noise[n]
 *   u[n] = step(ctrl, m[n], r[n+1..n+K])
 *   x = plant_step(x, u[n], p(t_n + Ts/2))
 *
 * Output, one line per sample:  n u[NU] x_hat[NX] theta[NTHETA] y[NY] flags
 * framed by "run <name>" and "end <name> <errors>"; last line "done <errors>".
 */
#include <stdio.h>

#include "plant_sim.h"
#include "rkctl_ctrl.h"

/* What one run needs; the arrays are in RKCTL_CASES_HEADER. */
typedef struct {
  const char *name;
  int gpc;                /* 0: RK-NARMA-L2, 1: RK-GPC */
  int steps;              /* samples */
  const double *settings; /* the entries of <model>_ctrl_params, in flat order */
  const double *x0;       /* true initial state */
  const double *plant_p;  /* true-plant parameters: one row, or one row per sample */
  int plant_p_rows;
  const double *noise;    /* additive measurement noise, steps x NM, or 0 */
  const double *ref;      /* reference r[n], steps x NY */
} case_run;

#include RKCTL_CASES_HEADER

typedef RKCTL_PREFIX(ctrl) ctrl_t;
typedef RKCTL_PREFIX(ctrl_params) params_t;

static ctrl_t ctrl; /* static storage, as in firmware */

/* The settings struct from its entries in flat order (<model>_ctrl_params_entry; the harness writes them so). */
static void load_params(params_t *p, const double *s) {
  int i;
  for (i = 0; i < RKCTL_PARAMS_N; ++i) *RKCTL_PREFIX(ctrl_params_entry)(p, i) = (casadi_real)s[i];
}

static void put(const char *sep, double v) { printf("%s%.17g", sep, v); }

static int run(const case_run *c) {
  params_t p;
  double x[RKCTL_NX], xn[RKCTL_NX], y[RKCTL_NY], m_true[RKCTL_NM], ud[RKCTL_NU];
  casadi_real m[RKCTL_NM], r[RKCTL_K * RKCTL_NY], u[RKCTL_NU];
  int n, i, k, err, flags, errors = 0;
  RKCTL_PREFIX(ctrl_default_params)(&p);
  load_params(&p, c->settings);
  err = RKCTL_PREFIX(ctrl_init)(&ctrl, &p);
  printf("run %s\n", c->name);
  if (err) {
    printf("init failed: %s\n", RKCTL_PREFIX(ctrl_error_name)(err));
    return 1;
  }
  for (i = 0; i < RKCTL_NX; ++i) x[i] = c->x0[i];
  for (i = 0; i < RKCTL_NU; ++i) ud[i] = (double)p.u_init[i];
  for (n = 0; n < c->steps; ++n) {
    const double *pp = c->plant_p + (c->plant_p_rows > 1 ? n : 0) * CASES_NPLANT;
    if (plant_sim_output(x, ud, y, m_true)) return errors + 1;
    for (i = 0; i < RKCTL_NM; ++i) m[i] = (casadi_real)(c->noise ? m_true[i] + c->noise[n * RKCTL_NM + i] : m_true[i]);
    for (k = 1; k <= RKCTL_K; ++k) {
      int row = n + k < c->steps ? n + k : c->steps - 1; /* held after the last sample */
      for (i = 0; i < RKCTL_NY; ++i) r[(k - 1) * RKCTL_NY + i] = (casadi_real)c->ref[row * RKCTL_NY + i];
    }
#if RKCTL_HAS_NARMA_L2 && RKCTL_HAS_GPC
    flags = c->gpc ? RKCTL_PREFIX(gpc_step)(&ctrl, m, r, u) : RKCTL_PREFIX(narma_l2_step)(&ctrl, m, r, u);
#elif RKCTL_HAS_GPC
    flags = RKCTL_PREFIX(gpc_step)(&ctrl, m, r, u);
#else
    flags = RKCTL_PREFIX(narma_l2_step)(&ctrl, m, r, u);
#endif
    if (flags < 0) ++errors;
    printf("%d", n);
    for (i = 0; i < RKCTL_NU; ++i) put(" ", (double)u[i]);
    for (i = 0; i < RKCTL_NX; ++i) put(" ", (double)ctrl.x_hat[i]);
    for (i = 0; i < RKCTL_NTHETA; ++i) put(" ", (double)ctrl.theta[i]);
    for (i = 0; i < RKCTL_NY; ++i) put(" ", y[i]);
    printf(" %d\n", flags);
    for (i = 0; i < RKCTL_NU; ++i) ud[i] = (double)u[i];
    if (plant_sim_step(x, ud, pp, xn)) return errors + 1;
    for (i = 0; i < RKCTL_NX; ++i) x[i] = xn[i];
  }
  printf("end %s %d\n", c->name, errors);
  return errors;
}

int main(void) {
  int i, errors = 0;
  for (i = 0; i < CASES_NRUNS; ++i) errors += run(&CASES[i]);
  printf("done %d\n", errors);
  return errors != 0;
}

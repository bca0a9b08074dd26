/*
 * API behaviour of the controller library: settings checks, misuse, and a
 * scripted sequence of bad inputs (dropouts, infinities, implausible values,
 * masked channels, broken references) from RKCTL_SCRIPT_HEADER, written by
 * embedded/harness.py. tests/test_embedded.py runs the same script through the
 * Python runtime and compares every line.
 *
 * Output:
 *   init <label> <code>                    one line per invalid setting tried
 *   misuse <label> <code> <u_out == u_prev>
 *   <n> u[NU] x_hat[NX] theta[NTHETA] flags meas[NM] held[NTHETA] sensor[NM]
 *   done
 */
#include <stdio.h>

#include "rkctl_ctrl.h"
#include RKCTL_SCRIPT_HEADER

typedef RKCTL_PREFIX(ctrl) ctrl_t;
typedef RKCTL_PREFIX(ctrl_params) params_t;

static ctrl_t ctrl;

/* The settings struct from its entries in flat order (<model>_ctrl_params_entry; the harness writes them so). */
static void load_params(params_t *p, const double *s) {
  int i;
  for (i = 0; i < RKCTL_PARAMS_N; ++i) *RKCTL_PREFIX(ctrl_params_entry)(p, i) = (casadi_real)s[i];
}

static void try_init(const char *label, const params_t *p) {
  printf("init %s %d\n", label, RKCTL_PREFIX(ctrl_init)(&ctrl, p));
}

static void invalid_settings(const params_t *good) {
  params_t p;
  p = *good; p.Q[0] = (casadi_real)NAN; try_init("Q_nan", &p);
  p = *good; p.Q[0] = -p.Q[0]; try_init("Q_indefinite", &p);
#if RKCTL_NX > 1
  p = *good; p.Q[1] = p.Q[0]; p.Q[RKCTL_NX] = 0; try_init("Q_asymmetric", &p);
#endif
  p = *good; p.R[0] = 0; try_init("R_zero", &p);
  p = *good; p.R[0] = -p.R[0]; try_init("R_negative", &p);
  p = *good; p.R[RKCTL_NM - 1] = (casadi_real)NAN; try_init("R_nan", &p);
  p = *good; p.R[0] = (casadi_real)INFINITY; try_init("R_inf", &p);
  p = *good; p.P0[0] = (casadi_real)NAN; try_init("P0_nan", &p);
  p = *good; p.P0[0] = -1; try_init("P0_indefinite", &p);
  p = *good; p.x0[0] = (casadi_real)INFINITY; try_init("x0_inf", &p);
  p = *good; p.theta_lo[0] = p.theta_hi[0] + 1; try_init("theta_bounds", &p);
  p = *good; p.theta0[0] = p.theta_hi[0] + 1; try_init("theta0_out", &p);
  p = *good; p.u_lo[0] = p.u_hi[0] + 1; try_init("u_bounds", &p);
  p = *good; p.u_init[0] = p.u_hi[0] + 1; try_init("u_init_out", &p);
  p = *good; p.meas_lo[0] = (casadi_real)NAN; try_init("meas_range", &p);
  p = *good; p.gate_sigma = -1; try_init("gate_negative", &p);
  p = *good; p.mu = 0; try_init("mu_zero", &p);
  p = *good; p.mu = (casadi_real)1.5; try_init("mu_big", &p);
  p = *good; p.delta = -1; try_init("delta_negative", &p);
  p = *good; p.hold_tol = (casadi_real)NAN; try_init("hold_tol_nan", &p);
  p = *good; p.lam[0] = 0; try_init("lam_zero", &p);
  p = *good; p.lam[RKCTL_NU - 1] = -1; try_init("lam_negative", &p);
  p = *good; p.lam[0] = (casadi_real)INFINITY; try_init("lam_inf", &p);
  p = *good; p.y_scale[0] = 0; try_init("y_scale_zero", &p);
  p = *good; p.y_scale[RKCTL_NY - 1] = -1; try_init("y_scale_negative", &p);
  p = *good; p.du_max[0] = (casadi_real)NAN; try_init("du_max_nan", &p);
  p = *good; p.du_max[0] = -1; try_init("du_max_negative", &p);
  p = *good; p.theta_hi[0] = (casadi_real)NAN; try_init("theta_hi_nan", &p);
  p = *good; p.u_hi[0] = (casadi_real)INFINITY; try_init("u_hi_inf", &p);
  p = *good; p.gate_sigma = (casadi_real)NAN; try_init("gate_nan", &p);
  p = *good; p.delta = (casadi_real)INFINITY; try_init("delta_inf", &p);
  p = *good; p.fdi_k = -1; try_init("fdi_k_negative", &p);
  p = *good; p.fdi_k = (casadi_real)INFINITY; try_init("fdi_k_inf", &p);
  p = *good; p.fdi_h = 0; try_init("fdi_h_zero", &p);
  p = *good; p.fdi_h = (casadi_real)NAN; try_init("fdi_h_nan", &p);
  p = *good; p.fdi_h = (casadi_real)INFINITY; try_init("fdi_h_inf", &p); /* no CUSUM: valid */
  p = *good; p.fdi_flat = (casadi_real)2.5; try_init("fdi_flat_fraction", &p);
  p = *good; p.fdi_flat = 0; try_init("fdi_flat_off", &p); /* valid */
  p = *good; p.fdi_dropout = 0; try_init("fdi_dropout_zero", &p);
  p = *good; p.fdi_bias_samples = (casadi_real)2e9; try_init("fdi_bias_samples_big", &p);
  p = *good; p.fdi_recover = (casadi_real)NAN; try_init("fdi_recover_nan", &p);
  p = *good; p.fdi_quiet = 0; try_init("fdi_quiet_zero", &p);
  p = *good; p.fdi_startup = 0; try_init("fdi_startup_zero", &p);
  p = *good; p.fdi_tau = 0; try_init("fdi_tau_zero", &p);
  p = *good; p.fdi_k_large = -1; try_init("fdi_k_large_negative", &p);
  p = *good; p.fdi_h_large = 0; try_init("fdi_h_large_zero", &p);
  p = *good; p.fdi_gate = (casadi_real)NAN; try_init("fdi_gate_nan", &p);
  try_init("good", good);
}

static int same(const casadi_real *a, const casadi_real *b, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (a[i] != b[i]) return 0;
  }
  return 1;
}

static int step(const casadi_real *m, const casadi_real *r, casadi_real *u) {
#if RKCTL_HAS_NARMA_L2 && RKCTL_HAS_GPC
  return SCRIPT_GPC ? RKCTL_PREFIX(gpc_step)(&ctrl, m, r, u) : RKCTL_PREFIX(narma_l2_step)(&ctrl, m, r, u);
#elif RKCTL_HAS_GPC
  return RKCTL_PREFIX(gpc_step)(&ctrl, m, r, u);
#else
  return RKCTL_PREFIX(narma_l2_step)(&ctrl, m, r, u);
#endif
}

int main(void) {
  params_t good;
  casadi_real m[RKCTL_NM], r[RKCTL_K * RKCTL_NY], u[RKCTL_NU];
  int n, i, code;
  RKCTL_PREFIX(ctrl_default_params)(&good);
  load_params(&good, script_settings);
  for (i = 0; i < RKCTL_NM; ++i) m[i] = 0;
  for (i = 0; i < RKCTL_K * RKCTL_NY; ++i) r[i] = 0;

  /* misuse: before init, NULL arguments */
  ctrl.ready = 0;
  for (i = 0; i < RKCTL_NU; ++i) u[i] = -1;
  code = step(m, r, u);
  printf("misuse before_init %d %d\n", code, u[0] == -1);
  invalid_settings(&good);
  code = step(0, r, u);
  printf("misuse null_y %d %d\n", code, same(u, ctrl.u_prev, RKCTL_NU));
  for (i = 0; i < RKCTL_NU; ++i) u[i] = -1;
  code = step(m, 0, u);
  printf("misuse null_r %d %d\n", code, same(u, ctrl.u_prev, RKCTL_NU));
  printf("misuse null_u %d 1\n", step(m, r, 0));
  printf("misuse samples %lu 1\n", ctrl.samples);

  /* the scripted sequence */
  RKCTL_PREFIX(ctrl_init)(&ctrl, &good);
  for (n = 0; n < SCRIPT_STEPS; ++n) {
    for (i = 0; i < RKCTL_NM; ++i) {
      m[i] = (casadi_real)script_m[n * RKCTL_NM + i];
      ctrl.mask[i] = (casadi_real)script_mask[n * RKCTL_NM + i];
    }
    for (i = 0; i < RKCTL_K * RKCTL_NY; ++i) r[i] = (casadi_real)script_r[n * RKCTL_K * RKCTL_NY + i];
    code = step(m, r, u);
    printf("%d", n);
    for (i = 0; i < RKCTL_NU; ++i) printf(" %.17g", (double)u[i]);
    for (i = 0; i < RKCTL_NX; ++i) printf(" %.17g", (double)ctrl.x_hat[i]);
    for (i = 0; i < RKCTL_NTHETA; ++i) printf(" %.17g", (double)ctrl.theta[i]);
    printf(" %d", code);
    for (i = 0; i < RKCTL_NM; ++i) printf(" %u", (unsigned)ctrl.last.meas[i]);
    for (i = 0; i < RKCTL_NTHETA; ++i) printf(" %u", (unsigned)ctrl.last.held[i]);
    for (i = 0; i < RKCTL_NM; ++i) printf(" %u", (unsigned)ctrl.last.sensor[i]);
    printf("\n");
  }
  printf("done\n");
  return 0;
}

/*
 * rkctl controller library: state, settings checks and diagnostics around the
 * generated fused step (see rkctl_ctrl.h). Hand-written; C99; static memory;
 * nothing from libc but <math.h> (and the freestanding <float.h>). Builds warning-free with
 *   -std=c99 -Wall -Wextra -Werror -pedantic -Wconversion
 * for casadi_real = double and float.
 */
#include <float.h>

#include "rkctl_ctrl.h"

#define CTRL RKCTL_PREFIX(ctrl)
#define PARAMS RKCTL_PREFIX(ctrl_params)

/* "RKCT": set by a successful init. */
#define READY 0x524b4354ul

typedef int (*fused_fn)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

static casadi_real absval(casadi_real v) { return v < 0 ? -v : v; }

static int all_finite(const casadi_real *v, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (!isfinite(v[i])) return 0;
  }
  return 1;
}

/* Finite, symmetric (to 1e-12 relative, as the Python runtime checks) and
 * positive definite (all LDL' pivots > 0). */
static int is_covariance(const casadi_real *a) {
  casadi_real L[RKCTL_NX * RKCTL_NX];
  casadi_real d[RKCTL_NX];
  int i, j, k;
  if (!all_finite(a, RKCTL_NX * RKCTL_NX)) return 0;
  for (i = 0; i < RKCTL_NX; ++i) {
    for (j = 0; j < i; ++j) {
      casadi_real aij = a[j * RKCTL_NX + i], aji = a[i * RKCTL_NX + j];
      if (absval(aij - aji) > (casadi_real)1e-12 * absval(aji)) return 0;
    }
  }
  for (j = 0; j < RKCTL_NX; ++j) {
    casadi_real s = a[j * RKCTL_NX + j];
    for (k = 0; k < j; ++k) s -= L[j * RKCTL_NX + k] * L[j * RKCTL_NX + k] * d[k];
    if (!(s > 0)) return 0;
    d[j] = s;
    for (i = j + 1; i < RKCTL_NX; ++i) {
      casadi_real t = a[j * RKCTL_NX + i];
      for (k = 0; k < j; ++k) t -= L[i * RKCTL_NX + k] * L[j * RKCTL_NX + k] * d[k];
      L[i * RKCTL_NX + j] = t / s;
    }
  }
  return 1;
}

/* 0.5 (A + A'), as the Python runtime stores a covariance. */
static void symmetrize(casadi_real *out, const casadi_real *a) {
  int i, j;
  for (i = 0; i < RKCTL_NX; ++i) {
    for (j = 0; j < RKCTL_NX; ++j) {
      out[j * RKCTL_NX + i] = (casadi_real)0.5 * (a[j * RKCTL_NX + i] + a[i * RKCTL_NX + j]);
    }
  }
}

static void copy(casadi_real *dst, const casadi_real *src, int n) {
  int i;
  for (i = 0; i < n; ++i) dst[i] = src[i];
}

static void fill(casadi_real *dst, const double *src, int n) {
  int i;
  for (i = 0; i < n; ++i) dst[i] = (casadi_real)src[i];
}

void RKCTL_PREFIX(ctrl_default_params)(PARAMS *params) {
  static const double q[] = RKCTL_DEFAULT_Q, r[] = RKCTL_DEFAULT_R, p0[] = RKCTL_DEFAULT_P0;
  static const double x0[] = RKCTL_DEFAULT_X0, th0[] = RKCTL_DEFAULT_THETA0, u0[] = RKCTL_DEFAULT_U_INIT;
  static const double mlo[] = RKCTL_DEFAULT_MEAS_LO, mhi[] = RKCTL_DEFAULT_MEAS_HI;
  static const double gate[] = RKCTL_DEFAULT_GATE_SIGMA, mu[] = RKCTL_DEFAULT_MU;
  static const double delta[] = RKCTL_DEFAULT_DELTA, hold[] = RKCTL_DEFAULT_HOLD_TOL;
  static const double tlo[] = RKCTL_DEFAULT_THETA_LO, thi[] = RKCTL_DEFAULT_THETA_HI;
  static const double lam[] = RKCTL_DEFAULT_LAM, ulo[] = RKCTL_DEFAULT_U_LO, uhi[] = RKCTL_DEFAULT_U_HI;
  static const double ysc[] = RKCTL_DEFAULT_Y_SCALE, dumax[] = RKCTL_DEFAULT_DU_MAX;
  static const double fdi[] = RKCTL_DEFAULT_FDI;
  if (!params) return;
  fill(params->Q, q, RKCTL_NX * RKCTL_NX);
  fill(params->R, r, RKCTL_NM);
  fill(params->P0, p0, RKCTL_NX * RKCTL_NX);
  fill(params->x0, x0, RKCTL_NX);
  fill(params->theta0, th0, RKCTL_NTHETA);
  fill(params->u_init, u0, RKCTL_NU);
  fill(params->meas_lo, mlo, RKCTL_NM);
  fill(params->meas_hi, mhi, RKCTL_NM);
  fill(&params->gate_sigma, gate, 1);
  fill(&params->mu, mu, 1);
  fill(&params->delta, delta, 1);
  fill(&params->hold_tol, hold, 1);
  fill(params->theta_lo, tlo, RKCTL_NTHETA);
  fill(params->theta_hi, thi, RKCTL_NTHETA);
  fill(params->lam, lam, RKCTL_NU);
  fill(params->u_lo, ulo, RKCTL_NU);
  fill(params->u_hi, uhi, RKCTL_NU);
  fill(params->y_scale, ysc, RKCTL_NY);
  fill(params->du_max, dumax, RKCTL_NU);
  fill(params->fdi, fdi, 6);
}

/* A whole number in [lo, 1e9] (false for NaN and inf), as rkctl.model.setting_checks.check_fdi_samples. */
static int is_count(casadi_real v, casadi_real lo) {
  if (!(v >= lo && v <= (casadi_real)1e9)) return 0;
  return (casadi_real)(long)v == v;
}

/* The FDI settings, as rkctl.model.setting_checks.check_fdi_sigma / check_fdi_samples. */
static int fdi_ok(const casadi_real *f) {
  if (!(isfinite(f[0]) && f[0] >= 0)) return 0; /* k */
  if (!(f[1] > 0)) return 0;                    /* h; false for NaN, INFINITY = no CUSUM */
  return is_count(f[2], 0) && is_count(f[3], 1) && is_count(f[4], 1) && is_count(f[5], 1);
}

static int check(const PARAMS *p) {
  int i;
  if (!is_covariance(p->Q)) return RKCTL_ERR_Q;
  for (i = 0; i < RKCTL_NM; ++i) {
    if (!(isfinite(p->R[i]) && p->R[i] > 0)) return RKCTL_ERR_R;
  }
  if (!is_covariance(p->P0)) return RKCTL_ERR_P0;
  if (!all_finite(p->x0, RKCTL_NX)) return RKCTL_ERR_X0;
  for (i = 0; i < RKCTL_NTHETA; ++i) {
    if (!(p->theta_lo[i] <= p->theta_hi[i])) return RKCTL_ERR_THETA_BOUNDS; /* false for NaN */
  }
  for (i = 0; i < RKCTL_NTHETA; ++i) {
    if (!(isfinite(p->theta0[i]) && p->theta_lo[i] <= p->theta0[i] && p->theta0[i] <= p->theta_hi[i])) return RKCTL_ERR_THETA0;
  }
  for (i = 0; i < RKCTL_NU; ++i) {
    if (!(isfinite(p->u_lo[i]) && isfinite(p->u_hi[i]) && p->u_lo[i] <= p->u_hi[i])) return RKCTL_ERR_U_BOUNDS;
  }
  for (i = 0; i < RKCTL_NU; ++i) {
    if (!(isfinite(p->u_init[i]) && p->u_lo[i] <= p->u_init[i] && p->u_init[i] <= p->u_hi[i])) return RKCTL_ERR_U_INIT;
  }
  for (i = 0; i < RKCTL_NM; ++i) {
    if (!(p->meas_lo[i] <= p->meas_hi[i])) return RKCTL_ERR_MEAS_RANGE;
  }
  if (!(p->gate_sigma == 0 || (isfinite(p->gate_sigma) && p->gate_sigma > 0))) return RKCTL_ERR_GATE;
  if (!(p->mu > 0 && p->mu <= 1)) return RKCTL_ERR_MU;
  if (!(isfinite(p->delta) && p->delta >= 0)) return RKCTL_ERR_DELTA;
  if (!(isfinite(p->hold_tol) && p->hold_tol >= 0)) return RKCTL_ERR_HOLD_TOL;
  for (i = 0; i < RKCTL_NU; ++i) {
    if (!(isfinite(p->lam[i]) && p->lam[i] > 0)) return RKCTL_ERR_LAM;
  }
  for (i = 0; i < RKCTL_NY; ++i) {
    if (!(isfinite(p->y_scale[i]) && p->y_scale[i] > 0)) return RKCTL_ERR_Y_SCALE;
  }
  for (i = 0; i < RKCTL_NU; ++i) {
    if (!(p->du_max[i] > 0)) return RKCTL_ERR_DU_MAX; /* false for NaN; INFINITY is no limit */
  }
  if (!fdi_ok(p->fdi)) return RKCTL_ERR_FDI;
  return 0;
}

int RKCTL_PREFIX(ctrl_init)(CTRL *ctrl, const PARAMS *params) {
  int err, i;
  casadi_real *p;
  if (!ctrl || !params) return RKCTL_ERR_NULL;
  ctrl->ready = 0;
  err = check(params);
  if (err) return err;
  p = ctrl->p;
  symmetrize(p + RKCTL_P_Q, params->Q);
  copy(p + RKCTL_P_R, params->R, RKCTL_NM);
  copy(p + RKCTL_P_MEAS_LO, params->meas_lo, RKCTL_NM);
  copy(p + RKCTL_P_MEAS_HI, params->meas_hi, RKCTL_NM);
  p[RKCTL_P_GATE2] = params->gate_sigma > 0 ? params->gate_sigma * params->gate_sigma : (casadi_real)INFINITY;
  p[RKCTL_P_MU] = params->mu;
  p[RKCTL_P_DELTA] = params->delta;
  p[RKCTL_P_HOLD_TOL] = params->hold_tol;
  copy(p + RKCTL_P_THETA_LO, params->theta_lo, RKCTL_NTHETA);
  copy(p + RKCTL_P_THETA_HI, params->theta_hi, RKCTL_NTHETA);
  copy(p + RKCTL_P_LAM, params->lam, RKCTL_NU);
  copy(p + RKCTL_P_U_LO, params->u_lo, RKCTL_NU);
  copy(p + RKCTL_P_U_HI, params->u_hi, RKCTL_NU);
  for (i = 0; i < RKCTL_NY; ++i) p[RKCTL_P_W_Y + i] = 1 / (params->y_scale[i] * params->y_scale[i]);
  copy(p + RKCTL_P_DU_MAX, params->du_max, RKCTL_NU);
  copy(p + RKCTL_P_FDI, params->fdi, 6);
  /* the working precision's resolution: a repeated reading is evidence of a stuck sensor only well above it */
  p[RKCTL_P_FDI + 6] = sizeof(casadi_real) == sizeof(float) ? (casadi_real)FLT_EPSILON : (casadi_real)DBL_EPSILON;
  copy(ctrl->x_hat, params->x0, RKCTL_NX);
  symmetrize(ctrl->P, params->P0);
  copy(ctrl->theta, params->theta0, RKCTL_NTHETA);
  copy(ctrl->u_prev, params->u_init, RKCTL_NU);
  for (i = 0; i < RKCTL_NM; ++i) ctrl->mask[i] = 1;
  for (i = 0; i < RKCTL_FDI_MEM; ++i) ctrl->fdi[i] = 0; /* every channel healthy, no history */
  for (i = 0; i < RKCTL_NU; ++i) ctrl->last.ustar[i] = ctrl->last.du[i] = 0;
  for (i = 0; i < RKCTL_NM; ++i) ctrl->last.meas[i] = RKCTL_MEAS_OK;
  for (i = 0; i < RKCTL_NM; ++i) ctrl->last.sensor[i] = RKCTL_SENSOR_HEALTHY;
  for (i = 0; i < RKCTL_NTHETA; ++i) ctrl->last.held[i] = 0;
  ctrl->last.flags = 0;
  ctrl->samples = 0;
  ctrl->ready = READY;
  return 0;
}

/* Per-channel verdict from the step's (finite, in_range, in_gate) flags and the mask,
 * in the Python runtime's order of reasons. */
static unsigned char meas_reason(const casadi_real *flag3, casadi_real mask) {
  if (!(flag3[0] != 0 && mask != 0)) return RKCTL_MEAS_MISSING;
  if (flag3[1] == 0) return RKCTL_MEAS_RANGE;
  if (flag3[2] == 0) return RKCTL_MEAS_GATE;
  return RKCTL_MEAS_OK;
}

/* The state code of channel memory `m` (codes are small integers stored as reals). */
static unsigned char sensor_state(const casadi_real *m) {
  casadi_real st = m[RKCTL_FDI_STATE];
  if (st < (casadi_real)0.5) return RKCTL_SENSOR_HEALTHY;
  if (st < (casadi_real)1.5) return RKCTL_SENSOR_BIAS;
  if (st < (casadi_real)2.5) return RKCTL_SENSOR_STUCK;
  return RKCTL_SENSOR_DROPOUT;
}

/* The FDI let the EKF update use the channel: healthy, or biased with its offset
 * estimated over bias_samples samples (rkctl.estimation.fdi.channel_health). */
static int sensor_used(const casadi_real *m, unsigned char state, casadi_real bias_samples) {
  return state == RKCTL_SENSOR_HEALTHY || (state == RKCTL_SENSOR_BIAS && m[RKCTL_FDI_COUNT] >= bias_samples);
}

static int step(CTRL *c, fused_fn fn, const casadi_real *y_meas, const casadi_real *r_next, casadi_real *u_out) {
  const casadi_real *p;
  unsigned flags = 0;
  int i, first;
  if (!c || !u_out) return RKCTL_ERR_NULL;
  if (c->ready != READY) return RKCTL_ERR_NOT_INIT;
  if (!y_meas || !r_next) {
    copy(u_out, c->u_prev, RKCTL_NU); /* hold the last command: it is within bounds */
    return RKCTL_ERR_NULL;
  }
  p = c->p;
  first = c->samples == 0;
  c->first = first ? (casadi_real)1 : (casadi_real)0;
  c->arg[0] = c->x_hat;
  c->arg[1] = c->P;
  c->arg[2] = c->theta;
  c->arg[3] = c->u_prev;
  c->arg[4] = y_meas;
  c->arg[5] = c->mask;
  c->arg[6] = r_next;
  c->arg[7] = c->p;
  c->arg[8] = &c->first;
  c->arg[9] = c->fdi;
  c->res[0] = c->out_x;
  c->res[1] = c->out_P;
  c->res[2] = c->out_theta;
  c->res[3] = c->out_u;
  c->res[4] = c->last.ustar;
  c->res[5] = c->last.du;
  c->res[6] = c->out_status;
  c->res[7] = c->out_fdi;
  if (fn(c->arg, c->res, c->iw, c->w, 0) != 0) {
    copy(u_out, c->u_prev, RKCTL_NU); /* within bounds: it was applied */
    return RKCTL_ERR_STEP;
  }
  copy(c->x_hat, c->out_x, RKCTL_NX);
  copy(c->P, c->out_P, RKCTL_NX * RKCTL_NX);
  copy(c->theta, c->out_theta, RKCTL_NTHETA);
  copy(c->u_prev, c->out_u, RKCTL_NU);
  copy(u_out, c->out_u, RKCTL_NU);
  copy(c->fdi, c->out_fdi, RKCTL_FDI_MEM);
  if (c->out_status[RKCTL_S_ALL_FINITE] == 0) flags |= RKCTL_FLAG_FALLBACK;
  if (c->out_status[RKCTL_S_ILL_CONDITIONED] != 0) flags |= RKCTL_FLAG_ILL_CONDITIONED;
  for (i = 0; i < RKCTL_NU; ++i) {
    if (c->out_u[i] <= p[RKCTL_P_U_LO + i] || c->out_u[i] >= p[RKCTL_P_U_HI + i]) flags |= RKCTL_FLAG_SATURATED;
  }
  for (i = 0; i < RKCTL_NM; ++i) {
    const casadi_real *m = c->fdi + RKCTL_FDI_STRIDE * i;
    unsigned char st = sensor_state(m);
    /* a channel the FDI excludes is not used, as one the application masks */
    casadi_real use = c->mask[i] != 0 && sensor_used(m, st, p[RKCTL_P_FDI + 4]) ? (casadi_real)1 : (casadi_real)0;
    c->last.sensor[i] = st;
    if (st != RKCTL_SENSOR_HEALTHY) flags |= RKCTL_FLAG_SENSOR_FAULT;
    /* the first sample sets x_hat[0] from y[0]: no EKF update, nothing rejected */
    c->last.meas[i] = first ? (unsigned char)RKCTL_MEAS_OK : meas_reason(c->out_status + RKCTL_S_MEAS + 3 * i, use);
    if (c->last.meas[i] != RKCTL_MEAS_OK) flags |= RKCTL_FLAG_MEAS_REJECTED;
  }
  for (i = 0; i < RKCTL_NTHETA; ++i) {
    c->last.held[i] = c->out_status[RKCTL_S_HELD + i] != 0 ? (unsigned char)1 : (unsigned char)0;
    if (c->last.held[i]) flags |= RKCTL_FLAG_THETA_HELD;
    if (c->theta[i] <= p[RKCTL_P_THETA_LO + i] || c->theta[i] >= p[RKCTL_P_THETA_HI + i]) flags |= RKCTL_FLAG_THETA_AT_BOUND;
  }
  c->last.flags = flags;
  c->samples += 1;
  return (int)flags;
}

#if RKCTL_HAS_NARMA_L2
int RKCTL_PREFIX(narma_l2_step)(CTRL *ctrl, const casadi_real *y_meas, const casadi_real *r_next, casadi_real *u_out) {
  return step(ctrl, RKCTL_NARMA_L2_FN, y_meas, r_next, u_out);
}
#endif

#if RKCTL_HAS_GPC
int RKCTL_PREFIX(gpc_step)(CTRL *ctrl, const casadi_real *y_meas, const casadi_real *r_next, casadi_real *u_out) {
  return step(ctrl, RKCTL_GPC_FN, y_meas, r_next, u_out);
}
#endif

const char *RKCTL_PREFIX(ctrl_error_name)(int code) {
  switch (code) {
    case 0: return "ok";
    case RKCTL_ERR_NULL: return "RKCTL_ERR_NULL";
    case RKCTL_ERR_NOT_INIT: return "RKCTL_ERR_NOT_INIT";
    case RKCTL_ERR_STEP: return "RKCTL_ERR_STEP";
    case RKCTL_ERR_Q: return "RKCTL_ERR_Q";
    case RKCTL_ERR_R: return "RKCTL_ERR_R";
    case RKCTL_ERR_P0: return "RKCTL_ERR_P0";
    case RKCTL_ERR_X0: return "RKCTL_ERR_X0";
    case RKCTL_ERR_THETA_BOUNDS: return "RKCTL_ERR_THETA_BOUNDS";
    case RKCTL_ERR_THETA0: return "RKCTL_ERR_THETA0";
    case RKCTL_ERR_U_BOUNDS: return "RKCTL_ERR_U_BOUNDS";
    case RKCTL_ERR_U_INIT: return "RKCTL_ERR_U_INIT";
    case RKCTL_ERR_MEAS_RANGE: return "RKCTL_ERR_MEAS_RANGE";
    case RKCTL_ERR_GATE: return "RKCTL_ERR_GATE";
    case RKCTL_ERR_MU: return "RKCTL_ERR_MU";
    case RKCTL_ERR_DELTA: return "RKCTL_ERR_DELTA";
    case RKCTL_ERR_HOLD_TOL: return "RKCTL_ERR_HOLD_TOL";
    case RKCTL_ERR_LAM: return "RKCTL_ERR_LAM";
    case RKCTL_ERR_Y_SCALE: return "RKCTL_ERR_Y_SCALE";
    case RKCTL_ERR_DU_MAX: return "RKCTL_ERR_DU_MAX";
    case RKCTL_ERR_FDI: return "RKCTL_ERR_FDI";
    default: return "unknown";
  }
}

/*
 * rkctl controller FMU: the static-memory controller library
 * (embedded/rkctl_ctrl.c around the generated fused step <model>_ctrl_*,
 * compiled in fmu_ctrl_lib.c) behind the FMI 2.0 co-simulation interface of
 * fmu_common.c. One controller sample per fmi2DoStep of exactly Ts:
 *
 *   at t_n: outputs u[n], x_hat[n], theta_hat[n], flags, sensor[] = step(state, m[n], r[n+1..n+K])
 *           computed on the first fmi2Get* after the inputs changed (direct
 *           feedthrough m, r -> u, as a sampled controller at t_n), on a copy
 *           of the state;
 *   fmi2DoStep(t_n, Ts): commits that step (the state moves to sample n+1).
 *
 * This is the order of rkctl.runner.run_closed_loop and embedded/test/closed_loop.c.
 * Parameters: P0, x0, theta0, u_init are fixed (they set the initial state);
 * the others are tunable and take effect at the next sample, checked by
 * <model>_ctrl_init exactly as at initialisation.
 */
#include <string.h>

#include "fmu_common.h"
#include "rkctl_ctrl.h"

typedef RKCTL_PREFIX(ctrl) ctrl_t;
typedef RKCTL_PREFIX(ctrl_params) params_t;

typedef struct {
  ctrl_t ctrl; /* committed state after sample n-1 */
  ctrl_t tent; /* ctrl after the step with the current inputs (not yet committed) */
} ctrl_state;

size_t fmu_model_size(void) { return sizeof(ctrl_state); }

static const char *explain(int err) {
  switch (err) {
    case RKCTL_ERR_Q: return "Q must be finite, symmetric and positive definite";
    case RKCTL_ERR_R: return "every R must be finite and > 0";
    case RKCTL_ERR_P0: return "P0 must be finite, symmetric and positive definite";
    case RKCTL_ERR_X0: return "x0 must be finite";
    case RKCTL_ERR_THETA_BOUNDS: return "theta_lo must be <= theta_hi (and not NaN)";
    case RKCTL_ERR_THETA0: return "theta0 must be finite and within [theta_lo, theta_hi]";
    case RKCTL_ERR_U_BOUNDS: return "u_lo and u_hi must be finite with u_lo <= u_hi";
    case RKCTL_ERR_U_INIT: return "u_init must be finite and within [u_lo, u_hi]";
    case RKCTL_ERR_MEAS_RANGE: return "meas_lo must be <= meas_hi (and not NaN)";
    case RKCTL_ERR_GATE: return "gate_sigma must be 0 (no gate) or finite and > 0";
    case RKCTL_ERR_MU: return "mu must be in (0, 1]";
    case RKCTL_ERR_DELTA: return "delta must be finite and >= 0";
    case RKCTL_ERR_HOLD_TOL: return "hold_tol must be finite and >= 0";
    case RKCTL_ERR_LAM: return "every lam must be finite and > 0";
    case RKCTL_ERR_Y_SCALE: return "every y_scale must be finite and > 0";
    case RKCTL_ERR_DU_MAX: return "every du_max must be > 0 (inf: no limit)";
    case RKCTL_ERR_FDI: return "fdi_k must be finite and >= 0, fdi_h > 0 (inf: no CUSUM), fdi_flat a whole number >= 0, "
                               "fdi_dropout, fdi_bias_samples and fdi_recover whole numbers >= 1";
    default: return "internal error";
  }
}

static void take(casadi_real *dst, const fmu_instance *c, int vr0, int n) {
  int i;
  for (i = 0; i < n; ++i) dst[i] = c->r[vr0 + i];
}

/* The settings struct from the parameter variables (matrices column-major). */
static void load_params(const fmu_instance *c, params_t *p) {
  RKCTL_PREFIX(ctrl_default_params)(p); /* settings the FMU does not expose (du_max): the plant file's */
  take(p->Q, c, FMU_VR_Q, RKCTL_NX * RKCTL_NX);
  take(p->R, c, FMU_VR_R, RKCTL_NM);
  take(p->P0, c, FMU_VR_P0, RKCTL_NX * RKCTL_NX);
  take(p->x0, c, FMU_VR_X0, RKCTL_NX);
  take(p->theta0, c, FMU_VR_THETA0, RKCTL_NTHETA);
  take(p->u_init, c, FMU_VR_U_INIT, RKCTL_NU);
  take(p->meas_lo, c, FMU_VR_MEAS_LO, RKCTL_NM);
  take(p->meas_hi, c, FMU_VR_MEAS_HI, RKCTL_NM);
  take(&p->gate_sigma, c, FMU_VR_GATE_SIGMA, 1);
  take(&p->mu, c, FMU_VR_MU, 1);
  take(&p->delta, c, FMU_VR_DELTA, 1);
  take(&p->hold_tol, c, FMU_VR_HOLD_TOL, 1);
  take(p->theta_lo, c, FMU_VR_THETA_LO, RKCTL_NTHETA);
  take(p->theta_hi, c, FMU_VR_THETA_HI, RKCTL_NTHETA);
  take(p->lam, c, FMU_VR_LAM, RKCTL_NU);
  take(p->u_lo, c, FMU_VR_U_LO, RKCTL_NU);
  take(p->u_hi, c, FMU_VR_U_HI, RKCTL_NU);
  take(p->y_scale, c, FMU_VR_Y_SCALE, RKCTL_NY);
  take(p->fdi, c, FMU_VR_FDI, 6);
}

/* ctrl_init on `into` with the current parameters; logs what is wrong. */
static fmi2Status init_from_parameters(const fmu_instance *c, const char *fn, ctrl_t *into) {
  params_t p;
  int err;
  load_params(c, &p);
  err = RKCTL_PREFIX(ctrl_init)(into, &p);
  if (err == 0) return fmi2OK;
  fmu_log(c, fmi2Error, "%s: invalid controller settings: %s (%s)", fn, RKCTL_PREFIX(ctrl_error_name)(err), explain(err));
  return fmi2Error;
}

fmi2Status fmu_model_init(fmu_instance *c) {
  ctrl_state *s = (ctrl_state *)c->model;
  return init_from_parameters(c, "fmi2ExitInitializationMode", &s->ctrl);
}

fmi2Status fmu_model_compute(fmu_instance *c) {
  ctrl_state *s = (ctrl_state *)c->model;
  casadi_real u[RKCTL_NU];
  int i, flags;
  if (c->mode == FMU_MODE_INIT) {
    if (init_from_parameters(c, "fmi2GetReal", &s->tent) != fmi2OK) return fmi2Error;
  } else {
    s->tent = s->ctrl;
  }
  flags = FMU_CTRL_STEP(&s->tent, c->r + FMU_VR_MEAS, c->r + FMU_VR_REF, u);
  if (flags < 0) {
    fmu_log(c, fmi2Error, "controller step failed: %s", RKCTL_PREFIX(ctrl_error_name)(flags));
    return fmi2Error;
  }
  for (i = 0; i < RKCTL_NU; ++i) c->r[FMU_VR_U + i] = u[i];
  for (i = 0; i < RKCTL_NX; ++i) c->r[FMU_VR_X_HAT + i] = s->tent.x_hat[i];
  for (i = 0; i < RKCTL_NTHETA; ++i) c->r[FMU_VR_THETA_HAT + i] = s->tent.theta[i];
  c->i[FMU_VR_FLAGS] = flags;
  for (i = 0; i < RKCTL_NM; ++i) c->i[FMU_VR_SENSOR + i] = (fmi2Integer)s->tent.last.sensor[i];
  if (flags & RKCTL_FLAG_FALLBACK) {
    fmu_log(c, fmi2Warning, "t = %.17g s: non-finite command replaced by the previous one (flags %d)", fmu_time(c), flags);
  }
  return fmi2OK;
}

fmi2Status fmu_model_step(fmu_instance *c, unsigned long k) {
  ctrl_state *s = (ctrl_state *)c->model;
  (void)k; /* always 1: FMU_MAX_SAMPLES_PER_STEP */
  s->ctrl = s->tent;
  return fmi2OK;
}

fmi2Status fmu_model_tune(fmu_instance *c) {
  ctrl_state *s = (ctrl_state *)c->model;
  ctrl_t check = s->ctrl; /* ctrl_init resets the state: run it on a copy, keep only the settings */
  if (init_from_parameters(c, "fmi2SetReal", &check) != fmi2OK) return fmi2Error;
  memcpy(s->ctrl.p, check.p, sizeof s->ctrl.p);
  return fmi2OK;
}

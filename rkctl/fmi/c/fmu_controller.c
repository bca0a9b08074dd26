/*
 * rkctl controller FMU: the static-memory controller library
 * (embedded/rkctl_ctrl.c around the generated fused step <model>_ctrl_*,
 * compiled in fmu_ctrl_lib.c) behind the FMI 2.0 or 3.0 co-simulation interface of
 * fmu_common.c. One controller sample per DoStep of exactly Ts:
 *
 *   at t_n: outputs u[n], x_hat[n], theta_hat[n], flags, sensor[] = step(state, m[n], r[n+1..n+K])
 *           computed on the first get after the inputs changed (direct
 *           feedthrough m, r -> u, as a sampled controller at t_n), on a copy
 *           of the state;
 *   DoStep(t_n, Ts): commits that step (the state moves to sample n+1).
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

/* The settings struct from the parameter variables: parameter k is entry FMU_PARAM_ENTRIES[k] of the struct
 * in its flat order (generated from the settings rows, rkctl.settings.table). */
static void load_params(const fmu_instance *c, params_t *p) {
  static const int entry[FMU_N_PARAMS] = FMU_PARAM_ENTRIES;
  int k;
  RKCTL_PREFIX(ctrl_default_params)(p); /* fields the FMU does not expose: the plant file's */
  for (k = 0; k < FMU_N_PARAMS; ++k) {
    casadi_real *e = RKCTL_PREFIX(ctrl_params_entry)(p, entry[k]);
    if (e) *e = c->r[FMU_VR_PARAMS + k];
  }
}

/* ctrl_init on `into` with the current parameters; logs what is wrong. */
static fmu_status init_from_parameters(const fmu_instance *c, const char *fn, ctrl_t *into) {
  params_t p;
  int err;
  load_params(c, &p);
  err = RKCTL_PREFIX(ctrl_init)(into, &p);
  if (err == 0) return FMU_OK;
  {
    const char *why = RKCTL_PREFIX(ctrl_param_error_text)(err);
    fmu_log(c, FMU_ERROR, "%s: invalid controller settings: %s (%s)", fn, RKCTL_PREFIX(ctrl_error_name)(err), why ? why : "internal error");
  }
  return FMU_ERROR;
}

fmu_status fmu_model_init(fmu_instance *c) {
  ctrl_state *s = (ctrl_state *)c->model;
  return init_from_parameters(c, FMU_API("ExitInitializationMode"), &s->ctrl);
}

fmu_status fmu_model_compute(fmu_instance *c) {
  ctrl_state *s = (ctrl_state *)c->model;
  casadi_real u[RKCTL_NU];
  int i, flags;
  if (c->mode == FMU_MODE_INIT) {
    if (init_from_parameters(c, FMU_GET_REAL, &s->tent) != FMU_OK) return FMU_ERROR;
  } else {
    s->tent = s->ctrl;
  }
  flags = FMU_CTRL_STEP(&s->tent, c->r + FMU_VR_MEAS, c->r + FMU_VR_REF, u);
  if (flags < 0) {
    fmu_log(c, FMU_ERROR, "controller step failed: %s", RKCTL_PREFIX(ctrl_error_name)(flags));
    return FMU_ERROR;
  }
  for (i = 0; i < RKCTL_NU; ++i) c->r[FMU_VR_U + i] = u[i];
  for (i = 0; i < RKCTL_NX; ++i) c->r[FMU_VR_X_HAT + i] = s->tent.x_hat[i];
  for (i = 0; i < RKCTL_NTHETA; ++i) c->r[FMU_VR_THETA_HAT + i] = s->tent.theta[i];
  c->i[FMU_VR_FLAGS] = flags;
  for (i = 0; i < RKCTL_NM; ++i) c->i[FMU_VR_SENSOR + i] = (fmu_int)s->tent.last.sensor[i];
  if (flags & RKCTL_FLAG_FALLBACK) {
    fmu_log(c, FMU_WARNING, "t = %.17g s: non-finite command replaced by the previous one (flags %d)", fmu_time(c), flags);
  }
  return FMU_OK;
}

fmu_status fmu_model_step(fmu_instance *c, unsigned long k) {
  ctrl_state *s = (ctrl_state *)c->model;
  (void)k; /* always 1: FMU_MAX_SAMPLES_PER_STEP */
  s->ctrl = s->tent;
  return FMU_OK;
}

fmu_status fmu_model_tune(fmu_instance *c) {
  ctrl_state *s = (ctrl_state *)c->model;
  ctrl_t check = s->ctrl; /* ctrl_init resets the state: run it on a copy, keep only the settings */
  if (init_from_parameters(c, FMU_SET_REAL, &check) != FMU_OK) return FMU_ERROR;
  memcpy(s->ctrl.p, check.p, sizeof s->ctrl.p);
  return FMU_OK;
}

/*
 * rkctl plant FMU: the model's true plant (<model>_plant.c: exact ODE, RK4
 * sub-steps inside each sample, states clipped to their bounds) behind the FMI
 * 2.0 or 3.0 co-simulation interface (fmu_common.c). The same order of operations as
 * rkctl.simulator.PlantSimulator:
 *
 *   outputs at t_n:  y, m = <model>_plant_output(x[n], u held over the last sample)
 *   step:            u = clip(u input, [u_lo, u_hi]); per sample x = <model>_plant_step(x, u, p)
 *
 * so the outputs never depend on the input set at the same communication point
 * (no direct feedthrough). At the start, "the last sample's input" is the input
 * when initialization ends. fmu_config.h gives the sizes, symbols, bounds and
 * the value references FMU_VR_U, _Y, _M, _X (states, locals), _P (parameters,
 * tunable) and _X0 (initial state, fixed).
 */
#include <math.h>
#include <string.h>

#include "fmu_common.h"
#include PLANT_HEADER

typedef struct {
  double x[PLANT_NX]; /* true state at the current time */
  double u[PLANT_NU]; /* input held over the last sample (clipped) */
} plant_state;

static const double X_LO[PLANT_NX] = PLANT_X_LO, X_HI[PLANT_NX] = PLANT_X_HI;
static const double U_LO[PLANT_NU] = PLANT_U_LO, U_HI[PLANT_NU] = PLANT_U_HI;

size_t fmu_model_size(void) { return sizeof(plant_state); }

static int plant_output(const double *x, const double *u, double *y, double *m) {
  const casadi_real *arg[PLANT_OUTPUT_SZ_ARG];
  casadi_real *res[PLANT_OUTPUT_SZ_RES];
  casadi_int iw[PLANT_OUTPUT_SZ_IW + 1];
  casadi_real w[PLANT_OUTPUT_SZ_W + 1];
  arg[0] = x;
  arg[1] = u;
  res[0] = y;
  res[1] = m;
  return PLANT_OUTPUT(arg, res, iw, w, 0);
}

static int plant_step(const double *x, const double *u, const double *p, double *x_next) {
  const casadi_real *arg[PLANT_STEP_SZ_ARG];
  casadi_real *res[PLANT_STEP_SZ_RES];
  casadi_int iw[PLANT_STEP_SZ_IW + 1];
  casadi_real w[PLANT_STEP_SZ_W + 1];
  arg[0] = x;
  arg[1] = u;
  arg[2] = p;
  res[0] = x_next;
  res[1] = 0; /* the clip counts: not an FMU output */
  return PLANT_STEP(arg, res, iw, w, 0);
}

/* The first non-finite value among n variables from value reference vr0, or -1. */
static int first_nonfinite(const fmu_instance *c, int vr0, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    if (!isfinite(c->r[vr0 + i])) return vr0 + i;
  }
  return -1;
}

/* The actuator: u clipped to its bounds, as the simulator saturates commands. */
static fmu_status held_input(const fmu_instance *c, const char *fn, double *u) {
  int i, bad = first_nonfinite(c, FMU_VR_U, PLANT_NU);
  if (bad >= 0) {
    fmu_log(c, FMU_ERROR, "%s: input %s = %g is not finite", fn, fmu_real_name(bad), c->r[bad]);
    return FMU_ERROR;
  }
  for (i = 0; i < PLANT_NU; ++i) {
    double v = c->r[FMU_VR_U + i];
    u[i] = v < U_LO[i] ? U_LO[i] : v > U_HI[i] ? U_HI[i] : v;
  }
  return FMU_OK;
}

static fmu_status initial_state(const fmu_instance *c, const char *fn, double *x) {
  int i, bad = first_nonfinite(c, FMU_VR_X0, PLANT_NX);
  if (bad >= 0) {
    fmu_log(c, FMU_ERROR, "%s: initial state %s = %g is not finite", fn, fmu_real_name(bad), c->r[bad]);
    return FMU_ERROR;
  }
  for (i = 0; i < PLANT_NX; ++i) {
    x[i] = c->r[FMU_VR_X0 + i];
    if (!(X_LO[i] <= x[i] && x[i] <= X_HI[i])) {
      fmu_log(c, FMU_ERROR, "%s: initial state %s = %.17g lies outside its bounds [%g, %g]", fn,
              fmu_real_name(FMU_VR_X0 + i), x[i], X_LO[i], X_HI[i]);
      return FMU_ERROR;
    }
  }
  return FMU_OK;
}

static fmu_status check_parameters(const fmu_instance *c, const char *fn) {
  int bad = first_nonfinite(c, FMU_VR_P, PLANT_NP);
  if (bad < 0) return FMU_OK;
  fmu_log(c, FMU_ERROR, "%s: parameter %s = %g is not finite", fn, fmu_real_name(bad), c->r[bad]);
  return FMU_ERROR;
}

fmu_status fmu_model_init(fmu_instance *c) {
  plant_state *s = (plant_state *)c->model;
  double x[PLANT_NX], u[PLANT_NU];
  if (initial_state(c, FMU_API("ExitInitializationMode"), x) != FMU_OK) return FMU_ERROR;
  if (held_input(c, FMU_API("ExitInitializationMode"), u) != FMU_OK) return FMU_ERROR;
  if (check_parameters(c, FMU_API("ExitInitializationMode")) != FMU_OK) return FMU_ERROR;
  memcpy(s->x, x, sizeof x);
  memcpy(s->u, u, sizeof u);
  return FMU_OK;
}

fmu_status fmu_model_compute(fmu_instance *c) {
  const plant_state *s = (const plant_state *)c->model;
  double x[PLANT_NX], u[PLANT_NU];
  int i;
  if (c->mode == FMU_MODE_INIT) { /* from the start values being set */
    if (initial_state(c, FMU_GET_REAL, x) != FMU_OK) return FMU_ERROR;
    if (held_input(c, FMU_GET_REAL, u) != FMU_OK) return FMU_ERROR;
  } else {
    memcpy(x, s->x, sizeof x);
    memcpy(u, s->u, sizeof u);
  }
  if (plant_output(x, u, c->r + FMU_VR_Y, c->r + FMU_VR_M) != 0) {
    fmu_log(c, FMU_ERROR, FMU_GET_REAL ": the generated output function failed");
    return FMU_ERROR;
  }
  for (i = 0; i < PLANT_NX; ++i) c->r[FMU_VR_X + i] = x[i];
  return FMU_OK;
}

fmu_status fmu_model_step(fmu_instance *c, unsigned long k) {
  plant_state *s = (plant_state *)c->model;
  double x[PLANT_NX], xn[PLANT_NX], u[PLANT_NU];
  unsigned long j;
  int i;
  if (held_input(c, FMU_API("DoStep"), u) != FMU_OK) return FMU_ERROR;
  if (check_parameters(c, FMU_API("DoStep")) != FMU_OK) return FMU_ERROR;
  memcpy(x, s->x, sizeof x);
  for (j = 0; j < k; ++j) {
    if (plant_step(x, u, c->r + FMU_VR_P, xn) != 0) {
      fmu_log(c, FMU_ERROR, FMU_API("DoStep") ": the generated plant step failed");
      return FMU_ERROR;
    }
    for (i = 0; i < PLANT_NX; ++i) {
      if (!isfinite(xn[i])) {
        fmu_log(c, FMU_ERROR, FMU_API("DoStep") ": state %s became %g at t = %.17g s (parameters outside their physical range?); "
                "the step was not taken", fmu_real_name(FMU_VR_X + i), xn[i], fmu_time(c) + (double)(j + 1) * FMU_TS);
        return FMU_ERROR;
      }
    }
    memcpy(x, xn, sizeof x);
  }
  memcpy(s->x, x, sizeof x);
  memcpy(s->u, u, sizeof u);
  return FMU_OK;
}

fmu_status fmu_model_tune(fmu_instance *c) { return check_parameters(c, FMU_SET_REAL); }

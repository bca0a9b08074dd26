/*
 * Double-precision true plant for the closed-loop tests (see plant_sim.h).
 * Select the model with -DPLANT_HEADER='"tts_plant.h"' -DPLANT_STEP=tts_plant_step
 * -DPLANT_OUTPUT=tts_plant_output (the embedded Makefile does).
 */
#include PLANT_HEADER
#include "plant_sim.h"

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)

int plant_sim_step(const double *x, const double *u, const double *p, double *x_next) {
  const casadi_real *arg[CAT(PLANT_STEP, _SZ_ARG)];
  casadi_real *res[CAT(PLANT_STEP, _SZ_RES)];
  casadi_int iw[CAT(PLANT_STEP, _SZ_IW) + 1];
  casadi_real w[CAT(PLANT_STEP, _SZ_W) + 1];
  arg[0] = x;
  arg[1] = u;
  arg[2] = p;
  res[0] = x_next;
  res[1] = 0; /* the clip counts: not needed here */
  return PLANT_STEP(arg, res, iw, w, 0);
}

int plant_sim_output(const double *x, const double *u, double *y, double *m) {
  const casadi_real *arg[CAT(PLANT_OUTPUT, _SZ_ARG)];
  casadi_real *res[CAT(PLANT_OUTPUT, _SZ_RES)];
  casadi_int iw[CAT(PLANT_OUTPUT, _SZ_IW) + 1];
  casadi_real w[CAT(PLANT_OUTPUT, _SZ_W) + 1];
  arg[0] = x;
  arg[1] = u;
  res[0] = y;
  res[1] = m;
  return PLANT_OUTPUT(arg, res, iw, w, 0);
}

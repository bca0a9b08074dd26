/*
 * rkctl controller library: state, settings checks and diagnostics around the
 * generated fused step (see rkctl_ctrl.h). Hand-written; C99; static memory;
 * nothing from libc but <math.h>. The settings (struct, defaults, checks, packing) are generated
 * from the rows of rkctl.settings.table into <model>_ctrl.h / .c. Builds warning-free with
 *   -std=c99 -Wall -Wextra -Werror -pedantic -Wconversion
 * for casadi_real = double and float, and with 0 undeviated Required violations of MISRA C:2012
 * (`make misra`; the deviations, all of Advisory rules here, are in docs/misra.md).
 */
#include <stddef.h> /* NULL */

#include "rkctl_ctrl.h"

#define CTRL RKCTL_PREFIX(ctrl)
#define PARAMS RKCTL_PREFIX(ctrl_params)

/* "RKCT": set by a successful init. */
#define READY 0x524b4354UL

#define ZERO ((casadi_real)0)
#define ONE ((casadi_real)1)

typedef int (*fused_fn)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

static void copy(casadi_real *dst, const casadi_real *src, int n) {
  int i;
  for (i = 0; i < n; ++i) {
    dst[i] = src[i];
  }
}

/* 0.5 (A + A'), as the Python runtime stores a covariance. */
static void symmetrize(casadi_real *out, const casadi_real *a) {
  int i;
  int j;
  for (i = 0; i < RKCTL_NX; ++i) {
    for (j = 0; j < RKCTL_NX; ++j) {
      out[(j * RKCTL_NX) + i] = (casadi_real)0.5 * (a[(j * RKCTL_NX) + i] + a[(i * RKCTL_NX) + j]);
    }
  }
}

/* Every channel used and healthy, no FDI history, no diagnostics. */
static void reset_state(CTRL *ctrl) {
  int i;
  for (i = 0; i < RKCTL_NM; ++i) {
    ctrl->mask[i] = ONE;
    ctrl->last.meas[i] = (unsigned char)RKCTL_MEAS_OK;
    ctrl->last.sensor[i] = (unsigned char)RKCTL_SENSOR_HEALTHY;
  }
  for (i = 0; i < RKCTL_FDI_MEM; ++i) {
    ctrl->fdi[i] = ZERO;
  }
  for (i = 0; i < RKCTL_NU; ++i) {
    ctrl->last.ustar[i] = ZERO;
    ctrl->last.du[i] = ZERO;
  }
  for (i = 0; i < RKCTL_NTHETA; ++i) {
    ctrl->last.held[i] = 0u;
  }
  ctrl->last.flags = 0u;
  ctrl->samples = 0UL;
}

int RKCTL_PREFIX(ctrl_init)(CTRL *ctrl, const PARAMS *params) {
  int err = RKCTL_ERR_NULL;
  if ((ctrl != NULL) && (params != NULL)) {
    ctrl->ready = 0UL;
    err = RKCTL_PREFIX(ctrl_check_params)(params); /* generated from the settings rows */
    if (err == 0) {
      RKCTL_PREFIX(ctrl_pack_params)(params, ctrl->p); /* incl. the working precision's epsilon for the sensor FDI */
      copy(ctrl->x_hat, params->x0, RKCTL_NX);
      symmetrize(ctrl->P, params->P0);
      copy(ctrl->theta, params->theta0, RKCTL_NTHETA);
      copy(ctrl->u_prev, params->u_init, RKCTL_NU);
      reset_state(ctrl);
      ctrl->ready = READY;
    }
  }
  return err;
}

/* Per-channel verdict from the step's (finite, in_range, in_gate) flags, the application's mask and the
 * sensor FDI's use of the channel, in the order of rkctl.algebra.decode.measurement_reasons. */
unsigned char RKCTL_PREFIX(ctrl_meas_reason)(const casadi_real *flag3, casadi_real mask, int fdi_used) {
  unsigned char r = (unsigned char)RKCTL_MEAS_OK;
  if (!((flag3[0] != ZERO) && (mask != ZERO))) {
    r = (unsigned char)RKCTL_MEAS_MISSING;
  } else if (fdi_used == 0) {
    r = (unsigned char)RKCTL_MEAS_FDI;
  } else if (flag3[1] == ZERO) {
    r = (unsigned char)RKCTL_MEAS_RANGE;
  } else if (flag3[2] == ZERO) {
    r = (unsigned char)RKCTL_MEAS_GATE;
  } else {
    /* used: RKCTL_MEAS_OK */
  }
  return r;
}

/* A command at (or beyond) one of its bounds (rkctl.algebra.decode.saturated). */
int RKCTL_PREFIX(ctrl_saturated)(casadi_real u, casadi_real lo, casadi_real hi) {
  return ((u <= lo) || (u >= hi)) ? 1 : 0;
}

/* The state code of channel memory `m` (codes are small integers stored as reals). */
unsigned char RKCTL_PREFIX(ctrl_sensor_state)(const casadi_real *m) {
  casadi_real st = m[RKCTL_FDI_STATE];
  unsigned char state = (unsigned char)RKCTL_SENSOR_DROPOUT;
  if (st < (casadi_real)0.5) {
    state = (unsigned char)RKCTL_SENSOR_HEALTHY;
  } else if (st < (casadi_real)1.5) {
    state = (unsigned char)RKCTL_SENSOR_BIAS;
  } else if (st < (casadi_real)2.5) {
    state = (unsigned char)RKCTL_SENSOR_STUCK;
  } else {
    /* RKCTL_SENSOR_DROPOUT */
  }
  return state;
}

/* The FDI let the EKF update use the channel: healthy, or biased with its offset
 * estimated over bias_samples samples (rkctl.estimation.fdi.channel_health). */
int RKCTL_PREFIX(ctrl_sensor_used)(const casadi_real *m, unsigned char state, casadi_real bias_samples) {
  return (((state == (unsigned char)RKCTL_SENSOR_HEALTHY)
           || ((state == (unsigned char)RKCTL_SENSOR_BIAS) && (m[RKCTL_FDI_COUNT] >= bias_samples)))
          && !(m[RKCTL_FDI_GATED] > 0.5)) ? 1 : 0; /* a reading gated as an outlier is not used */
}

/* The step's arguments and results: the controller's own arrays. */
static void bind(CTRL *c, const casadi_real *m, const casadi_real *r_next) {
  c->arg[0] = c->x_hat;
  c->arg[1] = c->P;
  c->arg[2] = c->theta;
  c->arg[3] = c->u_prev;
  c->arg[4] = m;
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
}

/* The step's results become the state; the flags and per-channel diagnostics of the step. */
static unsigned accept(CTRL *c, int first, casadi_real *u_out) {
  const casadi_real *p = c->p;
  unsigned flags = 0u;
  int i;
  copy(c->x_hat, c->out_x, RKCTL_NX);
  copy(c->P, c->out_P, RKCTL_NX * RKCTL_NX);
  copy(c->theta, c->out_theta, RKCTL_NTHETA);
  copy(c->u_prev, c->out_u, RKCTL_NU);
  copy(u_out, c->out_u, RKCTL_NU);
  copy(c->fdi, c->out_fdi, RKCTL_FDI_MEM);
  if (c->out_status[RKCTL_S_ALL_FINITE] == ZERO) {
    flags |= RKCTL_FLAG_FALLBACK;
  }
  if (c->out_status[RKCTL_S_ILL_CONDITIONED] != ZERO) {
    flags |= RKCTL_FLAG_ILL_CONDITIONED;
  }
  for (i = 0; i < RKCTL_NU; ++i) {
    if (RKCTL_PREFIX(ctrl_saturated)(c->out_u[i], p[RKCTL_P_U_LO + i], p[RKCTL_P_U_HI + i]) != 0) {
      flags |= RKCTL_FLAG_SATURATED;
    }
  }
  for (i = 0; i < RKCTL_NM; ++i) {
    const casadi_real *mem = &c->fdi[RKCTL_FDI_STRIDE * i];
    unsigned char st = RKCTL_PREFIX(ctrl_sensor_state)(mem);
    int used = RKCTL_PREFIX(ctrl_sensor_used)(mem, st, p[RKCTL_P_FDI + 4]); /* fdi_bias_samples */
    c->last.sensor[i] = st;
    if (st != (unsigned char)RKCTL_SENSOR_HEALTHY) {
      flags |= RKCTL_FLAG_SENSOR_FAULT;
    }
    /* the first sample sets x_hat[0] from m[0]: no EKF update, nothing rejected */
    if (first != 0) {
      c->last.meas[i] = (unsigned char)RKCTL_MEAS_OK;
    } else {
      c->last.meas[i] = RKCTL_PREFIX(ctrl_meas_reason)(&c->out_status[RKCTL_S_MEAS + (3 * i)], c->mask[i], used);
    }
    if (c->last.meas[i] != (unsigned char)RKCTL_MEAS_OK) {
      flags |= RKCTL_FLAG_MEAS_REJECTED;
    }
  }
  for (i = 0; i < RKCTL_NTHETA; ++i) {
    c->last.held[i] = (c->out_status[RKCTL_S_HELD + i] != ZERO) ? 1u : 0u;
    if (c->last.held[i] != 0u) {
      flags |= RKCTL_FLAG_THETA_HELD;
    }
    if ((c->theta[i] <= p[RKCTL_P_THETA_LO + i]) || (c->theta[i] >= p[RKCTL_P_THETA_HI + i])) {
      flags |= RKCTL_FLAG_THETA_AT_BOUND;
    }
  }
  return flags;
}

static int step(CTRL *c, fused_fn fn, const casadi_real *m, const casadi_real *r_next, casadi_real *u_out) {
  int ret;
  if ((c == NULL) || (u_out == NULL)) {
    ret = RKCTL_ERR_NULL;
  } else if (c->ready != READY) {
    ret = RKCTL_ERR_NOT_INIT;
  } else if ((m == NULL) || (r_next == NULL)) {
    copy(u_out, c->u_prev, RKCTL_NU); /* hold the last command: it is within bounds */
    ret = RKCTL_ERR_NULL;
  } else {
    int first = 0;
    if (c->samples == 0UL) {
      first = 1;
    }
    c->first = (first != 0) ? ONE : ZERO;
    bind(c, m, r_next);
    if (fn(c->arg, c->res, c->iw, c->w, 0) != 0) {
      copy(u_out, c->u_prev, RKCTL_NU); /* within bounds: it was applied */
      ret = RKCTL_ERR_STEP;
    } else {
      unsigned flags = accept(c, first, u_out);
      c->last.flags = flags;
      c->samples += 1UL;
      ret = (int)flags;
    }
  }
  return ret;
}

#if RKCTL_HAS_NARMA_L2
int RKCTL_PREFIX(narma_l2_step)(CTRL *ctrl, const casadi_real *m, const casadi_real *r_next, casadi_real *u_out) {
  return step(ctrl, RKCTL_NARMA_L2_FN, m, r_next, u_out);
}
#endif

#if RKCTL_HAS_GPC
int RKCTL_PREFIX(gpc_step)(CTRL *ctrl, const casadi_real *m, const casadi_real *r_next, casadi_real *u_out) {
  return step(ctrl, RKCTL_GPC_FN, m, r_next, u_out);
}
#endif

const char *RKCTL_PREFIX(ctrl_error_name)(int code) {
  const char *name = RKCTL_PREFIX(ctrl_param_error_name)(code); /* a setting's (generated) */
  switch (code) {
    case 0:
      name = "ok";
      break;
    case RKCTL_ERR_NULL:
      name = "RKCTL_ERR_NULL";
      break;
    case RKCTL_ERR_NOT_INIT:
      name = "RKCTL_ERR_NOT_INIT";
      break;
    case RKCTL_ERR_STEP:
      name = "RKCTL_ERR_STEP";
      break;
    default:
      /* a setting's, or none */
      break;
  }
  return (name != NULL) ? name : "unknown";
}

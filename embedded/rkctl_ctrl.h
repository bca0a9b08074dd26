/*
 * rkctl controller library: the whole sample-time step of RK-NARMA-L2 / RK-GPC
 * (EKF + parameter estimator + controller + Gauss-Newton correction + safety)
 * for one generated plant model, in C99 with static memory.
 *
 * Hand-written, generic in the plant's sizes. The algebra itself is the
 * generated fused step <model>_ctrl_narma_l2 / <model>_ctrl_gpc in
 * generated/<model>/<model>_ctrl.c, traced from the same Python source as the
 * rkctl runtime (codegen/fused_trace.py), so both compute the same bits.
 * This library owns the state, checks the settings, and reports diagnostics.
 *
 * Select the model when compiling (one model per translation unit):
 *
 *   cc -std=c99 -I generated/tts -I embedded -DRKCTL_MODEL_HEADER='"tts_ctrl.h"' \
 *      app.c embedded/rkctl_ctrl.c generated/tts/tts_ctrl.c -lm
 *
 * Every type and function below gets the model's prefix (tts_ctrl, tts_ctrl_init,
 * tts_narma_l2_step, ...). Units are the plant's (see the generated header and
 * manifest.json); for the three-tank system: levels [m], pump flows [m^3/s].
 *
 * Use (per sample n, at t_n = n Ts: y[n] is measured before u[n] is applied):
 *
 *   static tts_ctrl ctrl;                 // all memory, no malloc
 *   tts_ctrl_params p;
 *   tts_ctrl_default_params(&p);          // the plant's declared tuning
 *   p.R[0] = 0.03 * 0.03;                 // ... adjust
 *   if (tts_ctrl_init(&ctrl, &p) != 0) { ... }   // < 0: a setting is invalid
 *   for (;;) {
 *     int flags = tts_narma_l2_step(&ctrl, y_meas, r_next, u);   // r_next = r[n+1..n+K]
 *     apply(u);                           // always finite and within [u_lo, u_hi]
 *   }
 *
 * Nothing from libc is used but <math.h> (isfinite, INFINITY).
 */
#ifndef RKCTL_MODEL_HEADER
#error "define RKCTL_MODEL_HEADER, e.g. -DRKCTL_MODEL_HEADER='\"tts_ctrl.h\"' (the generated <model>_ctrl.h)"
#endif
#include RKCTL_MODEL_HEADER

#ifndef RKCTL_PREFIX
#error "RKCTL_MODEL_HEADER is not a generated <model>_ctrl.h (or another model was bound first)"
#endif

#ifndef RKCTL_FDI_MEM
#error "the generated <model>_ctrl.h predates the sensor FDI (no RKCTL_FDI_MEM): regenerate the model"
#endif

#ifndef RKCTL_CTRL_H
#define RKCTL_CTRL_H

/* ---- model-independent constants ------------------------------------------------ */

/* Step result flags (a step returns their OR, >= 0). */
#define RKCTL_FLAG_FALLBACK 1u       /* a non-finite command was replaced by the previous one */
#define RKCTL_FLAG_ILL_CONDITIONED 2u /* NARMA-L2's G was near singular: regularised solve */
#define RKCTL_FLAG_SATURATED 4u      /* some input is at a bound */
#define RKCTL_FLAG_MEAS_REJECTED 8u  /* some measurement channel was not used (see diag.meas) */
#define RKCTL_FLAG_THETA_HELD 16u    /* some parameter was unobservable and held */
#define RKCTL_FLAG_THETA_AT_BOUND 32u /* some parameter estimate is at a bound */
#define RKCTL_FLAG_SENSOR_FAULT 64u  /* the sensor FDI holds some channel not healthy (see diag.sensor) */

/* Per measurement channel, why it was (not) used in the EKF update. */
#define RKCTL_MEAS_OK 0u      /* used */
#define RKCTL_MEAS_MISSING 1u /* NaN/inf (dropout) or masked out */
#define RKCTL_MEAS_RANGE 2u   /* outside [meas_lo, meas_hi] */
#define RKCTL_MEAS_GATE 3u    /* innovation beyond gate_sigma standard deviations */

/* Per measurement channel, the sensor FDI's state (diag.sensor; rkctl.algebra.fdi.STATES).
 * A stuck or dropped-out channel, and a biased one while its offset is being
 * estimated, is excluded from the EKF update (diag.meas = RKCTL_MEAS_MISSING);
 * a biased one is used again, corrected by the estimated offset, after
 * fdi[4] (bias_samples) samples. */
#define RKCTL_SENSOR_HEALTHY 0u /* used as measured */
#define RKCTL_SENSOR_BIAS 1u    /* CUSUM alarm on a changing reading: offset estimated, then corrected */
#define RKCTL_SENSOR_STUCK 2u   /* fdi[2] (flat) bit-equal readings in a row: excluded until it recovers */
#define RKCTL_SENSOR_DROPOUT 3u /* fdi[3] (dropout) missing values in a row: excluded until it recovers */

/* Errors (negative return values). */
#define RKCTL_ERR_NULL (-1)         /* a pointer argument is NULL */
#define RKCTL_ERR_NOT_INIT (-2)     /* step before a successful init */
#define RKCTL_ERR_STEP (-3)         /* the generated step failed (never expected) */
#define RKCTL_ERR_Q (-10)           /* Q: not finite, symmetric and positive definite */
#define RKCTL_ERR_R (-11)           /* R: a variance is not finite and > 0 */
#define RKCTL_ERR_P0 (-12)          /* P0: not finite, symmetric and positive definite */
#define RKCTL_ERR_X0 (-13)          /* x0: not finite */
#define RKCTL_ERR_THETA_BOUNDS (-14) /* theta_lo > theta_hi or NaN */
#define RKCTL_ERR_THETA0 (-15)      /* theta0: not finite or outside [theta_lo, theta_hi] */
#define RKCTL_ERR_U_BOUNDS (-16)    /* u_lo > u_hi or not finite */
#define RKCTL_ERR_U_INIT (-17)      /* u_init: not finite or outside [u_lo, u_hi] */
#define RKCTL_ERR_MEAS_RANGE (-18)  /* meas_lo > meas_hi or NaN */
#define RKCTL_ERR_GATE (-19)        /* gate_sigma: not 0 (off) or finite and > 0 */
#define RKCTL_ERR_MU (-20)          /* mu: not in (0, 1] */
#define RKCTL_ERR_DELTA (-21)       /* delta: not finite and >= 0 */
#define RKCTL_ERR_HOLD_TOL (-22)    /* hold_tol: not finite and >= 0 */
#define RKCTL_ERR_LAM (-23)         /* lam: a penalty is not finite and > 0 */
#define RKCTL_ERR_Y_SCALE (-24)     /* y_scale: a scale is not finite and > 0 */
#define RKCTL_ERR_DU_MAX (-25)      /* du_max: a rate limit is NaN or not > 0 */
#define RKCTL_ERR_FDI (-26)         /* fdi: k not finite >= 0, h not > 0, or a sample count not a whole number in range */

#define RKCTL_CAT_(a, b) a##b
#define RKCTL_CAT(a, b) RKCTL_CAT_(a, b)

/* ---- the model's types ------------------------------------------------------------ */

/* Settings, in the plant's units. Matrices are dense, column-major (symmetric here). */
typedef struct {
  casadi_real Q[RKCTL_NX * RKCTL_NX];  /* EKF process noise covariance [state unit^2] */
  casadi_real R[RKCTL_NM];             /* EKF measurement noise variances [meas. unit^2] */
  casadi_real P0[RKCTL_NX * RKCTL_NX]; /* initial EKF covariance [state unit^2] */
  casadi_real x0[RKCTL_NX];            /* initial estimate where y[0] gives none [state units] */
  casadi_real theta0[RKCTL_NTHETA];    /* initial parameter estimate */
  casadi_real u_init[RKCTL_NU];        /* u[-1], the command before the first step [input units] */
  casadi_real meas_lo[RKCTL_NM];       /* plausible measurement range: values outside */
  casadi_real meas_hi[RKCTL_NM];       /*   are rejected [meas. units] */
  casadi_real gate_sigma;              /* innovation gate [standard deviations]; 0 = off */
  casadi_real mu;                      /* estimator step size, (0, 1] */
  casadi_real delta;                   /* estimator regularisation, >= 0 */
  casadi_real hold_tol;                /* hold a parameter while (J0'J0)_jj < hold_tol */
  casadi_real theta_lo[RKCTL_NTHETA];  /* parameter estimate bounds */
  casadi_real theta_hi[RKCTL_NTHETA];
  casadi_real lam[RKCTL_NU];           /* move penalties lambda_r > 0 (eq. 37) */
  casadi_real u_lo[RKCTL_NU];          /* actuator limits: every command is clipped */
  casadi_real u_hi[RKCTL_NU];
  casadi_real y_scale[RKCTL_NY];       /* output scales of eq. (37): weights 1/y_scale^2, > 0 [output units] */
  casadi_real du_max[RKCTL_NU];        /* rate limits |u[n] - u[n-1]| > 0, INFINITY = none [input units] */
  /* sensor fault detection/isolation/accommodation (rkctl.algebra.fdi), per channel on the
   * normalised prior innovation e = (y - h(x-)) / sqrt(H P- H' + R):
   *   fdi[0] k            CUSUM reference value, finite >= 0 [innovation standard deviations]
   *   fdi[1] h            CUSUM alarm threshold, > 0; INFINITY = no CUSUM [innovation standard deviations]
   *   fdi[2] flat         bit-equal readings in a row that mark a channel stuck, whole >= 0; 0 = off [samples]
   *   fdi[3] dropout      missing values in a row that mark a dropout, whole >= 1 [samples]
   *   fdi[4] bias_samples samples over which an offset is estimated before it is corrected, whole >= 1 [samples]
   *   fdi[5] recover      good samples in a row that clear a stuck or dropped-out channel, whole >= 1 [samples]
   * (whole numbers up to 1e9) */
  casadi_real fdi[6];
} RKCTL_PREFIX(ctrl_params);

/* Diagnostics of the last step. */
typedef struct {
  casadi_real ustar[RKCTL_NU];          /* start of the correction: NARMA-L2 u* or u[n-1] (GPC) */
  casadi_real du[RKCTL_NU];             /* total Gauss-Newton correction */
  unsigned char meas[RKCTL_NM];         /* RKCTL_MEAS_* per channel */
  unsigned char sensor[RKCTL_NM];       /* RKCTL_SENSOR_* per channel (the FDI's state after the step) */
  unsigned char held[RKCTL_NTHETA];     /* 1: parameter held (unobservable) */
  unsigned flags;                       /* RKCTL_FLAG_* */
} RKCTL_PREFIX(ctrl_diag);

/* The controller: state, settings and work memory. Allocate it statically. */
typedef struct {
  /* state, read-only for the application */
  casadi_real x_hat[RKCTL_NX];          /* state estimate x_hat[n] [state units] */
  casadi_real P[RKCTL_NX * RKCTL_NX];   /* its covariance */
  casadi_real theta[RKCTL_NTHETA];      /* parameter estimate */
  casadi_real u_prev[RKCTL_NU];         /* last command u[n-1] [input units] */
  /* sensor FDI memory after the last step: RKCTL_FDI_STRIDE entries per channel
   * (RKCTL_FDI_STATE, RKCTL_FDI_COUNT, ... offsets; zeros = healthy, no history) */
  casadi_real fdi[RKCTL_FDI_MEM];
  unsigned long samples;                /* steps taken since init */
  RKCTL_PREFIX(ctrl_diag) last;         /* diagnostics of the last step */
  /* 1 to use a measurement channel (default), 0 to skip it; the application may set it */
  casadi_real mask[RKCTL_NM];
  /* private */
  unsigned long ready;
  casadi_real p[RKCTL_NP];              /* settings vector of the generated step */
  casadi_real first;
  casadi_real out_x[RKCTL_NX], out_P[RKCTL_NX * RKCTL_NX], out_theta[RKCTL_NTHETA];
  casadi_real out_u[RKCTL_NU], out_status[RKCTL_NSTATUS], out_fdi[RKCTL_FDI_MEM];
  const casadi_real *arg[RKCTL_SZ_ARG];
  casadi_real *res[RKCTL_SZ_RES];
  casadi_int iw[RKCTL_SZ_IW + 1];
  casadi_real w[RKCTL_SZ_W + 1];
} RKCTL_PREFIX(ctrl);

/* ---- functions -------------------------------------------------------------------- */

/* The plant's declared tuning (generated defaults). Settings the plant does not
 * declare are NaN and must be set before init. */
void RKCTL_PREFIX(ctrl_default_params)(RKCTL_PREFIX(ctrl_params) *params);

/* Check the settings and reset the state: x_hat = x0, P = P0, theta = theta0,
 * u_prev = u_init, all channels used and healthy (FDI memory zero). Returns 0, or RKCTL_ERR_* naming the first
 * invalid setting (the controller is then not ready). */
int RKCTL_PREFIX(ctrl_init)(RKCTL_PREFIX(ctrl) *ctrl, const RKCTL_PREFIX(ctrl_params) *params);

#if RKCTL_HAS_NARMA_L2
/* One RK-NARMA-L2 sample step.
 *   y_meas [RKCTL_NM]: measurements y[n]; NaN/inf marks a missing value (the
 *                      channel is skipped, the filter keeps predicting)
 *   r_next [RKCTL_K * RKCTL_NY]: reference r[n+1..n+K], k-major
 *   u_out  [RKCTL_NU]: command u[n], finite and within [u_lo, u_hi]
 * Returns the RKCTL_FLAG_* of the step (>= 0), or RKCTL_ERR_* (< 0; then u_out
 * holds the previous command if the controller is ready, else is untouched). */
int RKCTL_PREFIX(narma_l2_step)(RKCTL_PREFIX(ctrl) *ctrl, const casadi_real *y_meas, const casadi_real *r_next, casadi_real *u_out);
#endif

#if RKCTL_HAS_GPC
/* One RK-GPC sample step (the same correction started from u[n-1]); as above. */
int RKCTL_PREFIX(gpc_step)(RKCTL_PREFIX(ctrl) *ctrl, const casadi_real *y_meas, const casadi_real *r_next, casadi_real *u_out);
#endif

/* The name of an RKCTL_ERR_* code, e.g. "RKCTL_ERR_Q" (a static string). */
const char *RKCTL_PREFIX(ctrl_error_name)(int code);

#endif /* RKCTL_CTRL_H */

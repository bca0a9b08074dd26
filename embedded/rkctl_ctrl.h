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
 * Use (per sample n, at t_n = n Ts: m[n] is measured before u[n] is applied):
 *
 *   static tts_ctrl ctrl;                 // all memory, no malloc
 *   tts_ctrl_params p;
 *   tts_ctrl_default_params(&p);          // the plant's declared tuning
 *   p.R[0] = 0.03 * 0.03;                 // ... adjust (fields: rkctl.settings.table, docs/settings.md)
 *   if (tts_ctrl_init(&ctrl, &p) != 0) { ... }   // < 0: a setting is invalid
 *   for (;;) {
 *     int flags = tts_narma_l2_step(&ctrl, m, r_next, u);   // m = m[n], r_next = r[n+1..n+K]
 *     apply(u);                           // always finite and within [u_lo, u_hi]
 *   }
 *
 * Nothing from libc is used but <math.h> (isfinite, INFINITY); <stddef.h> for NULL.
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

/* Per measurement channel, why it was (not) used in the EKF update (rkctl.algebra.decode.MEAS_REASONS),
 * decided in this order: missing, fdi, range, gate. */
#define RKCTL_MEAS_OK 0u      /* used */
#define RKCTL_MEAS_MISSING 1u /* NaN/inf (dropout) or masked out by the application */
#define RKCTL_MEAS_RANGE 2u   /* outside [meas_lo, meas_hi] */
#define RKCTL_MEAS_GATE 3u    /* innovation beyond gate_sigma standard deviations */
#define RKCTL_MEAS_FDI 4u     /* excluded by the sensor FDI (stuck, dropped out, or an offset being estimated) */

/* Per measurement channel, the sensor FDI's state (diag.sensor; rkctl.algebra.fdi.STATES).
 * A stuck or dropped-out channel, and a biased one while its offset is being
 * estimated, is excluded from the EKF update (diag.meas = RKCTL_MEAS_FDI);
 * a biased one is used again, corrected by the estimated offset, after
 * fdi_bias_samples samples. */
#define RKCTL_SENSOR_HEALTHY 0u /* used as measured */
#define RKCTL_SENSOR_BIAS 1u    /* CUSUM alarm on a changing reading: offset estimated, then corrected */
#define RKCTL_SENSOR_STUCK 2u   /* fdi_flat bit-equal readings in a row: excluded until it recovers */
#define RKCTL_SENSOR_DROPOUT 3u /* fdi_dropout missing values in a row: excluded until it recovers */

/* Errors (negative return values). The settings' own (RKCTL_ERR_Q, RKCTL_ERR_MU, ...: one per
 * field of <model>_ctrl_params) are in the generated <model>_ctrl.h. */
#define RKCTL_ERR_NULL (-1)         /* a pointer argument is NULL */
#define RKCTL_ERR_NOT_INIT (-2)     /* step before a successful init */
#define RKCTL_ERR_STEP (-3)         /* the generated step failed (never expected) */

/* ---- the model's types ------------------------------------------------------------ */

/* Settings: RKCTL_PREFIX(ctrl_params), one field per row of rkctl.settings.table, is generated into
 * <model>_ctrl.h with its defaults (<model>_ctrl_default_params), its checks and its packing. */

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
  casadi_real out_x[RKCTL_NX];
  casadi_real out_P[RKCTL_NX * RKCTL_NX];
  casadi_real out_theta[RKCTL_NTHETA];
  casadi_real out_u[RKCTL_NU];
  casadi_real out_status[RKCTL_NSTATUS];
  casadi_real out_fdi[RKCTL_FDI_MEM];
  const casadi_real *arg[RKCTL_SZ_ARG];
  casadi_real *res[RKCTL_SZ_RES];
  casadi_int iw[RKCTL_SZ_IW + 1];
  casadi_real w[RKCTL_SZ_W + 1];
} RKCTL_PREFIX(ctrl);

/* ---- functions -------------------------------------------------------------------- */

/* RKCTL_PREFIX(ctrl_default_params)(&params): the plant's declared settings (generated, in <model>_ctrl.c).
 * Settings the plant does not declare are NaN and must be set before init. */

/* Check the settings and reset the state: x_hat = x0, P = P0, theta = theta0,
 * u_prev = u_init, all channels used and healthy (FDI memory zero). Returns 0, or RKCTL_ERR_* naming the first
 * invalid setting (the controller is then not ready). */
int RKCTL_PREFIX(ctrl_init)(RKCTL_PREFIX(ctrl) *ctrl, const RKCTL_PREFIX(ctrl_params) *params);

#if RKCTL_HAS_NARMA_L2
/* One RK-NARMA-L2 sample step.
 *   m      [RKCTL_NM]: measurements m[n]; NaN/inf marks a missing value (the
 *                      channel is skipped, the filter keeps predicting)
 *   r_next [RKCTL_K * RKCTL_NY]: reference r[n+1..n+K], k-major
 *   u_out  [RKCTL_NU]: command u[n], finite and within [u_lo, u_hi]
 * Returns the RKCTL_FLAG_* of the step (>= 0), or RKCTL_ERR_* (< 0; then u_out
 * holds the previous command if the controller is ready, else is untouched). */
int RKCTL_PREFIX(narma_l2_step)(RKCTL_PREFIX(ctrl) *ctrl, const casadi_real *m, const casadi_real *r_next, casadi_real *u_out);
#endif

#if RKCTL_HAS_GPC
/* One RK-GPC sample step (the same correction started from u[n-1]); as above. */
int RKCTL_PREFIX(gpc_step)(RKCTL_PREFIX(ctrl) *ctrl, const casadi_real *m, const casadi_real *r_next, casadi_real *u_out);
#endif

/* The name of an RKCTL_ERR_* code, e.g. "RKCTL_ERR_Q" (a static string; "unknown" for another code). */
const char *RKCTL_PREFIX(ctrl_error_name)(int code);

/* The decoding rules (rkctl.algebra.decode; tests/test_decode.py runs them against the Python ones):
 * why channel i was (not) used, from the step's (finite, in_range, in_gate) flags, the application's
 * mask and whether the sensor FDI lets the update use it; whether a command is at a bound. */
unsigned char RKCTL_PREFIX(ctrl_meas_reason)(const casadi_real *flag3, casadi_real mask, int fdi_used);
int RKCTL_PREFIX(ctrl_saturated)(casadi_real u, casadi_real lo, casadi_real hi);
/* A channel's sensor-FDI state (RKCTL_SENSOR_*) from its memory (RKCTL_FDI_STRIDE entries), and whether the
 * EKF update uses it: healthy, or biased with its offset estimated over bias_samples samples. */
unsigned char RKCTL_PREFIX(ctrl_sensor_state)(const casadi_real *channel_memory);
int RKCTL_PREFIX(ctrl_sensor_used)(const casadi_real *channel_memory, unsigned char state, casadi_real bias_samples);

#endif /* RKCTL_CTRL_H */

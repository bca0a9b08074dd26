/*
 * Fused controller steps of plant 'quadruple_tank': EKF + estimator + controller + correction + safety in one call (K = 1, 1 Gauss-Newton iteration(s)). Use with embedded/rkctl_ctrl.h.
 *
 * GENERATED FILE - DO NOT EDIT. Produced by rkctl codegen 0.1.0 with CasADi 3.8.2
 * from the plant declaration codegen/plants/quadruple_tank.py. Regenerate with `make codegen`.
 *
 * Every exported symbol starts with 'quadruple_tank_'. All arrays are dense,
 * column-major doubles (casadi_real; define casadi_real=float for single
 * precision). No dynamic allocation; work sizes are the _SZ_* macros.
 */

#ifndef QUADRUPLE_TANK_CTRL_H
#define QUADRUPLE_TANK_CTRL_H


#include <math.h> /* INFINITY, NAN in the defaults below */

/* Sizes. */
#define QUADRUPLE_TANK_CTRL_NX 4
#define QUADRUPLE_TANK_CTRL_NU 2
#define QUADRUPLE_TANK_CTRL_NY 2
#define QUADRUPLE_TANK_CTRL_NM 2
#define QUADRUPLE_TANK_CTRL_NTHETA 1
#define QUADRUPLE_TANK_CTRL_K 1 /* prediction horizon [samples], fixed in the generated step */
#define QUADRUPLE_TANK_CTRL_ITERATIONS 1 /* Gauss-Newton iterations per sample, fixed */
#define QUADRUPLE_TANK_CTRL_EXPAND_ABOUT_PREVIOUS 0 /* NARMA-L2 Taylor point: 0 = u[n] = 0 (eq. 5), 1 = u[n-1] */
#define QUADRUPLE_TANK_CTRL_TS 1.0 /* sample time [s] */
#define QUADRUPLE_TANK_CTRL_NP 56 /* length of the settings vector p */
#define QUADRUPLE_TANK_CTRL_NSTATUS 9 /* length of the status output */
#define QUADRUPLE_TANK_CTRL_FDI_MEM 40 /* length of the sensor FDI memory fdi_prev / fdi_mem */

/* Sensor FDI memory: 19 entries per channel (channel i at 19*i), at these offsets, then 2 shared (mismatch, quiet) from 19*NM; the state code: 0 healthy, 1 bias, 2 stuck, 3 dropout. */
#define QUADRUPLE_TANK_CTRL_FDI_STRIDE 19
#define QUADRUPLE_TANK_CTRL_FDI_STATE 0
#define QUADRUPLE_TANK_CTRL_FDI_G_POS 1
#define QUADRUPLE_TANK_CTRL_FDI_G_NEG 2
#define QUADRUPLE_TANK_CTRL_FDI_FLAT 3
#define QUADRUPLE_TANK_CTRL_FDI_Z_LAST 4
#define QUADRUPLE_TANK_CTRL_FDI_MISSING 5
#define QUADRUPLE_TANK_CTRL_FDI_BIAS 6
#define QUADRUPLE_TANK_CTRL_FDI_COUNT 7
#define QUADRUPLE_TANK_CTRL_FDI_ACC 8
#define QUADRUPLE_TANK_CTRL_FDI_OK 9
#define QUADRUPLE_TANK_CTRL_FDI_COUNT_FIRST 10
#define QUADRUPLE_TANK_CTRL_FDI_ACC_FIRST 11
#define QUADRUPLE_TANK_CTRL_FDI_GL_POS 12
#define QUADRUPLE_TANK_CTRL_FDI_GL_NEG 13
#define QUADRUPLE_TANK_CTRL_FDI_VAR 14
#define QUADRUPLE_TANK_CTRL_FDI_VAR_START 15
#define QUADRUPLE_TANK_CTRL_FDI_GATED 16
#define QUADRUPLE_TANK_CTRL_FDI_SEEN 17
#define QUADRUPLE_TANK_CTRL_FDI_CONV 18

/* Layout of the settings vector p (offset, then length): */
#define QUADRUPLE_TANK_CTRL_P_Q 0 /* 16: EKF process noise covariance (symmetric) [(cm)^2] */
#define QUADRUPLE_TANK_CTRL_P_R 16 /* 2: EKF measurement noise variances (> 0) [(V)^2] */
#define QUADRUPLE_TANK_CTRL_P_MEAS_LO 18 /* 2: plausible measurement range, lower end (a value below is rejected) [V] */
#define QUADRUPLE_TANK_CTRL_P_MEAS_HI 20 /* 2: plausible measurement range, upper end [V] */
#define QUADRUPLE_TANK_CTRL_P_GATE2 22 /* 1: squared innovation gate [standard deviations^2]; inf = no gate [-] */
#define QUADRUPLE_TANK_CTRL_P_MU 23 /* 1: estimator step size in (0, 1] [-] */
#define QUADRUPLE_TANK_CTRL_P_DELTA 24 /* 1: estimator regularisation of the scaled J0'J0 (>= 0) [-] */
#define QUADRUPLE_TANK_CTRL_P_HOLD_TOL 25 /* 1: hold a parameter while the scaled (J0'J0)_jj is below this [-] */
#define QUADRUPLE_TANK_CTRL_P_THETA_LO 26 /* 1: parameter estimate lower bounds [cm^2] */
#define QUADRUPLE_TANK_CTRL_P_THETA_HI 27 /* 1: parameter estimate upper bounds [cm^2] */
#define QUADRUPLE_TANK_CTRL_P_W_X 28 /* 4: estimator state weights 1/x_scale^2 (1: the paper's raw units) [1/(cm)^2] */
#define QUADRUPLE_TANK_CTRL_P_THETA_SCALE 32 /* 1: estimator parameter scales (1: the paper's raw units) [cm^2] */
#define QUADRUPLE_TANK_CTRL_P_LAM 33 /* 2: move penalties lambda_r (> 0, eq. 37) [(V/V)^2] */
#define QUADRUPLE_TANK_CTRL_P_U_LO 35 /* 2: input lower bounds (commands are clipped) [V] */
#define QUADRUPLE_TANK_CTRL_P_U_HI 37 /* 2: input upper bounds [V] */
#define QUADRUPLE_TANK_CTRL_P_W_Y 39 /* 2: output weights 1/y_scale^2 of objective (37) (1: the paper's) [1/(V)^2] */
#define QUADRUPLE_TANK_CTRL_P_DU_MAX 41 /* 2: input rate limits |u[n] - u[n-1]| (inf: none), applied with the bounds [V per sample] */
#define QUADRUPLE_TANK_CTRL_P_FDI 43 /* 13: sensor FDI: fdi_k [innovation standard deviations], fdi_h [innovation standard deviations], fdi_flat [samples], fdi_dropout [samples], fdi_bias_samples [samples], fdi_recover [samples], fdi_quiet [samples], fdi_startup [innovation standard deviations], fdi_tau [samples], fdi_k_large [innovation standard deviations], fdi_h_large [innovation standard deviations], fdi_gate [innovation standard deviations], then the machine epsilon of casadi_real (set by the library) [mixed] */

/* Layout of the status output (each entry 0 or 1): */
#define QUADRUPLE_TANK_CTRL_S_ILL_CONDITIONED 0
#define QUADRUPLE_TANK_CTRL_S_ALL_FINITE 1
#define QUADRUPLE_TANK_CTRL_S_M1_FINITE 2
#define QUADRUPLE_TANK_CTRL_S_M1_IN_RANGE 3
#define QUADRUPLE_TANK_CTRL_S_M1_IN_GATE 4
#define QUADRUPLE_TANK_CTRL_S_M2_FINITE 5
#define QUADRUPLE_TANK_CTRL_S_M2_IN_RANGE 6
#define QUADRUPLE_TANK_CTRL_S_M2_IN_GATE 7
#define QUADRUPLE_TANK_CTRL_S_A1_HELD 8

/*
 * Binding for the controller library embedded/rkctl_ctrl.h (one model per
 * translation unit): its types and functions get the prefix 'quadruple_tank_'.
 */
#ifndef RKCTL_MODEL
#define RKCTL_MODEL "quadruple_tank"
#define RKCTL_PREFIX(id) quadruple_tank_##id
#define RKCTL_NX QUADRUPLE_TANK_CTRL_NX
#define RKCTL_NU QUADRUPLE_TANK_CTRL_NU
#define RKCTL_NY QUADRUPLE_TANK_CTRL_NY
#define RKCTL_NM QUADRUPLE_TANK_CTRL_NM
#define RKCTL_NTHETA QUADRUPLE_TANK_CTRL_NTHETA
#define RKCTL_K QUADRUPLE_TANK_CTRL_K
#define RKCTL_NP QUADRUPLE_TANK_CTRL_NP
#define RKCTL_NSTATUS QUADRUPLE_TANK_CTRL_NSTATUS
#define RKCTL_FDI_MEM QUADRUPLE_TANK_CTRL_FDI_MEM
#define RKCTL_FDI_STRIDE QUADRUPLE_TANK_CTRL_FDI_STRIDE
#define RKCTL_PARAMS_N QUADRUPLE_TANK_CTRL_PARAMS_N
#define RKCTL_FDI_STATE QUADRUPLE_TANK_CTRL_FDI_STATE
#define RKCTL_FDI_G_POS QUADRUPLE_TANK_CTRL_FDI_G_POS
#define RKCTL_FDI_G_NEG QUADRUPLE_TANK_CTRL_FDI_G_NEG
#define RKCTL_FDI_FLAT QUADRUPLE_TANK_CTRL_FDI_FLAT
#define RKCTL_FDI_Z_LAST QUADRUPLE_TANK_CTRL_FDI_Z_LAST
#define RKCTL_FDI_MISSING QUADRUPLE_TANK_CTRL_FDI_MISSING
#define RKCTL_FDI_BIAS QUADRUPLE_TANK_CTRL_FDI_BIAS
#define RKCTL_FDI_COUNT QUADRUPLE_TANK_CTRL_FDI_COUNT
#define RKCTL_FDI_ACC QUADRUPLE_TANK_CTRL_FDI_ACC
#define RKCTL_FDI_OK QUADRUPLE_TANK_CTRL_FDI_OK
#define RKCTL_FDI_COUNT_FIRST QUADRUPLE_TANK_CTRL_FDI_COUNT_FIRST
#define RKCTL_FDI_ACC_FIRST QUADRUPLE_TANK_CTRL_FDI_ACC_FIRST
#define RKCTL_FDI_GL_POS QUADRUPLE_TANK_CTRL_FDI_GL_POS
#define RKCTL_FDI_GL_NEG QUADRUPLE_TANK_CTRL_FDI_GL_NEG
#define RKCTL_FDI_VAR QUADRUPLE_TANK_CTRL_FDI_VAR
#define RKCTL_FDI_VAR_START QUADRUPLE_TANK_CTRL_FDI_VAR_START
#define RKCTL_FDI_GATED QUADRUPLE_TANK_CTRL_FDI_GATED
#define RKCTL_FDI_SEEN QUADRUPLE_TANK_CTRL_FDI_SEEN
#define RKCTL_FDI_CONV QUADRUPLE_TANK_CTRL_FDI_CONV
#define RKCTL_P_Q QUADRUPLE_TANK_CTRL_P_Q
#define RKCTL_P_R QUADRUPLE_TANK_CTRL_P_R
#define RKCTL_P_MEAS_LO QUADRUPLE_TANK_CTRL_P_MEAS_LO
#define RKCTL_P_MEAS_HI QUADRUPLE_TANK_CTRL_P_MEAS_HI
#define RKCTL_P_GATE2 QUADRUPLE_TANK_CTRL_P_GATE2
#define RKCTL_P_MU QUADRUPLE_TANK_CTRL_P_MU
#define RKCTL_P_DELTA QUADRUPLE_TANK_CTRL_P_DELTA
#define RKCTL_P_HOLD_TOL QUADRUPLE_TANK_CTRL_P_HOLD_TOL
#define RKCTL_P_THETA_LO QUADRUPLE_TANK_CTRL_P_THETA_LO
#define RKCTL_P_THETA_HI QUADRUPLE_TANK_CTRL_P_THETA_HI
#define RKCTL_P_W_X QUADRUPLE_TANK_CTRL_P_W_X
#define RKCTL_P_THETA_SCALE QUADRUPLE_TANK_CTRL_P_THETA_SCALE
#define RKCTL_P_LAM QUADRUPLE_TANK_CTRL_P_LAM
#define RKCTL_P_U_LO QUADRUPLE_TANK_CTRL_P_U_LO
#define RKCTL_P_U_HI QUADRUPLE_TANK_CTRL_P_U_HI
#define RKCTL_P_W_Y QUADRUPLE_TANK_CTRL_P_W_Y
#define RKCTL_P_DU_MAX QUADRUPLE_TANK_CTRL_P_DU_MAX
#define RKCTL_P_FDI QUADRUPLE_TANK_CTRL_P_FDI
#define RKCTL_ERR_DELTA QUADRUPLE_TANK_CTRL_ERR_DELTA
#define RKCTL_ERR_DU_MAX QUADRUPLE_TANK_CTRL_ERR_DU_MAX
#define RKCTL_ERR_FDI_BIAS_SAMPLES QUADRUPLE_TANK_CTRL_ERR_FDI_BIAS_SAMPLES
#define RKCTL_ERR_FDI_DROPOUT QUADRUPLE_TANK_CTRL_ERR_FDI_DROPOUT
#define RKCTL_ERR_FDI_FLAT QUADRUPLE_TANK_CTRL_ERR_FDI_FLAT
#define RKCTL_ERR_FDI_GATE QUADRUPLE_TANK_CTRL_ERR_FDI_GATE
#define RKCTL_ERR_FDI_H QUADRUPLE_TANK_CTRL_ERR_FDI_H
#define RKCTL_ERR_FDI_H_LARGE QUADRUPLE_TANK_CTRL_ERR_FDI_H_LARGE
#define RKCTL_ERR_FDI_K QUADRUPLE_TANK_CTRL_ERR_FDI_K
#define RKCTL_ERR_FDI_K_LARGE QUADRUPLE_TANK_CTRL_ERR_FDI_K_LARGE
#define RKCTL_ERR_FDI_QUIET QUADRUPLE_TANK_CTRL_ERR_FDI_QUIET
#define RKCTL_ERR_FDI_RECOVER QUADRUPLE_TANK_CTRL_ERR_FDI_RECOVER
#define RKCTL_ERR_FDI_STARTUP QUADRUPLE_TANK_CTRL_ERR_FDI_STARTUP
#define RKCTL_ERR_FDI_TAU QUADRUPLE_TANK_CTRL_ERR_FDI_TAU
#define RKCTL_ERR_GATE QUADRUPLE_TANK_CTRL_ERR_GATE
#define RKCTL_ERR_HOLD_TOL QUADRUPLE_TANK_CTRL_ERR_HOLD_TOL
#define RKCTL_ERR_LAM QUADRUPLE_TANK_CTRL_ERR_LAM
#define RKCTL_ERR_MEAS_RANGE QUADRUPLE_TANK_CTRL_ERR_MEAS_RANGE
#define RKCTL_ERR_MU QUADRUPLE_TANK_CTRL_ERR_MU
#define RKCTL_ERR_P0 QUADRUPLE_TANK_CTRL_ERR_P0
#define RKCTL_ERR_Q QUADRUPLE_TANK_CTRL_ERR_Q
#define RKCTL_ERR_R QUADRUPLE_TANK_CTRL_ERR_R
#define RKCTL_ERR_THETA0 QUADRUPLE_TANK_CTRL_ERR_THETA0
#define RKCTL_ERR_THETA_BOUNDS QUADRUPLE_TANK_CTRL_ERR_THETA_BOUNDS
#define RKCTL_ERR_THETA_SCALE QUADRUPLE_TANK_CTRL_ERR_THETA_SCALE
#define RKCTL_ERR_U_BOUNDS QUADRUPLE_TANK_CTRL_ERR_U_BOUNDS
#define RKCTL_ERR_U_INIT QUADRUPLE_TANK_CTRL_ERR_U_INIT
#define RKCTL_ERR_X0 QUADRUPLE_TANK_CTRL_ERR_X0
#define RKCTL_ERR_X_SCALE QUADRUPLE_TANK_CTRL_ERR_X_SCALE
#define RKCTL_ERR_Y_SCALE QUADRUPLE_TANK_CTRL_ERR_Y_SCALE
#define RKCTL_S_ILL_CONDITIONED QUADRUPLE_TANK_CTRL_S_ILL_CONDITIONED
#define RKCTL_S_ALL_FINITE QUADRUPLE_TANK_CTRL_S_ALL_FINITE
#define RKCTL_S_MEAS 2 /* then (finite, in_range, in_gate) per channel */
#define RKCTL_S_HELD 8
#define RKCTL_SZ_ARG ((quadruple_tank_ctrl_narma_l2_SZ_ARG > quadruple_tank_ctrl_gpc_SZ_ARG) ? quadruple_tank_ctrl_narma_l2_SZ_ARG : quadruple_tank_ctrl_gpc_SZ_ARG) /* largest over the fused steps */
#define RKCTL_SZ_RES ((quadruple_tank_ctrl_narma_l2_SZ_RES > quadruple_tank_ctrl_gpc_SZ_RES) ? quadruple_tank_ctrl_narma_l2_SZ_RES : quadruple_tank_ctrl_gpc_SZ_RES) /* largest over the fused steps */
#define RKCTL_SZ_IW ((quadruple_tank_ctrl_narma_l2_SZ_IW > quadruple_tank_ctrl_gpc_SZ_IW) ? quadruple_tank_ctrl_narma_l2_SZ_IW : quadruple_tank_ctrl_gpc_SZ_IW) /* largest over the fused steps */
#define RKCTL_SZ_W ((quadruple_tank_ctrl_narma_l2_SZ_W > quadruple_tank_ctrl_gpc_SZ_W) ? quadruple_tank_ctrl_narma_l2_SZ_W : quadruple_tank_ctrl_gpc_SZ_W) /* largest over the fused steps */
#define RKCTL_HAS_NARMA_L2 1
#define RKCTL_HAS_GPC 1
#define RKCTL_NARMA_L2_FN quadruple_tank_ctrl_narma_l2
#define RKCTL_GPC_FN quadruple_tank_ctrl_gpc
#endif /* RKCTL_MODEL */

/*
 * Functions. Call as  int f(const casadi_real** arg, casadi_real** res,
 *   casadi_int* iw, casadi_real* w, int mem)  with arg/res arrays of
 *   f_SZ_ARG/f_SZ_RES pointers, iw/w of f_SZ_IW/f_SZ_W elements, mem = 0.
 *   Returns 0 on success. A NULL res[i] skips that output.
 *
 * quadruple_tank_ctrl_narma_l2: RK-NARMA-L2, one whole sample step: EKF predict + update (eq. 20-28), estimator (eq. 29-33), Gauss-Newton correction from the NARMA-L2 candidate u* (eq. 5-10) (eq. 37-42; K = 1, 1 iteration(s)), clipping, non-finite fallback to u[n-1].
 *   arg[0] x_prev   4x1    [cm]  x_hat[n-1] (at the first sample: the fallback initial estimate)
 *   arg[1] P_prev   4x4    [(cm)^2]  EKF covariance P[n-1] (at the first sample: P0)
 *   arg[2] theta_prev 1x1    [cm^2]  parameter estimate theta_hat[n-1]
 *   arg[3] u_prev   2x1    [V]  u[n-1], the command applied over the last sample
 *   arg[4] m        2x1    [V]  measurements m[n]; NaN or inf marks a missing value
 *   arg[5] mask     2x1    [-]  1 to use a measurement channel, 0 to skip it
 *   arg[6] r        2x1    [V]  reference preview r[n+1..n+K], k-major
 *   arg[7] p        56x1    [mixed]  settings vector (layout: manifest controller.params)
 *   arg[8] first    1x1    [-]  1 at the first sample (initial estimate, no EKF/estimator step), else 0
 *   arg[9] fdi_prev 40x1    [mixed]  sensor FDI memory after the last sample (zeros at the start); per channel state, g_pos, g_neg, flat, z_last, missing, bias, count, acc, ok, count_first, acc_first, gl_pos, gl_neg, var, var_start, gated, seen, conv; then mismatch, quiet
 *   res[0] x_hat    4x1    [cm]  x_hat[n] after the EKF update
 *   res[1] P        4x4    [(cm)^2]  EKF covariance P[n]
 *   res[2] theta    1x1    [cm^2]  parameter estimate theta_hat[n]
 *   res[3] u        2x1    [V]  command u[n]: finite and within [u_lo, u_hi]
 *   res[4] ustar    2x1    [V]  where the correction started: NARMA-L2 u* (clipped) or u[n-1] (GPC)
 *   res[5] du       2x1    [V]  total Gauss-Newton correction (eq. 41)
 *   res[6] status   9x1    [-]  0/1 flags (status_names)
 *   res[7] fdi_mem  40x1    [mixed]  sensor FDI memory; per channel its state code first
 *
 * quadruple_tank_ctrl_gpc: RK-GPC, one whole sample step: EKF predict + update (eq. 20-28), estimator (eq. 29-33), Gauss-Newton correction from u[n-1] (eq. 37-42; K = 1, 1 iteration(s)), clipping, non-finite fallback to u[n-1].
 *   arg[0] x_prev   4x1    [cm]  x_hat[n-1] (at the first sample: the fallback initial estimate)
 *   arg[1] P_prev   4x4    [(cm)^2]  EKF covariance P[n-1] (at the first sample: P0)
 *   arg[2] theta_prev 1x1    [cm^2]  parameter estimate theta_hat[n-1]
 *   arg[3] u_prev   2x1    [V]  u[n-1], the command applied over the last sample
 *   arg[4] m        2x1    [V]  measurements m[n]; NaN or inf marks a missing value
 *   arg[5] mask     2x1    [-]  1 to use a measurement channel, 0 to skip it
 *   arg[6] r        2x1    [V]  reference preview r[n+1..n+K], k-major
 *   arg[7] p        56x1    [mixed]  settings vector (layout: manifest controller.params)
 *   arg[8] first    1x1    [-]  1 at the first sample (initial estimate, no EKF/estimator step), else 0
 *   arg[9] fdi_prev 40x1    [mixed]  sensor FDI memory after the last sample (zeros at the start); per channel state, g_pos, g_neg, flat, z_last, missing, bias, count, acc, ok, count_first, acc_first, gl_pos, gl_neg, var, var_start, gated, seen, conv; then mismatch, quiet
 *   res[0] x_hat    4x1    [cm]  x_hat[n] after the EKF update
 *   res[1] P        4x4    [(cm)^2]  EKF covariance P[n]
 *   res[2] theta    1x1    [cm^2]  parameter estimate theta_hat[n]
 *   res[3] u        2x1    [V]  command u[n]: finite and within [u_lo, u_hi]
 *   res[4] ustar    2x1    [V]  where the correction started: NARMA-L2 u* (clipped) or u[n-1] (GPC)
 *   res[5] du       2x1    [V]  total Gauss-Newton correction (eq. 41)
 *   res[6] status   9x1    [-]  0/1 flags (status_names)
 *   res[7] fdi_mem  40x1    [mixed]  sensor FDI memory; per channel its state code first
 *
 */

/* This file was automatically generated by CasADi 3.8.2.
 *  It consists of: 
 *   1) content generated by CasADi runtime: not copyrighted
 *   2) template code copied from CasADi source: permissively licensed (MIT-0)
 *   3) user code: owned by the user
 *
 */
#ifdef __cplusplus
extern "C" {
#endif

#ifndef casadi_real
#define casadi_real double
#endif

#ifndef casadi_int
#define casadi_int long long int
#endif

int quadruple_tank_ctrl_narma_l2(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_ctrl_narma_l2_checkout(void);
void quadruple_tank_ctrl_narma_l2_release(int mem);
void quadruple_tank_ctrl_narma_l2_incref(void);
void quadruple_tank_ctrl_narma_l2_decref(void);
casadi_int quadruple_tank_ctrl_narma_l2_n_in(void);
casadi_int quadruple_tank_ctrl_narma_l2_n_out(void);
casadi_real quadruple_tank_ctrl_narma_l2_default_in(casadi_int i);
const char* quadruple_tank_ctrl_narma_l2_name_in(casadi_int i);
const char* quadruple_tank_ctrl_narma_l2_name_out(casadi_int i);
const casadi_int* quadruple_tank_ctrl_narma_l2_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_ctrl_narma_l2_sparsity_out(casadi_int i);
int quadruple_tank_ctrl_narma_l2_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_ctrl_narma_l2_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_ctrl_narma_l2_SZ_ARG 10
#define quadruple_tank_ctrl_narma_l2_SZ_RES 8
#define quadruple_tank_ctrl_narma_l2_SZ_IW 0
#define quadruple_tank_ctrl_narma_l2_SZ_W 0
int quadruple_tank_ctrl_gpc(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_ctrl_gpc_checkout(void);
void quadruple_tank_ctrl_gpc_release(int mem);
void quadruple_tank_ctrl_gpc_incref(void);
void quadruple_tank_ctrl_gpc_decref(void);
casadi_int quadruple_tank_ctrl_gpc_n_in(void);
casadi_int quadruple_tank_ctrl_gpc_n_out(void);
casadi_real quadruple_tank_ctrl_gpc_default_in(casadi_int i);
const char* quadruple_tank_ctrl_gpc_name_in(casadi_int i);
const char* quadruple_tank_ctrl_gpc_name_out(casadi_int i);
const casadi_int* quadruple_tank_ctrl_gpc_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_ctrl_gpc_sparsity_out(casadi_int i);
int quadruple_tank_ctrl_gpc_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_ctrl_gpc_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_ctrl_gpc_SZ_ARG 10
#define quadruple_tank_ctrl_gpc_SZ_RES 8
#define quadruple_tank_ctrl_gpc_SZ_IW 0
#define quadruple_tank_ctrl_gpc_SZ_W 0
void quadruple_tank_ctrl_casadi_version(int* major, int* minor, int* patch);
int quadruple_tank_ctrl_casadi_int_size(void);
int quadruple_tank_ctrl_casadi_real_size(void);
#ifdef __cplusplus
} /* extern "C" */
#endif

/* Settings errors (negative return values of <model>_ctrl_init; the library's own are -1..-3). */
#define QUADRUPLE_TANK_CTRL_ERR_Q (-10) /* Q must be finite, symmetric and positive definite */
#define QUADRUPLE_TANK_CTRL_ERR_R (-11) /* every R must be finite and > 0 */
#define QUADRUPLE_TANK_CTRL_ERR_P0 (-12) /* P0 must be finite, symmetric and positive definite */
#define QUADRUPLE_TANK_CTRL_ERR_GATE (-19) /* gate_sigma must be 0 (no gate) or finite and > 0 */
#define QUADRUPLE_TANK_CTRL_ERR_MEAS_RANGE (-18) /* meas_lo must be <= meas_hi (and not NaN) */
#define QUADRUPLE_TANK_CTRL_ERR_THETA_BOUNDS (-14) /* theta_lo must be <= theta_hi (and not NaN) */
#define QUADRUPLE_TANK_CTRL_ERR_THETA0 (-15) /* theta0 must be finite and within [theta_lo, theta_hi] */
#define QUADRUPLE_TANK_CTRL_ERR_MU (-20) /* mu must be in (0, 1] */
#define QUADRUPLE_TANK_CTRL_ERR_DELTA (-21) /* delta must be finite and >= 0 */
#define QUADRUPLE_TANK_CTRL_ERR_HOLD_TOL (-22) /* hold_tol must be finite and >= 0 */
#define QUADRUPLE_TANK_CTRL_ERR_X_SCALE (-38) /* every x_scale must be finite and > 0 */
#define QUADRUPLE_TANK_CTRL_ERR_THETA_SCALE (-39) /* every theta_scale must be finite and > 0 */
#define QUADRUPLE_TANK_CTRL_ERR_LAM (-23) /* every lam must be finite and > 0 */
#define QUADRUPLE_TANK_CTRL_ERR_Y_SCALE (-24) /* every y_scale must be finite and > 0 */
#define QUADRUPLE_TANK_CTRL_ERR_DU_MAX (-25) /* every du_max must be > 0 (inf: no limit) */
#define QUADRUPLE_TANK_CTRL_ERR_U_BOUNDS (-16) /* u_lo and u_hi must be finite with u_lo <= u_hi */
#define QUADRUPLE_TANK_CTRL_ERR_X0 (-13) /* x0 must be finite */
#define QUADRUPLE_TANK_CTRL_ERR_U_INIT (-17) /* u_init must be finite and within [u_lo, u_hi] */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_K (-26) /* fdi_k must be finite and >= 0 */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_H (-27) /* fdi_h must be > 0 (inf: no CUSUM) */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_FLAT (-28) /* fdi_flat must be a whole number of samples >= 0 */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_DROPOUT (-29) /* fdi_dropout must be a whole number of samples >= 1 */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_BIAS_SAMPLES (-30) /* fdi_bias_samples must be a whole number of samples >= 1 */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_RECOVER (-31) /* fdi_recover must be a whole number of samples >= 1 */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_QUIET (-32) /* fdi_quiet must be a whole number of samples >= 1 */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_STARTUP (-33) /* fdi_startup must be > 0 (inf: no start-up) */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_TAU (-37) /* fdi_tau must be > 0 (inf: none) */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_K_LARGE (-34) /* fdi_k_large must be finite and >= 0 */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_H_LARGE (-35) /* fdi_h_large must be > 0 (inf: off) */
#define QUADRUPLE_TANK_CTRL_ERR_FDI_GATE (-36) /* fdi_gate must be > 0 (inf: off) */

/* Settings of the controller library, in the plant's units; matrices dense, column-major. */
typedef struct {
  casadi_real Q[QUADRUPLE_TANK_CTRL_NX * QUADRUPLE_TANK_CTRL_NX]; /* EKF process noise covariance, symmetric positive definite [(cm)^2] */
  casadi_real R[QUADRUPLE_TANK_CTRL_NM];         /* EKF measurement noise variances, one per channel (R is diagonal), > 0 [(V)^2] */
  casadi_real P0[QUADRUPLE_TANK_CTRL_NX * QUADRUPLE_TANK_CTRL_NX]; /* EKF initial covariance, symmetric positive definite [(cm)^2] */
  casadi_real gate_sigma;                        /* EKF innovation gate: a channel whose innovation exceeds it is not used (None: no gate; the C struct's 0) [innovation standard deviations] */
  casadi_real meas_lo[QUADRUPLE_TANK_CTRL_NM];   /* plausible measurement range, lower end (a value below is not used) [V] */
  casadi_real meas_hi[QUADRUPLE_TANK_CTRL_NM];   /* plausible measurement range, upper end [V] */
  casadi_real theta_lo[QUADRUPLE_TANK_CTRL_NTHETA]; /* lower bounds of the parameter estimates (default: the declared ranges) [cm^2] */
  casadi_real theta_hi[QUADRUPLE_TANK_CTRL_NTHETA]; /* upper bounds of the parameter estimates (default: the declared ranges) [cm^2] */
  casadi_real theta0[QUADRUPLE_TANK_CTRL_NTHETA]; /* initial parameter estimate, within [theta_lo, theta_hi] [cm^2] */
  casadi_real mu;                                /* estimator step size, in (0, 1] [-] */
  casadi_real delta;                             /* estimator regularisation of the scaled J0'J0, >= 0 (raw (x/th)^2 when the scales are 1) [-] */
  casadi_real hold_tol;                          /* hold a parameter while the scaled (J0'J0)_jj is below this (unobservable), >= 0 [-] */
  casadi_real x_scale[QUADRUPLE_TANK_CTRL_NX];   /* estimator state scales: the error is taken in units of these (default: the declared ranges; 1: raw) [cm] */
  casadi_real theta_scale[QUADRUPLE_TANK_CTRL_NTHETA]; /* estimator parameter scales: the step is taken in units of these (default: the declared ranges; 1: raw) [cm^2] */
  casadi_real lam[QUADRUPLE_TANK_CTRL_NU];       /* move penalties lambda_r of objective (37), one per input, > 0 [(V/V)^2] */
  casadi_real y_scale[QUADRUPLE_TANK_CTRL_NY];   /* output scales s_q of objective (37), weights 1/s_q^2 (default: 1 when the outputs share a unit, else their declared ranges) [V] */
  casadi_real du_max[QUADRUPLE_TANK_CTRL_NU];    /* input rate limits |u[n] - u[n-1]|, > 0 (inf: none) [V per sample] */
  casadi_real u_lo[QUADRUPLE_TANK_CTRL_NU];      /* actuator lower limits: every command is clipped (the declared input bounds) [V] */
  casadi_real u_hi[QUADRUPLE_TANK_CTRL_NU];      /* actuator upper limits [V] */
  casadi_real x0[QUADRUPLE_TANK_CTRL_NX];        /* initial estimate where the first measurement gives none [cm] */
  casadi_real u_init[QUADRUPLE_TANK_CTRL_NU];    /* u[-1], the command before the first sample, within [u_lo, u_hi] [V] */
  casadi_real fdi_k;                             /* sensor FDI: CUSUM reference value k, half the smallest shift to detect, finite >= 0 [innovation standard deviations] */
  casadi_real fdi_h;                             /* sensor FDI: CUSUM alarm threshold h, > 0 (inf: no CUSUM) [innovation standard deviations] */
  casadi_real fdi_flat;                          /* sensor FDI: unchanged readings in a row that mark a channel stuck (0: off) [samples] */
  casadi_real fdi_dropout;                       /* sensor FDI: missing values in a row that mark a dropout, >= 1 [samples] */
  casadi_real fdi_bias_samples;                  /* sensor FDI: samples over which an offset is estimated before it is corrected, >= 1 [samples] */
  casadi_real fdi_recover;                       /* sensor FDI: good samples in a row that clear a stuck channel (a dropped-out one: fdi_dropout), >= 1 [samples] */
  casadi_real fdi_quiet;                         /* sensor FDI: quiet samples (no alarm anywhere) that clear the model-mismatch flag, >= 1 [samples] */
  casadi_real fdi_startup;                       /* sensor FDI: start-up: on a channel noisier than the filter's prior (R > hᵀP⁻h), no CUSUM alarm and no model-based stuck verdict until the filter has worked off the error of x̂[0] down to this many innovation standard deviations (the error decays by 1 − hᵀP⁻h/s per sample), > 0 (inf: no start-up) [innovation standard deviations] */
  casadi_real fdi_tau;                           /* sensor FDI: start-up: the time constant over which the plant itself removes an error of x̂ (the slowest stable mode of the linearisation at the default scenario's start, in samples; inf: none, an integrating plant), > 0 [samples] */
  casadi_real fdi_k_large;                       /* sensor FDI: reference value of the second CUSUM of the bank, for large shifts (about half of them), finite >= 0 [innovation standard deviations] */
  casadi_real fdi_h_large;                       /* sensor FDI: threshold of the large-shift CUSUM, > 0 (inf: off); 3.56 with k = 2 is 10^7 samples per channel between false alarms (docs/faults.md) [innovation standard deviations] */
  casadi_real fdi_gate;                          /* sensor FDI: outlier gate: a reading beyond it is not used for that sample and enters the CUSUMs clipped to it, > 0 (inf: off) [innovation standard deviations] */
} quadruple_tank_ctrl_params;

#define QUADRUPLE_TANK_CTRL_PARAMS_N 78 /* entries of quadruple_tank_ctrl_params in flat order */

/* Defaults: the plant's declared settings as the Python runtime resolves them (NAN: not declared, must be set). */
#define QUADRUPLE_TANK_CTRL_DEFAULT_Q {1e-06, 0.0, 0.0, 0.0, 0.0, 1e-06, 0.0, 0.0, 0.0, 0.0, 1e-06, 0.0, 0.0, 0.0, 0.0, 1e-06}
#define QUADRUPLE_TANK_CTRL_DEFAULT_R {1e-06, 1e-06}
#define QUADRUPLE_TANK_CTRL_DEFAULT_P0 {0.0001, 0.0, 0.0, 0.0, 0.0, 0.0001, 0.0, 0.0, 0.0, 0.0, 0.0001, 0.0, 0.0, 0.0, 0.0, 0.0001}
#define QUADRUPLE_TANK_CTRL_DEFAULT_GATE_SIGMA {0.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_MEAS_LO {-2.5, -2.5}
#define QUADRUPLE_TANK_CTRL_DEFAULT_MEAS_HI {12.5, 12.5}
#define QUADRUPLE_TANK_CTRL_DEFAULT_THETA_LO {0.01}
#define QUADRUPLE_TANK_CTRL_DEFAULT_THETA_HI {0.2}
#define QUADRUPLE_TANK_CTRL_DEFAULT_THETA0 {0.071}
#define QUADRUPLE_TANK_CTRL_DEFAULT_MU {0.5}
#define QUADRUPLE_TANK_CTRL_DEFAULT_DELTA {5e-07}
#define QUADRUPLE_TANK_CTRL_DEFAULT_HOLD_TOL {1e-09}
#define QUADRUPLE_TANK_CTRL_DEFAULT_X_SCALE {20.0, 20.0, 20.0, 20.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_THETA_SCALE {0.19}
#define QUADRUPLE_TANK_CTRL_DEFAULT_LAM {0.017326406250000002, 0.009863525390624997}
#define QUADRUPLE_TANK_CTRL_DEFAULT_Y_SCALE {1.0, 1.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_DU_MAX {INFINITY, INFINITY}
#define QUADRUPLE_TANK_CTRL_DEFAULT_U_LO {0.0, 0.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_U_HI {10.0, 10.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_X0 {12.262967519550697, 12.78315840300897, 1.633941132256779, 1.409044702533737}
#define QUADRUPLE_TANK_CTRL_DEFAULT_U_INIT {3.0, 3.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_K {1.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_H {40.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_FLAT {10.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_DROPOUT {3.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_BIAS_SAMPLES {30.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_RECOVER {30.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_QUIET {300.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_STARTUP {0.15}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_TAU {90.6264}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_K_LARGE {2.0}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_H_LARGE {3.56}
#define QUADRUPLE_TANK_CTRL_DEFAULT_FDI_GATE {5.0}

/* Fill *params with the defaults above. */
void quadruple_tank_ctrl_default_params(quadruple_tank_ctrl_params *params);
/* 0, or the error code of the first invalid field (row order). */
int quadruple_tank_ctrl_check_params(const quadruple_tank_ctrl_params *params);
/* The fused step's settings vector p (length QUADRUPLE_TANK_CTRL_NP) from valid settings. */
void quadruple_tank_ctrl_pack_params(const quadruple_tank_ctrl_params *params, casadi_real *p);
/* Entry i (0 <= i < QUADRUPLE_TANK_CTRL_PARAMS_N) of the struct in flat order, field by field; NULL outside. */
casadi_real *quadruple_tank_ctrl_params_entry(quadruple_tank_ctrl_params *params, int i);
/* A settings error's name ("RKCTL_ERR_Q") and what a valid value is; NULL for another code. */
const char *quadruple_tank_ctrl_param_error_name(int code);
const char *quadruple_tank_ctrl_param_error_text(int code);

#endif /* QUADRUPLE_TANK_CTRL_H */

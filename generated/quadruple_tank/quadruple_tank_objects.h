/*
 * Object-mode steps of plant 'quadruple_tank': one function per runtime object (EKF predict/update, sensor monitor, estimator, controllers with K = 1, 1 iteration(s)), settings as inputs.
 *
 * GENERATED FILE - DO NOT EDIT. Produced by rkctl codegen 0.1.0 with CasADi 3.8.2
 * from the plant declaration codegen/plants/quadruple_tank.py. Regenerate with `make codegen`.
 *
 * Every exported symbol starts with 'quadruple_tank_'. All arrays are dense,
 * column-major doubles (casadi_real; define casadi_real=float for single
 * precision). No dynamic allocation; work sizes are the _SZ_* macros.
 */

#ifndef QUADRUPLE_TANK_OBJECTS_H
#define QUADRUPLE_TANK_OBJECTS_H


/*
 * Functions. Call as  int f(const casadi_real** arg, casadi_real** res,
 *   casadi_int* iw, casadi_real* w, int mem)  with arg/res arrays of
 *   f_SZ_ARG/f_SZ_RES pointers, iw/w of f_SZ_IW/f_SZ_W elements, mem = 0.
 *   Returns 0 on success. A NULL res[i] skips that output.
 *
 * quadruple_tank_obj_ekf_predict: RKEKF.predict: x_pred = F(x, u, theta) and P_pred = A P A' + Q (eq. 20, 22-28).
 *   arg[0] x        4x1    [cm]  x_hat[n-1]
 *   arg[1] u        2x1    [V]  u[n-1]
 *   arg[2] theta    1x1    [cm^2]  theta_hat
 *   arg[3] P        4x4    [(cm)^2]  P[n-1]
 *   arg[4] Q        4x4    [(cm)^2]  setting: process noise covariance
 *   res[0] x_pred   4x1    [cm]  F(x, u, theta)
 *   res[1] dtheta   4x1    [cm/cm^2]  dF/dtheta
 *   res[2] m_pred   2x1    [V]  h(x_pred)
 *   res[3] P_pred   4x4    [(cm)^2]  A P A' + Q
 *
 * quadruple_tank_obj_sensor_monitor: SensorMonitor.step: sensor FDI on the prior innovations (CUSUM, stuck, dropout; offset correction).
 *   arg[0] memory   40x1    [mixed]  sensor FDI memory; per channel state, g_pos, g_neg, flat, z_last, missing, bias, count, acc, ok, count_first, acc_first, gl_pos, gl_neg, var, var_start, gated, seen, conv; then mismatch, quiet
 *   arg[1] m        2x1    [V]  measurements m[n] (NaN: missing)
 *   arg[2] m_pred   2x1    [V]  h(x_pred)
 *   arg[3] P        4x4    [(cm)^2]  prior covariance P_pred
 *   arg[4] R        2x1    [(V)^2]  setting: measurement noise variances
 *   arg[5] fdi      13x1    [mixed]  setting: k, h, flat, dropout, bias_samples, recover, quiet, startup, tau, k_large, h_large, gate, eps
 *   res[0] m_used   2x1    [V]  measurements for the update (offsets corrected)
 *   res[1] mask     2x1    [-]  1: use the channel
 *   res[2] memory_next 40x1    [mixed]  new monitor memory
 *
 * quadruple_tank_obj_ekf_update: RKEKF.update: sequential Joseph-form measurement update with range and gate checks (eq. 21).
 *   arg[0] x        4x1    [cm]  x_pred
 *   arg[1] P        4x4    [(cm)^2]  P_pred
 *   arg[2] m_pred   2x1    [V]  h(x_pred)
 *   arg[3] m        2x1    [V]  measurements (non-finite: skipped)
 *   arg[4] mask     2x1    [-]  1: use the channel
 *   arg[5] R        2x1    [(V)^2]  setting: measurement noise variances
 *   arg[6] meas_lo  2x1    [V]  setting: plausible range, low
 *   arg[7] meas_hi  2x1    [V]  setting: plausible range, high
 *   arg[8] gate2    1x1    [-]  setting: squared innovation gate (inf: off)
 *   res[0] x_hat    4x1    [cm]  x_hat[n]
 *   res[1] P_upd    4x4    [(cm)^2]  P[n]
 *   res[2] flags    6x1    [-]  per channel: finite, in range, in gate
 *
 * quadruple_tank_obj_estimator: RKEstimator.update: regularised Gauss-Newton step on theta (eq. 29-33).
 *   arg[0] theta    1x1    [cm^2]  theta_hat[n-1]
 *   arg[1] x_hat    4x1    [cm]  x_hat[n]
 *   arg[2] x_pred   4x1    [cm]  F(x_hat[n-1], u[n-1], theta)
 *   arg[3] dtheta   4x1    [cm/cm^2]  dF/dtheta
 *   arg[4] mu       1x1    [-]  setting: step size
 *   arg[5] delta    1x1    [(cm/cm^2)^2]  setting: regularisation
 *   arg[6] hold_tol 1x1    [(cm/cm^2)^2]  setting: hold threshold
 *   arg[7] theta_lo 1x1    [cm^2]  setting: lower bounds
 *   arg[8] theta_hi 1x1    [cm^2]  setting: upper bounds
 *   arg[9] w_x      4x1    [1/(cm)^2]  setting: state weights 1/x_scale^2 (1: the paper's)
 *   arg[10] theta_scale 1x1    [cm^2]  setting: parameter scales (1: the paper's)
 *   res[0] theta_next 1x1    [cm^2]  theta_hat[n]
 *   res[1] held     1x1    [-]  1: parameter held
 *
 * quadruple_tank_obj_narma_l2: NarmaL2Controller.make_step: start at the NARMA-L2 candidate u* (eq. 5-10), Gauss-Newton correction, clipping, fallback (eq. 37-42). (K = 1, 1 iteration(s))
 *   arg[0] x_hat    4x1    [cm]  x_hat[n]
 *   arg[1] theta    1x1    [cm^2]  theta_hat[n]
 *   arg[2] u_prev   2x1    [V]  u[n-1]
 *   arg[3] r        2x1    [V]  reference preview r[n+1..n+K], k-major
 *   arg[4] lam      2x1    [(V/V)^2]  setting: move penalties
 *   arg[5] u_lo     2x1    [V]  setting: input lower bounds
 *   arg[6] u_hi     2x1    [V]  setting: input upper bounds
 *   arg[7] w_y      2x1    [1/(V)^2]  setting: output weights (1: the paper's)
 *   arg[8] du_max   2x1    [V per sample]  setting: rate limits (inf: none)
 *   res[0] u        2x1    [V]  u[n]
 *   res[1] ustar    2x1    [V]  where the correction started
 *   res[2] du       2x1    [V]  total correction
 *   res[3] status   2x1    [-]  ill_conditioned, all_finite
 *
 * quadruple_tank_obj_gpc: GPCController.make_step: start at u[n-1], Gauss-Newton correction, clipping, fallback (eq. 37-42). (K = 1, 1 iteration(s))
 *   arg[0] x_hat    4x1    [cm]  x_hat[n]
 *   arg[1] theta    1x1    [cm^2]  theta_hat[n]
 *   arg[2] u_prev   2x1    [V]  u[n-1]
 *   arg[3] r        2x1    [V]  reference preview r[n+1..n+K], k-major
 *   arg[4] lam      2x1    [(V/V)^2]  setting: move penalties
 *   arg[5] u_lo     2x1    [V]  setting: input lower bounds
 *   arg[6] u_hi     2x1    [V]  setting: input upper bounds
 *   arg[7] w_y      2x1    [1/(V)^2]  setting: output weights (1: the paper's)
 *   arg[8] du_max   2x1    [V per sample]  setting: rate limits (inf: none)
 *   res[0] u        2x1    [V]  u[n]
 *   res[1] ustar    2x1    [V]  where the correction started
 *   res[2] du       2x1    [V]  total correction
 *   res[3] status   2x1    [-]  ill_conditioned, all_finite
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

int quadruple_tank_obj_ekf_predict(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_obj_ekf_predict_checkout(void);
void quadruple_tank_obj_ekf_predict_release(int mem);
void quadruple_tank_obj_ekf_predict_incref(void);
void quadruple_tank_obj_ekf_predict_decref(void);
casadi_int quadruple_tank_obj_ekf_predict_n_in(void);
casadi_int quadruple_tank_obj_ekf_predict_n_out(void);
casadi_real quadruple_tank_obj_ekf_predict_default_in(casadi_int i);
const char* quadruple_tank_obj_ekf_predict_name_in(casadi_int i);
const char* quadruple_tank_obj_ekf_predict_name_out(casadi_int i);
const casadi_int* quadruple_tank_obj_ekf_predict_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_obj_ekf_predict_sparsity_out(casadi_int i);
int quadruple_tank_obj_ekf_predict_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_obj_ekf_predict_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_obj_ekf_predict_SZ_ARG 5
#define quadruple_tank_obj_ekf_predict_SZ_RES 4
#define quadruple_tank_obj_ekf_predict_SZ_IW 0
#define quadruple_tank_obj_ekf_predict_SZ_W 0
int quadruple_tank_obj_sensor_monitor(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_obj_sensor_monitor_checkout(void);
void quadruple_tank_obj_sensor_monitor_release(int mem);
void quadruple_tank_obj_sensor_monitor_incref(void);
void quadruple_tank_obj_sensor_monitor_decref(void);
casadi_int quadruple_tank_obj_sensor_monitor_n_in(void);
casadi_int quadruple_tank_obj_sensor_monitor_n_out(void);
casadi_real quadruple_tank_obj_sensor_monitor_default_in(casadi_int i);
const char* quadruple_tank_obj_sensor_monitor_name_in(casadi_int i);
const char* quadruple_tank_obj_sensor_monitor_name_out(casadi_int i);
const casadi_int* quadruple_tank_obj_sensor_monitor_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_obj_sensor_monitor_sparsity_out(casadi_int i);
int quadruple_tank_obj_sensor_monitor_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_obj_sensor_monitor_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_obj_sensor_monitor_SZ_ARG 6
#define quadruple_tank_obj_sensor_monitor_SZ_RES 3
#define quadruple_tank_obj_sensor_monitor_SZ_IW 0
#define quadruple_tank_obj_sensor_monitor_SZ_W 0
int quadruple_tank_obj_ekf_update(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_obj_ekf_update_checkout(void);
void quadruple_tank_obj_ekf_update_release(int mem);
void quadruple_tank_obj_ekf_update_incref(void);
void quadruple_tank_obj_ekf_update_decref(void);
casadi_int quadruple_tank_obj_ekf_update_n_in(void);
casadi_int quadruple_tank_obj_ekf_update_n_out(void);
casadi_real quadruple_tank_obj_ekf_update_default_in(casadi_int i);
const char* quadruple_tank_obj_ekf_update_name_in(casadi_int i);
const char* quadruple_tank_obj_ekf_update_name_out(casadi_int i);
const casadi_int* quadruple_tank_obj_ekf_update_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_obj_ekf_update_sparsity_out(casadi_int i);
int quadruple_tank_obj_ekf_update_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_obj_ekf_update_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_obj_ekf_update_SZ_ARG 9
#define quadruple_tank_obj_ekf_update_SZ_RES 3
#define quadruple_tank_obj_ekf_update_SZ_IW 0
#define quadruple_tank_obj_ekf_update_SZ_W 0
int quadruple_tank_obj_estimator(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_obj_estimator_checkout(void);
void quadruple_tank_obj_estimator_release(int mem);
void quadruple_tank_obj_estimator_incref(void);
void quadruple_tank_obj_estimator_decref(void);
casadi_int quadruple_tank_obj_estimator_n_in(void);
casadi_int quadruple_tank_obj_estimator_n_out(void);
casadi_real quadruple_tank_obj_estimator_default_in(casadi_int i);
const char* quadruple_tank_obj_estimator_name_in(casadi_int i);
const char* quadruple_tank_obj_estimator_name_out(casadi_int i);
const casadi_int* quadruple_tank_obj_estimator_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_obj_estimator_sparsity_out(casadi_int i);
int quadruple_tank_obj_estimator_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_obj_estimator_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_obj_estimator_SZ_ARG 11
#define quadruple_tank_obj_estimator_SZ_RES 2
#define quadruple_tank_obj_estimator_SZ_IW 0
#define quadruple_tank_obj_estimator_SZ_W 0
int quadruple_tank_obj_narma_l2(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_obj_narma_l2_checkout(void);
void quadruple_tank_obj_narma_l2_release(int mem);
void quadruple_tank_obj_narma_l2_incref(void);
void quadruple_tank_obj_narma_l2_decref(void);
casadi_int quadruple_tank_obj_narma_l2_n_in(void);
casadi_int quadruple_tank_obj_narma_l2_n_out(void);
casadi_real quadruple_tank_obj_narma_l2_default_in(casadi_int i);
const char* quadruple_tank_obj_narma_l2_name_in(casadi_int i);
const char* quadruple_tank_obj_narma_l2_name_out(casadi_int i);
const casadi_int* quadruple_tank_obj_narma_l2_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_obj_narma_l2_sparsity_out(casadi_int i);
int quadruple_tank_obj_narma_l2_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_obj_narma_l2_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_obj_narma_l2_SZ_ARG 9
#define quadruple_tank_obj_narma_l2_SZ_RES 4
#define quadruple_tank_obj_narma_l2_SZ_IW 0
#define quadruple_tank_obj_narma_l2_SZ_W 0
int quadruple_tank_obj_gpc(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_obj_gpc_checkout(void);
void quadruple_tank_obj_gpc_release(int mem);
void quadruple_tank_obj_gpc_incref(void);
void quadruple_tank_obj_gpc_decref(void);
casadi_int quadruple_tank_obj_gpc_n_in(void);
casadi_int quadruple_tank_obj_gpc_n_out(void);
casadi_real quadruple_tank_obj_gpc_default_in(casadi_int i);
const char* quadruple_tank_obj_gpc_name_in(casadi_int i);
const char* quadruple_tank_obj_gpc_name_out(casadi_int i);
const casadi_int* quadruple_tank_obj_gpc_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_obj_gpc_sparsity_out(casadi_int i);
int quadruple_tank_obj_gpc_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_obj_gpc_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_obj_gpc_SZ_ARG 9
#define quadruple_tank_obj_gpc_SZ_RES 4
#define quadruple_tank_obj_gpc_SZ_IW 0
#define quadruple_tank_obj_gpc_SZ_W 0
void quadruple_tank_objects_casadi_version(int* major, int* minor, int* patch);
int quadruple_tank_objects_casadi_int_size(void);
int quadruple_tank_objects_casadi_real_size(void);
#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* QUADRUPLE_TANK_OBJECTS_H */

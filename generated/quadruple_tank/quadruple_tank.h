/*
 * Runge-Kutta controller-model kernels of plant 'quadruple_tank' (eps = 0.1, theta = a1).
 *
 * GENERATED FILE - DO NOT EDIT. Produced by rkctl codegen 0.1.0 with CasADi 3.8.2
 * from the plant declaration codegen/plants/quadruple_tank.py. Regenerate with `make codegen`.
 *
 * Every exported symbol starts with 'quadruple_tank_'. All arrays are dense,
 * column-major doubles (casadi_real; define casadi_real=float for single
 * precision). No dynamic allocation; work sizes are the _SZ_* macros.
 */

#ifndef QUADRUPLE_TANK_H
#define QUADRUPLE_TANK_H

#define QUADRUPLE_TANK_NX 4
#define QUADRUPLE_TANK_NU 2
#define QUADRUPLE_TANK_NY 2
#define QUADRUPLE_TANK_NM 2
#define QUADRUPLE_TANK_NTHETA 1
#define QUADRUPLE_TANK_KMAX 5
#define QUADRUPLE_TANK_TS 1.0
#define QUADRUPLE_TANK_EPS 0.1

/*
 * Functions. Call as  int f(const casadi_real** arg, casadi_real** res,
 *   casadi_int* iw, casadi_real* w, int mem)  with arg/res arrays of
 *   f_SZ_ARG/f_SZ_RES pointers, iw/w of f_SZ_IW/f_SZ_W elements, mem = 0.
 *   Returns 0 on success. A NULL res[i] skips that output.
 *
 * quadruple_tank_step: One RK4 step of the controller model (eq. 14-17).
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   arg[2] theta    1x1    [cm^2]  uncertain parameters (a1)
 *   res[0] x_next   4x1    [cm]  x[n+1] after one RK4 step of length Ts
 *   res[1] y_next   2x1    [V]  controlled outputs g(x_next, u) (eq. 15)
 *
 * quadruple_tank_step_jac: RK4 step and its exact Jacobians with respect to x, u and theta.
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   arg[2] theta    1x1    [cm^2]  uncertain parameters (a1)
 *   res[0] x_next   4x1    [cm]  x[n+1] after one RK4 step of length Ts
 *   res[1] A        4x4    [cm/cm]  dx_next/dx (EKF transition matrix, eq. 22-28)
 *   res[2] B        4x2    [cm/V]  dx_next/du
 *   res[3] dtheta   4x1    [cm/cm^2]  dx_next/dtheta (estimator Jacobian, eq. 30-33)
 *
 * quadruple_tank_measure: Measurement map and its Jacobian (EKF update, eq. 21-22).
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   res[0] m        2x1    [V]  measurements h(x, u)
 *   res[1] H        2x4    [V/cm]  dh/dx (EKF output matrix, eq. 22)
 *
 * quadruple_tank_ekf_predict: EKF prediction phase in one call: x_next = F(x, u, theta), A (eq. 20, 22), dx_next/dtheta for the estimator (eq. 30), and the predicted measurement h(x_next, u) with H = dh/dx at x_next (eq. 21).
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   arg[2] theta    1x1    [cm^2]  uncertain parameters (a1)
 *   res[0] x_next   4x1    [cm]  x[n+1] after one RK4 step of length Ts
 *   res[1] A        4x4    [cm/cm]  dx_next/dx (EKF transition matrix, eq. 22-28)
 *   res[2] dtheta   4x1    [cm/cm^2]  dx_next/dtheta (estimator Jacobian, eq. 30-33)
 *   res[3] m_next   2x1    [V]  predicted measurement h(x_next, u)
 *   res[4] H_next   2x4    [V/cm]  dh/dx at x_next
 *
 * quadruple_tank_predict_1: 1-step prediction with u held (eq. 18) and its exact input Jacobian (eq. 34-36). Y is k-major: y[n+1] (all outputs), then y[n+2], ...
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   arg[2] theta    1x1    [cm^2]  uncertain parameters (a1)
 *   res[0] Y        2x1    [V]  predicted outputs y[n+1..n+1]
 *   res[1] dY_du    2x2    [V/V]  dY/du[n] (eq. 34-36)
 *
 * quadruple_tank_predict_2: 2-step prediction with u held (eq. 18) and its exact input Jacobian (eq. 34-36). Y is k-major: y[n+1] (all outputs), then y[n+2], ...
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   arg[2] theta    1x1    [cm^2]  uncertain parameters (a1)
 *   res[0] Y        4x1    [V]  predicted outputs y[n+1..n+2]
 *   res[1] dY_du    4x2    [V/V]  dY/du[n] (eq. 34-36)
 *
 * quadruple_tank_predict_3: 3-step prediction with u held (eq. 18) and its exact input Jacobian (eq. 34-36). Y is k-major: y[n+1] (all outputs), then y[n+2], ...
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   arg[2] theta    1x1    [cm^2]  uncertain parameters (a1)
 *   res[0] Y        6x1    [V]  predicted outputs y[n+1..n+3]
 *   res[1] dY_du    6x2    [V/V]  dY/du[n] (eq. 34-36)
 *
 * quadruple_tank_predict_4: 4-step prediction with u held (eq. 18) and its exact input Jacobian (eq. 34-36). Y is k-major: y[n+1] (all outputs), then y[n+2], ...
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   arg[2] theta    1x1    [cm^2]  uncertain parameters (a1)
 *   res[0] Y        8x1    [V]  predicted outputs y[n+1..n+4]
 *   res[1] dY_du    8x2    [V/V]  dY/du[n] (eq. 34-36)
 *
 * quadruple_tank_predict_5: 5-step prediction with u held (eq. 18) and its exact input Jacobian (eq. 34-36). Y is k-major: y[n+1] (all outputs), then y[n+2], ...
 *   arg[0] x        4x1    [cm]  state x[n] (h1, h2, h3, h4)
 *   arg[1] u        2x1    [V]  input u[n], held over the sample (v1, v2)
 *   arg[2] theta    1x1    [cm^2]  uncertain parameters (a1)
 *   res[0] Y        10x1    [V]  predicted outputs y[n+1..n+5]
 *   res[1] dY_du    10x2    [V/V]  dY/du[n] (eq. 34-36)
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

int quadruple_tank_step(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_step_checkout(void);
void quadruple_tank_step_release(int mem);
void quadruple_tank_step_incref(void);
void quadruple_tank_step_decref(void);
casadi_int quadruple_tank_step_n_in(void);
casadi_int quadruple_tank_step_n_out(void);
casadi_real quadruple_tank_step_default_in(casadi_int i);
const char* quadruple_tank_step_name_in(casadi_int i);
const char* quadruple_tank_step_name_out(casadi_int i);
const casadi_int* quadruple_tank_step_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_step_sparsity_out(casadi_int i);
int quadruple_tank_step_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_step_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_step_SZ_ARG 3
#define quadruple_tank_step_SZ_RES 2
#define quadruple_tank_step_SZ_IW 0
#define quadruple_tank_step_SZ_W 0
int quadruple_tank_step_jac(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_step_jac_checkout(void);
void quadruple_tank_step_jac_release(int mem);
void quadruple_tank_step_jac_incref(void);
void quadruple_tank_step_jac_decref(void);
casadi_int quadruple_tank_step_jac_n_in(void);
casadi_int quadruple_tank_step_jac_n_out(void);
casadi_real quadruple_tank_step_jac_default_in(casadi_int i);
const char* quadruple_tank_step_jac_name_in(casadi_int i);
const char* quadruple_tank_step_jac_name_out(casadi_int i);
const casadi_int* quadruple_tank_step_jac_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_step_jac_sparsity_out(casadi_int i);
int quadruple_tank_step_jac_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_step_jac_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_step_jac_SZ_ARG 3
#define quadruple_tank_step_jac_SZ_RES 4
#define quadruple_tank_step_jac_SZ_IW 0
#define quadruple_tank_step_jac_SZ_W 0
int quadruple_tank_measure(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_measure_checkout(void);
void quadruple_tank_measure_release(int mem);
void quadruple_tank_measure_incref(void);
void quadruple_tank_measure_decref(void);
casadi_int quadruple_tank_measure_n_in(void);
casadi_int quadruple_tank_measure_n_out(void);
casadi_real quadruple_tank_measure_default_in(casadi_int i);
const char* quadruple_tank_measure_name_in(casadi_int i);
const char* quadruple_tank_measure_name_out(casadi_int i);
const casadi_int* quadruple_tank_measure_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_measure_sparsity_out(casadi_int i);
int quadruple_tank_measure_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_measure_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_measure_SZ_ARG 2
#define quadruple_tank_measure_SZ_RES 2
#define quadruple_tank_measure_SZ_IW 0
#define quadruple_tank_measure_SZ_W 0
int quadruple_tank_ekf_predict(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_ekf_predict_checkout(void);
void quadruple_tank_ekf_predict_release(int mem);
void quadruple_tank_ekf_predict_incref(void);
void quadruple_tank_ekf_predict_decref(void);
casadi_int quadruple_tank_ekf_predict_n_in(void);
casadi_int quadruple_tank_ekf_predict_n_out(void);
casadi_real quadruple_tank_ekf_predict_default_in(casadi_int i);
const char* quadruple_tank_ekf_predict_name_in(casadi_int i);
const char* quadruple_tank_ekf_predict_name_out(casadi_int i);
const casadi_int* quadruple_tank_ekf_predict_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_ekf_predict_sparsity_out(casadi_int i);
int quadruple_tank_ekf_predict_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_ekf_predict_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_ekf_predict_SZ_ARG 3
#define quadruple_tank_ekf_predict_SZ_RES 5
#define quadruple_tank_ekf_predict_SZ_IW 0
#define quadruple_tank_ekf_predict_SZ_W 0
int quadruple_tank_predict_1(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_predict_1_checkout(void);
void quadruple_tank_predict_1_release(int mem);
void quadruple_tank_predict_1_incref(void);
void quadruple_tank_predict_1_decref(void);
casadi_int quadruple_tank_predict_1_n_in(void);
casadi_int quadruple_tank_predict_1_n_out(void);
casadi_real quadruple_tank_predict_1_default_in(casadi_int i);
const char* quadruple_tank_predict_1_name_in(casadi_int i);
const char* quadruple_tank_predict_1_name_out(casadi_int i);
const casadi_int* quadruple_tank_predict_1_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_predict_1_sparsity_out(casadi_int i);
int quadruple_tank_predict_1_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_predict_1_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_predict_1_SZ_ARG 3
#define quadruple_tank_predict_1_SZ_RES 2
#define quadruple_tank_predict_1_SZ_IW 0
#define quadruple_tank_predict_1_SZ_W 0
int quadruple_tank_predict_2(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_predict_2_checkout(void);
void quadruple_tank_predict_2_release(int mem);
void quadruple_tank_predict_2_incref(void);
void quadruple_tank_predict_2_decref(void);
casadi_int quadruple_tank_predict_2_n_in(void);
casadi_int quadruple_tank_predict_2_n_out(void);
casadi_real quadruple_tank_predict_2_default_in(casadi_int i);
const char* quadruple_tank_predict_2_name_in(casadi_int i);
const char* quadruple_tank_predict_2_name_out(casadi_int i);
const casadi_int* quadruple_tank_predict_2_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_predict_2_sparsity_out(casadi_int i);
int quadruple_tank_predict_2_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_predict_2_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_predict_2_SZ_ARG 3
#define quadruple_tank_predict_2_SZ_RES 2
#define quadruple_tank_predict_2_SZ_IW 0
#define quadruple_tank_predict_2_SZ_W 0
int quadruple_tank_predict_3(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_predict_3_checkout(void);
void quadruple_tank_predict_3_release(int mem);
void quadruple_tank_predict_3_incref(void);
void quadruple_tank_predict_3_decref(void);
casadi_int quadruple_tank_predict_3_n_in(void);
casadi_int quadruple_tank_predict_3_n_out(void);
casadi_real quadruple_tank_predict_3_default_in(casadi_int i);
const char* quadruple_tank_predict_3_name_in(casadi_int i);
const char* quadruple_tank_predict_3_name_out(casadi_int i);
const casadi_int* quadruple_tank_predict_3_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_predict_3_sparsity_out(casadi_int i);
int quadruple_tank_predict_3_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_predict_3_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_predict_3_SZ_ARG 3
#define quadruple_tank_predict_3_SZ_RES 2
#define quadruple_tank_predict_3_SZ_IW 0
#define quadruple_tank_predict_3_SZ_W 0
int quadruple_tank_predict_4(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_predict_4_checkout(void);
void quadruple_tank_predict_4_release(int mem);
void quadruple_tank_predict_4_incref(void);
void quadruple_tank_predict_4_decref(void);
casadi_int quadruple_tank_predict_4_n_in(void);
casadi_int quadruple_tank_predict_4_n_out(void);
casadi_real quadruple_tank_predict_4_default_in(casadi_int i);
const char* quadruple_tank_predict_4_name_in(casadi_int i);
const char* quadruple_tank_predict_4_name_out(casadi_int i);
const casadi_int* quadruple_tank_predict_4_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_predict_4_sparsity_out(casadi_int i);
int quadruple_tank_predict_4_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_predict_4_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_predict_4_SZ_ARG 3
#define quadruple_tank_predict_4_SZ_RES 2
#define quadruple_tank_predict_4_SZ_IW 0
#define quadruple_tank_predict_4_SZ_W 0
int quadruple_tank_predict_5(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int quadruple_tank_predict_5_checkout(void);
void quadruple_tank_predict_5_release(int mem);
void quadruple_tank_predict_5_incref(void);
void quadruple_tank_predict_5_decref(void);
casadi_int quadruple_tank_predict_5_n_in(void);
casadi_int quadruple_tank_predict_5_n_out(void);
casadi_real quadruple_tank_predict_5_default_in(casadi_int i);
const char* quadruple_tank_predict_5_name_in(casadi_int i);
const char* quadruple_tank_predict_5_name_out(casadi_int i);
const casadi_int* quadruple_tank_predict_5_sparsity_in(casadi_int i);
const casadi_int* quadruple_tank_predict_5_sparsity_out(casadi_int i);
int quadruple_tank_predict_5_work(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
int quadruple_tank_predict_5_work_bytes(casadi_int *sz_arg, casadi_int* sz_res, casadi_int *sz_iw, casadi_int *sz_w);
#define quadruple_tank_predict_5_SZ_ARG 3
#define quadruple_tank_predict_5_SZ_RES 2
#define quadruple_tank_predict_5_SZ_IW 0
#define quadruple_tank_predict_5_SZ_W 0
void quadruple_tank_casadi_version(int* major, int* minor, int* patch);
int quadruple_tank_casadi_int_size(void);
int quadruple_tank_casadi_real_size(void);
#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* QUADRUPLE_TANK_H */

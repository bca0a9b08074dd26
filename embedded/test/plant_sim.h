/*
 * The true plant for closed-loop tests: a double-precision wrapper around the
 * generated <model>_plant_step / <model>_plant_output (the exact ODE, never
 * the controller's model). Compiled with casadi_real = double even when the
 * controller is built in single precision.
 */
#ifndef PLANT_SIM_H
#define PLANT_SIM_H

/* x_next = true state after one sample with u held; p = all plant parameters. 0 on success. */
int plant_sim_step(const double *x, const double *u, const double *p, double *x_next);

/* True controlled outputs y and noise-free measurements m at state x. 0 on success. */
int plant_sim_output(const double *x, const double *u, double *y, double *m);

#endif /* PLANT_SIM_H */

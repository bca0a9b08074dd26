/*
 * rkctl closed loop in C: true plant, sensors, fused controller step, recording.
 *
 * Part of rkctl (rkctl/engine/engine.c, compiled once by rkctl.engine.native
 * into the library cache, keyed by a hash of this file and the flags).
 * It calls three CasADi-generated functions through their C API
 *     int f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)
 * (casadi_real = double, casadi_int = long long): the true plant's step
 * (x, u, p) -> x_next and output (x, u) -> (y, m_true) of <model>_plant.c, and
 * the fused controller step of <model>_ctrl.c. Nothing about their ports is
 * fixed here: the sizes, work sizes and the role of every controller input
 * (fed back from an output, the measurement, a constant, a per-sample stream)
 * come from Python (rkctl/engine/binding.py), read from the functions.
 *
 * One sample n, as rkctl.runner's Python loop runs it:
 *   read:   (y, m_true) = output(x, u_held); m = m_true, + noise[n] on the
 *           noisy channels, then the sensor faults in order at t[n]
 *   step:   the controller's inputs (its state from the last outputs), one call
 *   write:  u = the command output, checked finite, clipped to its bounds;
 *           x = plant_step(x, u_clipped, params[n]); u_held = u
 * Everything is recorded row n of preallocated arrays. A call runs samples
 * [begin, end) and leaves the loop's state in the run, so the next call goes on.
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef long long rk_int;
typedef int (*rk_eval)(const double **arg, double **res, rk_int *iw, double *w, int mem);

/* A CasADi function: its entry point, port sizes (nnz) and work sizes. */
typedef struct {
    rk_eval eval;
    rk_int n_in, n_out;
    const rk_int *nnz_in, *nnz_out;
    rk_int sz_arg, sz_res, sz_iw, sz_w;
} rk_function;

enum { RK_FEEDBACK = 0, RK_MEASUREMENT = 1, RK_CONSTANT = 2, RK_STREAM = 3 };
enum { RK_BIAS = 0, RK_DROPOUT = 1, RK_STUCK = 2 };
enum { RK_OK = 0, RK_NONFINITE_COMMAND = 1, RK_EVAL_FAILED = 2, RK_NO_MEMORY = 3, RK_BAD_INPUT = 4 };

/* The model: its three functions, the controller's port roles, the input bounds. */
typedef struct {
    rk_function plant_step, plant_output, control;
    const rk_int *role;    /* per control input: RK_FEEDBACK, ... */
    const rk_int *source;  /* per control input: the output it is fed from (RK_FEEDBACK) */
    rk_int command;        /* control output holding u[n] */
    const double *u_lo, *u_hi;
} rk_model;

/* One closed loop: its inputs, the state carried between calls, its records. */
typedef struct {
    rk_int begin, end, steps;
    const double *params;          /* steps x n_p: true-plant parameters at mid-sample */
    const double *noise;           /* steps x nm: sigma * v, added where noisy */
    const rk_int *noisy;           /* nm */
    const double *t;               /* steps: time of each reading [s] */
    rk_int n_faults;
    const rk_int *fault_kind, *fault_channel;
    const double *fault_start, *fault_end, *fault_bias;
    const double *const *data;     /* per control input: constant, or steps x nnz stream */
    double *x, *u_held;            /* true state, command held over the last sample */
    double *held;                  /* n_faults: value a stuck sensor holds */
    rk_int *has_held;              /* n_faults */
    double *out;                   /* 2 x (sum of nnz_out): the controller's outputs, alternating */
    rk_int current;                /* the half holding the last outputs */
    double *rec_x, *rec_y, *rec_m_true, *rec_m;
    double *rec_clip;              /* steps x nx: sub-steps at which the plant step clipped each state, or NULL */
    double *const *rec_out;        /* per control output: steps x nnz, or NULL */
    double *rec_t_ctrl;            /* steps [us], or NULL: not timed */
    rk_int done, error, error_sample;
} rk_run;

static rk_int rk_max(rk_int a, rk_int b) { return a > b ? a : b; }

static double rk_now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

static rk_int rk_total(const rk_int *nnz, rk_int n)
{
    rk_int i, s = 0;
    for (i = 0; i < n; ++i) s += nnz[i];
    return s;
}

/* One loop, samples [begin, end); the work arrays are the caller's. */
static void rk_run_one(const rk_model *md, rk_run *r, const double **arg, double **res, rk_int *iw, double *w, rk_int *off, double *uc)
{
    const rk_function *pc = &md->control;
    const rk_int nx = md->plant_step.nnz_in[0], nu = md->plant_step.nnz_in[1], np = md->plant_step.nnz_in[2];
    const rk_int ny = md->plant_output.nnz_out[0], nm = md->plant_output.nnz_out[1];
    const rk_int total = rk_total(pc->nnz_out, pc->n_out);
    double *xn = uc + nu;
    rk_int n, i, j, f;
    if (r->begin < 0 || r->end > r->steps || r->begin > r->end) { r->error = RK_BAD_INPUT; return; }
    off[0] = 0;
    for (j = 0; j < pc->n_out; ++j) off[j + 1] = off[j] + pc->nnz_out[j];
    for (n = r->begin; n < r->end; ++n) {
        double *m = r->rec_m + n * nm, *prev = r->out + r->current * total, *next = r->out + (1 - r->current) * total;
        const double tn = r->t[n];
        double t0 = 0.0, *u;
        /* read: true outputs and noise-free measurements with the held command */
        memcpy(r->rec_x + n * nx, r->x, (size_t)nx * sizeof(double));
        arg[0] = r->x; arg[1] = r->u_held;
        res[0] = r->rec_y + n * ny; res[1] = r->rec_m_true + n * nm;
        if (md->plant_output.eval(arg, res, iw, w, 0)) { r->error = RK_EVAL_FAILED; r->error_sample = n; return; }
        /* sensors: noise, then the faults in order */
        for (i = 0; i < nm; ++i) m[i] = r->noisy[i] ? r->rec_m_true[n * nm + i] + r->noise[n * nm + i] : r->rec_m_true[n * nm + i];
        for (f = 0; f < r->n_faults; ++f) {
            const rk_int c = r->fault_channel[f];
            const int active = r->fault_start[f] <= tn && tn < r->fault_end[f];
            if (r->fault_kind[f] == RK_BIAS) {
                if (active) m[c] = m[c] + r->fault_bias[f];
            } else if (r->fault_kind[f] == RK_DROPOUT) {
                if (active) m[c] = NAN;
            } else if (active) {
                if (!r->has_held[f]) { r->held[f] = m[c]; r->has_held[f] = 1; }
                m[c] = r->held[f];
            } else if (tn < r->fault_start[f]) {
                r->held[f] = m[c]; r->has_held[f] = 1;
            }
        }
        /* the controller step */
        for (i = 0; i < pc->n_in; ++i) {
            switch (md->role[i]) {
            case RK_FEEDBACK: arg[i] = prev + off[md->source[i]]; break;
            case RK_MEASUREMENT: arg[i] = m; break;
            case RK_CONSTANT: arg[i] = r->data[i]; break;
            default: arg[i] = r->data[i] + n * pc->nnz_in[i]; break;
            }
        }
        for (j = 0; j < pc->n_out; ++j) res[j] = next + off[j];
        if (r->rec_t_ctrl) t0 = rk_now_us();
        if (pc->eval(arg, res, iw, w, 0)) { r->error = RK_EVAL_FAILED; r->error_sample = n; return; }
        if (r->rec_t_ctrl) r->rec_t_ctrl[n] = rk_now_us() - t0;
        r->current = 1 - r->current;
        for (j = 0; j < pc->n_out; ++j)
            if (r->rec_out[j]) memcpy(r->rec_out[j] + n * pc->nnz_out[j], next + off[j], (size_t)pc->nnz_out[j] * sizeof(double));
        r->done = n + 1;
        /* write: the actuator saturates the command, the plant advances one sample */
        u = next + off[md->command];
        for (i = 0; i < nu; ++i) {
            double v = u[i];
            if (!isfinite(v)) { r->error = RK_NONFINITE_COMMAND; r->error_sample = n; return; }
            v = md->u_lo[i] > v ? md->u_lo[i] : v;   /* min(max(v, lo), hi) as Python evaluates it */
            uc[i] = md->u_hi[i] < v ? md->u_hi[i] : v;
        }
        arg[0] = r->x; arg[1] = uc; arg[2] = r->params + n * np;
        res[0] = xn; res[1] = r->rec_clip ? r->rec_clip + n * nx : 0;
        if (md->plant_step.eval(arg, res, iw, w, 0)) { r->error = RK_EVAL_FAILED; r->error_sample = n; return; }
        memcpy(r->x, xn, (size_t)nx * sizeof(double));
        memcpy(r->u_held, u, (size_t)nu * sizeof(double));
    }
}

/* Run `count` loops of one model, one after another; returns the number of loops that ended with an error. */
int rk_run_loops(const rk_model *md, rk_run *runs, rk_int count)
{
    const rk_function *fs[3];
    rk_int sz_arg = 0, sz_res = 0, sz_iw = 0, sz_w = 0, k, failed = 0;
    const double **arg;
    double **res, *w;
    rk_int *iw, *off;
    double *scratch;
    fs[0] = &md->plant_step; fs[1] = &md->plant_output; fs[2] = &md->control;
    for (k = 0; k < 3; ++k) {
        sz_arg = rk_max(sz_arg, rk_max(fs[k]->sz_arg, fs[k]->n_in));
        sz_res = rk_max(sz_res, rk_max(fs[k]->sz_res, fs[k]->n_out));
        sz_iw = rk_max(sz_iw, fs[k]->sz_iw);
        sz_w = rk_max(sz_w, fs[k]->sz_w);
    }
    arg = malloc((size_t)sz_arg * sizeof(*arg));
    res = malloc((size_t)sz_res * sizeof(*res));
    iw = malloc((size_t)(sz_iw + 1) * sizeof(*iw));
    w = malloc((size_t)(sz_w + 1) * sizeof(*w));
    off = malloc((size_t)(md->control.n_out + 1) * sizeof(*off));
    scratch = malloc((size_t)(md->plant_step.nnz_in[0] + md->plant_step.nnz_in[1] + 1) * sizeof(*scratch));
    for (k = 0; k < count; ++k) {
        if (!arg || !res || !iw || !w || !off || !scratch) runs[k].error = RK_NO_MEMORY;
        else rk_run_one(md, &runs[k], arg, res, iw, w, off, scratch);
        if (runs[k].error) ++failed;
    }
    free(arg); free(res); free(iw); free(w); free(off); free(scratch);
    return (int)failed;
}

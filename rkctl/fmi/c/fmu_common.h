/*
 * rkctl FMU core: the FMI 2.0 co-simulation interface shared by the plant and
 * the controller FMU (fmu_common.c, fmu_values.c, fmu_stubs.c), and the hooks each of them implements
 * (fmu_plant.c, fmu_controller.c). Hand-written, C99, no global mutable state:
 * everything an instance needs lives in its fmu_instance, allocated with the
 * environment's allocateMemory.
 *
 * The variables are flat arrays indexed by value reference (Real and Integer
 * separately). fmu_config.h, written by rkctl.fmi.export for one FMU, gives
 * their number, start values, names and kinds (FMU_KIND_*), and the offsets
 * of each group of variables (FMU_VR_*).
 *
 * Outputs are a function of the state and the current inputs: they are
 * (re)computed on the first fmi2Get* after an input or parameter changed, and
 * fmi2DoStep commits one or more samples of Ts. On every error the instance is
 * left as it was before the call (a wrong step size, a non-finite parameter,
 * ... are reported through the logger and fmi2Error, and the master may
 * correct the call and continue).
 */
#ifndef RKCTL_FMU_COMMON_H
#define RKCTL_FMU_COMMON_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "fmu_config.h"

/* What a variable is (FMU_REAL_KIND, FMU_INT_KIND): who may set it and when. */
#define FMU_KIND_INPUT 0   /* causality input: set at any time before fmi2Terminate */
#define FMU_KIND_FIXED 1   /* parameter, fixed: set before fmi2ExitInitializationMode */
#define FMU_KIND_TUNABLE 2 /* parameter, tunable: also between communication steps */
#define FMU_KIND_CALC 3    /* output or local: computed by the FMU, never set */
#define FMU_KIND_CONST 4   /* constant */

/* Modes of an instance (FMI 2.0 co-simulation state machine). */
#define FMU_MODE_INSTANTIATED 0
#define FMU_MODE_INIT 1
#define FMU_MODE_STEP 2
#define FMU_MODE_TERMINATED 3

typedef struct {
  fmi2CallbackLogger logger;
  fmi2CallbackAllocateMemory alloc;
  fmi2CallbackFreeMemory free;
  fmi2ComponentEnvironment env;
  char *name;
  int mode;           /* FMU_MODE_* */
  int log_info;       /* debug logging (fmi2OK messages) on */
  int dirty;          /* an input or parameter changed since the outputs were computed */
  double t0;          /* start time [s] (fmi2SetupExperiment) */
  unsigned long n;    /* samples of FMU_TS taken since t0 */
  fmi2Real r[FMU_NR];
  fmi2Integer i[FMU_NI_ALLOC];
  void *model;        /* fmu_model_size() bytes, owned by the model hooks; no pointers inside */
} fmu_instance;

/* Report through the environment's logger: warnings and errors always,
 * fmi2OK messages only with debug logging on. printf-style. */
void fmu_log(const fmu_instance *c, fmi2Status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* Current time t0 + n Ts [s]. */
double fmu_time(const fmu_instance *c);

/* Report that fn is not allowed in the instance's mode; returns fmi2Error. */
fmi2Status fmu_bad_mode(const fmu_instance *c, const char *fn);

/* Recompute the outputs if an input or parameter changed (initialization or step mode). */
fmi2Status fmu_refresh(fmu_instance *c);

/* NULL instance: nothing to report to, just fail. */
#define FMU_CHECK(c, fn) \
  if (!(c)) return fmi2Error

/* Name of a Real variable, for messages. */
const char *fmu_real_name(int vr);

/* ---- hooks, implemented once per FMU kind ------------------------------------ */

/* Size of the model's private state. */
size_t fmu_model_size(void);

/* fmi2ExitInitializationMode: check the parameters, set the initial state. */
fmi2Status fmu_model_init(fmu_instance *c);

/* The outputs (and locals) from the state and the current inputs, into c->r and
 * c->i; in initialization mode from the parameters and inputs. */
fmi2Status fmu_model_compute(fmu_instance *c);

/* Advance k >= 1 samples of FMU_TS with the current inputs; called after
 * fmu_model_compute, so the outputs are those of the current inputs. */
fmi2Status fmu_model_step(fmu_instance *c, unsigned long k);

/* A tunable parameter was set between steps: check and apply it (on error the
 * caller restores the previous values). */
fmi2Status fmu_model_tune(fmu_instance *c);

#endif /* RKCTL_FMU_COMMON_H */

/*
 * rkctl FMU core: the co-simulation logic shared by the plant and the
 * controller FMU and by both FMI versions (fmu_common.c, fmu_values.c), the
 * FMI API on top of it (fmu_fmi2.c for FMI 2.0, fmu_fmi3.c and
 * fmu_fmi3_stubs.c for FMI 3.0: one of them is compiled into an FMU, chosen
 * by FMU_FMI_VERSION in fmu_config.h), and the hooks each FMU kind implements
 * (fmu_plant.c, fmu_controller.c). Hand-written, C99, no global mutable state:
 * everything an instance needs lives in its fmu_instance, allocated with the
 * environment's allocateMemory (FMI 2.0) or calloc (FMI 3.0).
 *
 * The variables are flat arrays indexed by type (Real/Float64 and
 * Integer/Int32 separately). fmu_config.h, written by rkctl.fmi.export for one
 * FMU, gives their number, start values, names and kinds (FMU_KIND_*), the
 * offsets of each group of variables (FMU_VR_*), and where each type's value
 * references begin (FMU_REAL_BASE, FMU_INT_BASE: 0 in FMI 2.0, where each type
 * counts from 0; in FMI 3.0 value references are unique across types and 0 is
 * the independent variable time).
 *
 * Outputs are a function of the state and the current inputs: they are
 * (re)computed on the first get after an input or parameter changed, and
 * a step commits one or more samples of Ts. On every error the instance is
 * left as it was before the call (a wrong step size, a non-finite parameter,
 * ... are reported through the logger and an error status, and the master may
 * correct the call and continue).
 */
#ifndef RKCTL_FMU_COMMON_H
#define RKCTL_FMU_COMMON_H

#include <stddef.h>

#include "fmu_config.h"

#if FMU_FMI_VERSION == 3
#include "fmi3Functions.h"
typedef fmi3Status fmu_status;
typedef fmi3Float64 fmu_real;
typedef fmi3Int32 fmu_int;
typedef fmi3ValueReference fmu_vr;
#define FMU_OK fmi3OK
#define FMU_WARNING fmi3Warning
#define FMU_DISCARD fmi3Discard
#define FMU_ERROR fmi3Error
#define FMU_API(fn) "fmi3" fn /* an API function's name, for messages */
#define FMU_GET_REAL "fmi3GetFloat64"
#define FMU_SET_REAL "fmi3SetFloat64"
#define FMU_REAL_TYPE "Float64"
#define FMU_INT_TYPE "Int32"
#else
#include "fmi2Functions.h"
typedef fmi2Status fmu_status;
typedef fmi2Real fmu_real;
typedef fmi2Integer fmu_int;
typedef fmi2ValueReference fmu_vr;
#define FMU_OK fmi2OK
#define FMU_WARNING fmi2Warning
#define FMU_DISCARD fmi2Discard
#define FMU_ERROR fmi2Error
#define FMU_API(fn) "fmi2" fn
#define FMU_GET_REAL "fmi2GetReal"
#define FMU_SET_REAL "fmi2SetReal"
#define FMU_REAL_TYPE "Real"
#define FMU_INT_TYPE "Integer"
#endif

/* The environment's callbacks. */
typedef struct {
#if FMU_FMI_VERSION == 3
  fmi3LogMessageCallback logger;
  fmi3InstanceEnvironment env;
#else
  fmi2CallbackLogger logger;
  fmi2ComponentEnvironment env;
#endif
  void *(*alloc)(size_t, size_t); /* calloc semantics */
  void (*free)(void *);
} fmu_env;

/* What a variable is (FMU_REAL_KIND, FMU_INT_KIND): who may set it and when. */
#define FMU_KIND_INPUT 0   /* causality input: set at any time before terminate */
#define FMU_KIND_FIXED 1   /* parameter, fixed: set before initialization mode ends */
#define FMU_KIND_TUNABLE 2 /* parameter, tunable: also between communication steps */
#define FMU_KIND_CALC 3    /* output or local: computed by the FMU, never set */
#define FMU_KIND_CONST 4   /* constant */

/* Modes of an instance (the co-simulation state machine, without event mode). */
#define FMU_MODE_INSTANTIATED 0
#define FMU_MODE_INIT 1
#define FMU_MODE_STEP 2
#define FMU_MODE_TERMINATED 3

typedef struct {
  fmu_env cb;
  char *name;
  int mode;           /* FMU_MODE_* */
  int log_info;       /* debug logging (OK messages) on */
  int dirty;          /* an input or parameter changed since the outputs were computed */
  double t0;          /* start time [s] (fmi2SetupExperiment, fmi3EnterInitializationMode) */
  unsigned long n;    /* samples of FMU_TS taken since t0 */
  fmu_real r[FMU_NR];
  fmu_int i[FMU_NI_ALLOC];
  void *model;        /* fmu_model_size() bytes, owned by the model hooks; no pointers inside */
} fmu_instance;

/* Report through the environment's logger: warnings and errors always,
 * OK messages only with debug logging on. printf-style. */
void fmu_log(const fmu_instance *c, fmu_status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* Current time t0 + n Ts [s]. */
double fmu_time(const fmu_instance *c);

/* Report that fn is not allowed in the instance's mode; returns FMU_ERROR. */
fmu_status fmu_bad_mode(const fmu_instance *c, const char *fn);

/* Recompute the outputs if an input or parameter changed (initialization or step mode). */
fmu_status fmu_refresh(fmu_instance *c);

/* NULL instance: nothing to report to, just fail. */
#define FMU_CHECK(c, fn) \
  if (!(c)) return FMU_ERROR

/* ---- the core, called by the API of one FMI version (fmu_fmi2.c, fmu_fmi3.c) ---- */

/* A new instance in mode instantiated, or NULL (allocation failed, wrong token: logged). */
fmu_instance *fmu_new(const fmu_env *cb, const char *name, const char *token, int logging_on);
void fmu_delete(fmu_instance *c);
fmu_status fmu_debug_logging(fmu_instance *c, int logging_on, size_t n, const char *const categories[]);
fmu_status fmu_start_time(fmu_instance *c, const char *fn, double start_time);
fmu_status fmu_enter_init(fmu_instance *c, const char *fn);
fmu_status fmu_exit_init(fmu_instance *c, const char *fn);
fmu_status fmu_terminate(fmu_instance *c, const char *fn);
void fmu_reset(fmu_instance *c);
fmu_status fmu_do_step(fmu_instance *c, const char *fn, double t, double h);

/* Get and set by value reference (FMU_REAL_BASE, FMU_INT_BASE: see the top). */
fmu_status fmu_get_reals(fmu_instance *c, const char *fn, const fmu_vr vr[], size_t nvr, fmu_real value[]);
fmu_status fmu_get_ints(fmu_instance *c, const char *fn, const fmu_vr vr[], size_t nvr, fmu_int value[]);
fmu_status fmu_set_reals(fmu_instance *c, const char *fn, const fmu_vr vr[], size_t nvr, const fmu_real value[]);
fmu_status fmu_set_ints(fmu_instance *c, const char *fn, const fmu_vr vr[], size_t nvr, const fmu_int value[]);
/* A type without variables: nvr = 0 is fine, anything else an error. */
fmu_status fmu_no_variables(fmu_instance *c, const char *fn, size_t nvr, const char *type);

/* Name of a Real variable, for messages. */
const char *fmu_real_name(int vr);

/* ---- hooks, implemented once per FMU kind ------------------------------------ */

/* Size of the model's private state. */
size_t fmu_model_size(void);

/* Leaving initialization mode: check the parameters, set the initial state. */
fmu_status fmu_model_init(fmu_instance *c);

/* The outputs (and locals) from the state and the current inputs, into c->r and
 * c->i; in initialization mode from the parameters and inputs. */
fmu_status fmu_model_compute(fmu_instance *c);

/* Advance k >= 1 samples of FMU_TS with the current inputs; called after
 * fmu_model_compute, so the outputs are those of the current inputs. */
fmu_status fmu_model_step(fmu_instance *c, unsigned long k);

/* A tunable parameter was set between steps: check and apply it (on error the
 * caller restores the previous values). */
fmu_status fmu_model_tune(fmu_instance *c);

#endif /* RKCTL_FMU_COMMON_H */

/*
 * rkctl FMU core: the FMI 2.0 co-simulation functions (see fmu_common.h).
 * Hand-written; C99; builds warning-free with -std=c99 -Wall -Wextra -Werror -pedantic.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmu_common.h"

static const fmi2Real REAL_START[FMU_NR] = FMU_REAL_START;
static const unsigned char REAL_KIND[FMU_NR] = FMU_REAL_KIND;
static const unsigned char REAL_FINITE[FMU_NR] = FMU_REAL_FINITE; /* 1: reject non-finite values */
static const char *const REAL_NAME[FMU_NR] = FMU_REAL_NAMES;
static const fmi2Integer INT_START[FMU_NI_ALLOC] = FMU_INT_START;
static const unsigned char INT_KIND[FMU_NI_ALLOC] = FMU_INT_KIND;
static const char *const INT_NAME[FMU_NI_ALLOC] = FMU_INT_NAMES;
static const char *const MODE_NAME[] = {"instantiated", "initialization mode", "step mode", "terminated"};

#define CHECK_INSTANCE(c, fn) \
  if (!(c)) return fmi2Error

void fmu_log(const fmu_instance *c, fmi2Status status, const char *fmt, ...) {
  char msg[768];
  va_list ap;
  if (!c || !c->logger || (status == fmi2OK && !c->log_info)) return;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  c->logger(c->env, c->name, status,
            status >= fmi2Error ? "logStatusError" : status == fmi2OK ? "logAll" : "logStatusWarning", "%s", msg);
}

double fmu_time(const fmu_instance *c) { return c->t0 + (double)c->n * FMU_TS; }

const char *fmu_real_name(int vr) { return vr >= 0 && vr < FMU_NR ? REAL_NAME[vr] : "?"; }

static fmi2Status bad_mode(const fmu_instance *c, const char *fn) {
  fmu_log(c, fmi2Error, "%s: not allowed when the instance is %s", fn, MODE_NAME[c->mode]);
  return fmi2Error;
}

static void set_defaults(fmu_instance *c) {
  memcpy(c->r, REAL_START, sizeof c->r);
  memcpy(c->i, INT_START, sizeof c->i);
  memset(c->model, 0, fmu_model_size());
  c->mode = FMU_MODE_INSTANTIATED;
  c->dirty = 1;
  c->t0 = 0;
  c->n = 0;
}

/* ---- creation, destruction, set-up ------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  fmu_instance *c;
  size_t len;
  (void)fmuResourceLocation;
  (void)visible;
  if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
  c = (fmu_instance *)functions->allocateMemory(1, sizeof(fmu_instance));
  if (!c) return NULL;
  c->logger = functions->logger;
  c->alloc = functions->allocateMemory;
  c->free = functions->freeMemory;
  c->env = functions->componentEnvironment;
  c->log_info = loggingOn ? 1 : 0;
  if (!instanceName) instanceName = FMU_MODEL_IDENTIFIER;
  len = strlen(instanceName);
  c->name = (char *)c->alloc(len + 1, 1);
  c->model = c->alloc(1, fmu_model_size());
  if (!c->name || !c->model) {
    if (c->name) c->free(c->name);
    if (c->model) c->free(c->model);
    c->free(c);
    return NULL;
  }
  memcpy(c->name, instanceName, len + 1);
  if (fmuType != fmi2CoSimulation) {
    fmu_log(c, fmi2Error, "fmi2Instantiate: %s is a co-simulation FMU only (no model exchange)", FMU_MODEL_IDENTIFIER);
    c->free(c->name);
    c->free(c->model);
    c->free(c);
    return NULL;
  }
  if (!fmuGUID || strcmp(fmuGUID, FMU_GUID) != 0) {
    fmu_log(c, fmi2Error, "fmi2Instantiate: GUID %s does not match this binary's %s (modelDescription.xml and binary "
            "come from different exports)", fmuGUID ? fmuGUID : "(null)", FMU_GUID);
    c->free(c->name);
    c->free(c->model);
    c->free(c);
    return NULL;
  }
  set_defaults(c);
  fmu_log(c, fmi2OK, "fmi2Instantiate: %s", FMU_MODEL_IDENTIFIER);
  return c;
}

void fmi2FreeInstance(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  fmi2CallbackFreeMemory release;
  if (!c) return;
  release = c->free;
  release(c->name);
  release(c->model);
  release(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  fmu_instance *c = (fmu_instance *)comp;
  size_t k;
  CHECK_INSTANCE(c, "fmi2SetDebugLogging");
  for (k = 0; k < nCategories; ++k) {
    const char *cat = categories ? categories[k] : NULL;
    if (!cat || (strcmp(cat, "logAll") && strcmp(cat, "logStatusWarning") && strcmp(cat, "logStatusError"))) {
      fmu_log(c, fmi2Error, "fmi2SetDebugLogging: unknown log category %s (logAll, logStatusWarning, logStatusError)",
              cat ? cat : "(null)");
      return fmi2Error;
    }
  }
  c->log_info = loggingOn ? 1 : 0;
  return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  fmu_instance *c = (fmu_instance *)comp;
  (void)toleranceDefined;
  (void)tolerance;
  (void)stopTimeDefined;
  (void)stopTime;
  CHECK_INSTANCE(c, "fmi2SetupExperiment");
  if (c->mode != FMU_MODE_INSTANTIATED) return bad_mode(c, "fmi2SetupExperiment");
  if (!isfinite(startTime)) {
    fmu_log(c, fmi2Error, "fmi2SetupExperiment: start time must be finite [s], got %g", startTime);
    return fmi2Error;
  }
  c->t0 = startTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  CHECK_INSTANCE(c, "fmi2EnterInitializationMode");
  if (c->mode != FMU_MODE_INSTANTIATED) return bad_mode(c, "fmi2EnterInitializationMode");
  c->mode = FMU_MODE_INIT;
  c->dirty = 1;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  fmi2Status st;
  CHECK_INSTANCE(c, "fmi2ExitInitializationMode");
  if (c->mode != FMU_MODE_INIT) return bad_mode(c, "fmi2ExitInitializationMode");
  st = fmu_model_init(c);
  if (st > fmi2Warning) return st; /* still in initialization mode: parameters may be corrected */
  c->mode = FMU_MODE_STEP;
  c->n = 0;
  c->dirty = 1;
  return st;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  CHECK_INSTANCE(c, "fmi2Terminate");
  if (c->mode != FMU_MODE_STEP && c->mode != FMU_MODE_INIT) return bad_mode(c, "fmi2Terminate");
  c->mode = FMU_MODE_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  CHECK_INSTANCE(c, "fmi2Reset");
  set_defaults(c);
  return fmi2OK;
}

/* ---- getting and setting values ---------------------------------------------- */

static fmi2Status refresh(fmu_instance *c) {
  fmi2Status st;
  if (!c->dirty || (c->mode != FMU_MODE_INIT && c->mode != FMU_MODE_STEP)) return fmi2OK;
  st = fmu_model_compute(c);
  if (st <= fmi2Warning) c->dirty = 0;
  return st;
}

static int bad_vr(const fmu_instance *c, const char *fn, fmi2ValueReference vr, unsigned n, const char *type) {
  if (vr < n) return 0;
  fmu_log(c, fmi2Error, "%s: no %s variable has value reference %u", fn, type, (unsigned)vr);
  return 1;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  fmu_instance *c = (fmu_instance *)comp;
  size_t k;
  fmi2Status st = fmi2OK;
  CHECK_INSTANCE(c, "fmi2GetReal");
  if (nvr > 0 && (!vr || !value)) return fmi2Error;
  for (k = 0; k < nvr; ++k) {
    if (bad_vr(c, "fmi2GetReal", vr[k], FMU_NR, "Real")) return fmi2Error;
    if (REAL_KIND[vr[k]] == FMU_KIND_CALC) st = refresh(c);
    if (st > fmi2Warning) return st;
  }
  for (k = 0; k < nvr; ++k) value[k] = c->r[vr[k]];
  return st;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  fmu_instance *c = (fmu_instance *)comp;
  size_t k;
  fmi2Status st = fmi2OK;
  CHECK_INSTANCE(c, "fmi2GetInteger");
  if (nvr > 0 && (!vr || !value)) return fmi2Error;
  for (k = 0; k < nvr; ++k) {
    if (bad_vr(c, "fmi2GetInteger", vr[k], FMU_NI, "Integer")) return fmi2Error;
    if (INT_KIND[vr[k]] == FMU_KIND_CALC) st = refresh(c);
    if (st > fmi2Warning) return st;
  }
  for (k = 0; k < nvr; ++k) value[k] = c->i[vr[k]];
  return st;
}

/* Whether a variable of this kind may be set now; logs why not. */
static int settable(const fmu_instance *c, const char *fn, int kind, const char *name) {
  if (c->mode == FMU_MODE_TERMINATED) {
    bad_mode(c, fn);
    return 0;
  }
  if (kind == FMU_KIND_CALC || kind == FMU_KIND_CONST) {
    fmu_log(c, fmi2Error, "%s: %s is %s and cannot be set", fn, name, kind == FMU_KIND_CALC ? "computed by the FMU" : "a constant");
    return 0;
  }
  if (kind == FMU_KIND_FIXED && c->mode == FMU_MODE_STEP) {
    fmu_log(c, fmi2Error, "%s: %s is a fixed parameter: set it before fmi2ExitInitializationMode (or call fmi2Reset)", fn, name);
    return 0;
  }
  return 1;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
  fmu_instance *c = (fmu_instance *)comp;
  fmi2Real saved[FMU_NR];
  size_t k;
  int tuned = 0;
  CHECK_INSTANCE(c, "fmi2SetReal");
  if (nvr > 0 && (!vr || !value)) return fmi2Error;
  for (k = 0; k < nvr; ++k) { /* check everything first: a failed call changes nothing */
    if (bad_vr(c, "fmi2SetReal", vr[k], FMU_NR, "Real")) return fmi2Error;
    if (!settable(c, "fmi2SetReal", REAL_KIND[vr[k]], REAL_NAME[vr[k]])) return fmi2Error;
    if (REAL_FINITE[vr[k]] && !isfinite(value[k])) {
      fmu_log(c, fmi2Error, "fmi2SetReal: %s must be a finite number, got %g", REAL_NAME[vr[k]], value[k]);
      return fmi2Error;
    }
    if (REAL_KIND[vr[k]] == FMU_KIND_TUNABLE && c->mode == FMU_MODE_STEP) tuned = 1;
  }
  if (tuned) memcpy(saved, c->r, sizeof saved);
  for (k = 0; k < nvr; ++k) c->r[vr[k]] = value[k];
  if (tuned) {
    fmi2Status st = fmu_model_tune(c);
    if (st > fmi2Warning) {
      memcpy(c->r, saved, sizeof saved);
      return st;
    }
  }
  if (nvr > 0) c->dirty = 1;
  return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
  fmu_instance *c = (fmu_instance *)comp;
  size_t k;
  CHECK_INSTANCE(c, "fmi2SetInteger");
  if (nvr > 0 && (!vr || !value)) return fmi2Error;
  for (k = 0; k < nvr; ++k) {
    if (bad_vr(c, "fmi2SetInteger", vr[k], FMU_NI, "Integer")) return fmi2Error;
    if (!settable(c, "fmi2SetInteger", INT_KIND[vr[k]], INT_NAME[vr[k]])) return fmi2Error;
    if (INT_KIND[vr[k]] != FMU_KIND_INPUT) { /* no Integer parameters */
      fmu_log(c, fmi2Error, "fmi2SetInteger: %s cannot be set", INT_NAME[vr[k]]);
      return fmi2Error;
    }
  }
  for (k = 0; k < nvr; ++k) c->i[vr[k]] = value[k];
  if (nvr > 0) c->dirty = 1;
  return fmi2OK;
}

static fmi2Status no_variables(fmu_instance *c, const char *fn, size_t nvr, const char *type) {
  CHECK_INSTANCE(c, fn);
  if (nvr == 0) return fmi2OK;
  fmu_log(c, fmi2Error, "%s: this FMU has no %s variables", fn, type);
  return fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  (void)vr;
  (void)value;
  return no_variables((fmu_instance *)comp, "fmi2GetBoolean", nvr, "Boolean");
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
  (void)vr;
  (void)value;
  return no_variables((fmu_instance *)comp, "fmi2GetString", nvr, "String");
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
  (void)vr;
  (void)value;
  return no_variables((fmu_instance *)comp, "fmi2SetBoolean", nvr, "Boolean");
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
  (void)vr;
  (void)value;
  return no_variables((fmu_instance *)comp, "fmi2SetString", nvr, "String");
}

/* ---- stepping ------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  fmu_instance *c = (fmu_instance *)comp;
  double now, k_real, tol = 1e-6 * FMU_TS;
  unsigned long k;
  fmi2Status st;
  (void)noSetFMUStatePriorToCurrentPoint;
  CHECK_INSTANCE(c, "fmi2DoStep");
  if (c->mode != FMU_MODE_STEP) return bad_mode(c, "fmi2DoStep");
  now = fmu_time(c);
  if (!(fabs(currentCommunicationPoint - now) <= tol * (1.0 + fabs(now) / FMU_TS))) {
    fmu_log(c, fmi2Error, "fmi2DoStep: currentCommunicationPoint = %.17g s, but the FMU is at t = %.17g s", currentCommunicationPoint, now);
    return fmi2Error;
  }
  k_real = floor(communicationStepSize / FMU_TS + 0.5);
  if (!(k_real >= 1 && fabs(communicationStepSize - k_real * FMU_TS) <= tol * k_real && k_real <= 4294967295.0)) {
    fmu_log(c, fmi2Error, "fmi2DoStep: communication step %.17g s is not %s of the sample time Ts = %.17g s",
            communicationStepSize, FMU_MAX_SAMPLES_PER_STEP == 1 ? "exactly one" : "a whole positive multiple", FMU_TS);
    return fmi2Error;
  }
  k = (unsigned long)k_real;
  if (FMU_MAX_SAMPLES_PER_STEP > 0 && k > FMU_MAX_SAMPLES_PER_STEP) {
    fmu_log(c, fmi2Error, "fmi2DoStep: communication step %.17g s is %lu samples; this FMU takes one sample of Ts = %.17g s per step",
            communicationStepSize, k, FMU_TS);
    return fmi2Error;
  }
  st = refresh(c);
  if (st > fmi2Warning) return st;
  st = fmu_model_step(c, k);
  if (st > fmi2Warning) return st;
  c->n += k;
  c->dirty = 1;
  return st;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  CHECK_INSTANCE(c, "fmi2CancelStep");
  fmu_log(c, fmi2Error, "fmi2CancelStep: fmi2DoStep is synchronous, there is nothing to cancel");
  return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
  (void)s;
  (void)value;
  CHECK_INSTANCE(comp, "fmi2GetStatus");
  return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
  fmu_instance *c = (fmu_instance *)comp;
  CHECK_INSTANCE(c, "fmi2GetRealStatus");
  if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
  *value = fmu_time(c);
  return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
  (void)s;
  (void)value;
  CHECK_INSTANCE(comp, "fmi2GetIntegerStatus");
  return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
  CHECK_INSTANCE(comp, "fmi2GetBooleanStatus");
  if (s != fmi2Terminated || !value) return fmi2Discard;
  *value = fmi2False;
  return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
  (void)s;
  (void)value;
  CHECK_INSTANCE(comp, "fmi2GetStringStatus");
  return fmi2Discard;
}

/* ---- capabilities this FMU does not have (modelDescription.xml says so) ---------- */

static fmi2Status unsupported(fmi2Component comp, const char *fn, const char *flag) {
  fmu_instance *c = (fmu_instance *)comp;
  CHECK_INSTANCE(c, fn);
  fmu_log(c, fmi2Error, "%s: not supported (%s = false in modelDescription.xml)", fn, flag);
  return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
  (void)vr;
  (void)nvr;
  (void)order;
  (void)value;
  return unsupported(comp, "fmi2SetRealInputDerivatives", "canInterpolateInputs");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
  (void)vr;
  (void)nvr;
  (void)order;
  (void)value;
  return unsupported(comp, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder > 0");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
  (void)vUnknown_ref;
  (void)nUnknown;
  (void)vKnown_ref;
  (void)nKnown;
  (void)dvKnown;
  (void)dvUnknown;
  return unsupported(comp, "fmi2GetDirectionalDerivative", "providesDirectionalDerivative");
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
  (void)state;
  return unsupported(comp, "fmi2GetFMUstate", "canGetAndSetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
  (void)state;
  return unsupported(comp, "fmi2SetFMUstate", "canGetAndSetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
  (void)state;
  return unsupported(comp, "fmi2FreeFMUstate", "canGetAndSetFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
  (void)state;
  (void)size;
  return unsupported(comp, "fmi2SerializedFMUstateSize", "canSerializeFMUstate");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte serializedState[], size_t size) {
  (void)state;
  (void)serializedState;
  (void)size;
  return unsupported(comp, "fmi2SerializeFMUstate", "canSerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *state) {
  (void)serializedState;
  (void)size;
  (void)state;
  return unsupported(comp, "fmi2DeSerializeFMUstate", "canSerializeFMUstate");
}

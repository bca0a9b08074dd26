/*
 * rkctl FMU core: lifecycle, logging and fmi2DoStep (see fmu_common.h); the
 * getters and setters are in fmu_values.c, status queries and the functions of
 * capabilities this FMU does not have in fmu_stubs.c.
 * Hand-written; C99; builds warning-free with -std=c99 -Wall -Wextra -Werror -pedantic.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmu_common.h"

static const fmi2Real REAL_START[FMU_NR] = FMU_REAL_START;
static const fmi2Integer INT_START[FMU_NI_ALLOC] = FMU_INT_START;
static const char *const MODE_NAME[] = {"instantiated", "initialization mode", "step mode", "terminated"};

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

fmi2Status fmu_bad_mode(const fmu_instance *c, const char *fn) {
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
  FMU_CHECK(c, "fmi2SetDebugLogging");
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
  FMU_CHECK(c, "fmi2SetupExperiment");
  if (c->mode != FMU_MODE_INSTANTIATED) return fmu_bad_mode(c, "fmi2SetupExperiment");
  if (!isfinite(startTime)) {
    fmu_log(c, fmi2Error, "fmi2SetupExperiment: start time must be finite [s], got %g", startTime);
    return fmi2Error;
  }
  c->t0 = startTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  FMU_CHECK(c, "fmi2EnterInitializationMode");
  if (c->mode != FMU_MODE_INSTANTIATED) return fmu_bad_mode(c, "fmi2EnterInitializationMode");
  c->mode = FMU_MODE_INIT;
  c->dirty = 1;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  fmi2Status st;
  FMU_CHECK(c, "fmi2ExitInitializationMode");
  if (c->mode != FMU_MODE_INIT) return fmu_bad_mode(c, "fmi2ExitInitializationMode");
  st = fmu_model_init(c);
  if (st > fmi2Warning) return st; /* still in initialization mode: parameters may be corrected */
  c->mode = FMU_MODE_STEP;
  c->n = 0;
  c->dirty = 1;
  return st;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  FMU_CHECK(c, "fmi2Terminate");
  if (c->mode != FMU_MODE_STEP && c->mode != FMU_MODE_INIT) return fmu_bad_mode(c, "fmi2Terminate");
  c->mode = FMU_MODE_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  FMU_CHECK(c, "fmi2Reset");
  set_defaults(c);
  return fmi2OK;
}
/* ---- stepping ------------------------------------------------------------------ */

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  fmu_instance *c = (fmu_instance *)comp;
  double now, k_real, tol = 1e-6 * FMU_TS;
  unsigned long k;
  fmi2Status st;
  (void)noSetFMUStatePriorToCurrentPoint;
  FMU_CHECK(c, "fmi2DoStep");
  if (c->mode != FMU_MODE_STEP) return fmu_bad_mode(c, "fmi2DoStep");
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
  st = fmu_refresh(c);
  if (st > fmi2Warning) return st;
  st = fmu_model_step(c, k);
  if (st > fmi2Warning) return st;
  c->n += k;
  c->dirty = 1;
  return st;
}

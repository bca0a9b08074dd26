/*
 * rkctl FMU core: lifecycle, logging and the communication step (see
 * fmu_common.h), for both FMI versions; the getters and setters are in
 * fmu_values.c, the API functions of one FMI version in fmu_fmi2.c or
 * fmu_fmi3.c. Hand-written; C99; builds warning-free with
 * -std=c99 -Wall -Wextra -Werror -pedantic.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmu_common.h"

static const fmu_real REAL_START[FMU_NR] = FMU_REAL_START;
static const fmu_int INT_START[FMU_NI_ALLOC] = FMU_INT_START;
static const char *const MODE_NAME[] = {"instantiated", "initialization mode", "step mode", "terminated"};

void fmu_log(const fmu_instance *c, fmu_status status, const char *fmt, ...) {
  char msg[768];
  const char *category;
  va_list ap;
  if (!c || !c->cb.logger || (status == FMU_OK && !c->log_info)) return;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  category = status >= FMU_ERROR ? "logStatusError" : status == FMU_OK ? "logAll" : "logStatusWarning";
#if FMU_FMI_VERSION == 3
  c->cb.logger(c->cb.env, status, category, msg);
#else
  c->cb.logger(c->cb.env, c->name, status, category, "%s", msg);
#endif
}

double fmu_time(const fmu_instance *c) { return c->t0 + (double)c->n * FMU_TS; }

fmu_status fmu_bad_mode(const fmu_instance *c, const char *fn) {
  fmu_log(c, FMU_ERROR, "%s: not allowed when the instance is %s", fn, MODE_NAME[c->mode]);
  return FMU_ERROR;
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

fmu_instance *fmu_new(const fmu_env *cb, const char *name, const char *token, int logging_on) {
  fmu_instance *c;
  size_t len;
  c = (fmu_instance *)cb->alloc(1, sizeof(fmu_instance));
  if (!c) return NULL;
  c->cb = *cb;
  c->log_info = logging_on ? 1 : 0;
  if (!name) name = FMU_MODEL_IDENTIFIER;
  len = strlen(name);
  c->name = (char *)cb->alloc(len + 1, 1);
  c->model = cb->alloc(1, fmu_model_size());
  if (!c->name || !c->model) {
    fmu_delete(c);
    return NULL;
  }
  memcpy(c->name, name, len + 1);
  if (!token || strcmp(token, FMU_GUID) != 0) {
    fmu_log(c, FMU_ERROR, "%s: %s %s does not match this binary's %s (modelDescription.xml and binary come from "
            "different exports)", FMU_FMI_VERSION == 3 ? "fmi3InstantiateCoSimulation" : "fmi2Instantiate",
            FMU_FMI_VERSION == 3 ? "instantiationToken" : "GUID", token ? token : "(null)", FMU_GUID);
    fmu_delete(c);
    return NULL;
  }
  set_defaults(c);
  fmu_log(c, FMU_OK, "instantiated %s", FMU_MODEL_IDENTIFIER);
  return c;
}

void fmu_delete(fmu_instance *c) {
  void (*release)(void *);
  if (!c) return;
  release = c->cb.free;
  if (c->name) release(c->name);
  if (c->model) release(c->model);
  release(c);
}

fmu_status fmu_debug_logging(fmu_instance *c, int logging_on, size_t n, const char *const categories[]) {
  size_t k;
  for (k = 0; k < n; ++k) {
    const char *cat = categories ? categories[k] : NULL;
    if (!cat || (strcmp(cat, "logAll") && strcmp(cat, "logStatusWarning") && strcmp(cat, "logStatusError"))) {
      fmu_log(c, FMU_ERROR, "%s: unknown log category %s (logAll, logStatusWarning, logStatusError)", FMU_API("SetDebugLogging"),
              cat ? cat : "(null)");
      return FMU_ERROR;
    }
  }
  c->log_info = logging_on ? 1 : 0;
  return FMU_OK;
}

fmu_status fmu_start_time(fmu_instance *c, const char *fn, double start_time) {
  if (c->mode != FMU_MODE_INSTANTIATED) return fmu_bad_mode(c, fn);
  if (!isfinite(start_time)) {
    fmu_log(c, FMU_ERROR, "%s: start time must be finite [s], got %g", fn, start_time);
    return FMU_ERROR;
  }
  c->t0 = start_time;
  return FMU_OK;
}

fmu_status fmu_enter_init(fmu_instance *c, const char *fn) {
  if (c->mode != FMU_MODE_INSTANTIATED) return fmu_bad_mode(c, fn);
  c->mode = FMU_MODE_INIT;
  c->dirty = 1;
  return FMU_OK;
}

fmu_status fmu_exit_init(fmu_instance *c, const char *fn) {
  fmu_status st;
  if (c->mode != FMU_MODE_INIT) return fmu_bad_mode(c, fn);
  st = fmu_model_init(c);
  if (st > FMU_WARNING) return st; /* still in initialization mode: parameters may be corrected */
  c->mode = FMU_MODE_STEP;
  c->n = 0;
  c->dirty = 1;
  return st;
}

fmu_status fmu_terminate(fmu_instance *c, const char *fn) {
  if (c->mode != FMU_MODE_STEP && c->mode != FMU_MODE_INIT) return fmu_bad_mode(c, fn);
  c->mode = FMU_MODE_TERMINATED;
  return FMU_OK;
}

void fmu_reset(fmu_instance *c) { set_defaults(c); }

/* ---- stepping ------------------------------------------------------------------ */

fmu_status fmu_do_step(fmu_instance *c, const char *fn, double t, double h) {
  double now, k_real, tol = 1e-6 * FMU_TS;
  unsigned long k;
  fmu_status st;
  if (c->mode != FMU_MODE_STEP) return fmu_bad_mode(c, fn);
  now = fmu_time(c);
  if (!(fabs(t - now) <= tol * (1.0 + fabs(now) / FMU_TS))) {
    fmu_log(c, FMU_ERROR, "%s: currentCommunicationPoint = %.17g s, but the FMU is at t = %.17g s", fn, t, now);
    return FMU_ERROR;
  }
  k_real = floor(h / FMU_TS + 0.5);
  if (!(k_real >= 1 && fabs(h - k_real * FMU_TS) <= tol * k_real && k_real <= 4294967295.0)) {
    fmu_log(c, FMU_ERROR, "%s: communication step %.17g s is not %s of the sample time Ts = %.17g s", fn, h,
            FMU_MAX_SAMPLES_PER_STEP == 1 ? "exactly one" : "a whole positive multiple", FMU_TS);
    return FMU_ERROR;
  }
  k = (unsigned long)k_real;
  if (FMU_MAX_SAMPLES_PER_STEP > 0 && k > FMU_MAX_SAMPLES_PER_STEP) {
    fmu_log(c, FMU_ERROR, "%s: communication step %.17g s is %lu samples; this FMU takes one sample of Ts = %.17g s per step",
            fn, h, k, FMU_TS);
    return FMU_ERROR;
  }
  st = fmu_refresh(c);
  if (st > FMU_WARNING) return st;
  st = fmu_model_step(c, k);
  if (st > FMU_WARNING) return st;
  c->n += k;
  c->dirty = 1;
  return st;
}

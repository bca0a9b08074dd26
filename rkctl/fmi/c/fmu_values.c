/*
 * rkctl FMU core: getting and setting variable values (see fmu_common.h).
 * Hand-written; C99.
 */
#include <math.h>
#include <string.h>

#include "fmu_common.h"

static const unsigned char REAL_KIND[FMU_NR] = FMU_REAL_KIND;
static const unsigned char REAL_FINITE[FMU_NR] = FMU_REAL_FINITE; /* 1: reject non-finite values */
static const char *const REAL_NAME[FMU_NR] = FMU_REAL_NAMES;
static const unsigned char INT_KIND[FMU_NI_ALLOC] = FMU_INT_KIND;
static const char *const INT_NAME[FMU_NI_ALLOC] = FMU_INT_NAMES;

const char *fmu_real_name(int vr) { return vr >= 0 && vr < FMU_NR ? REAL_NAME[vr] : "?"; }

fmi2Status fmu_refresh(fmu_instance *c) {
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
  FMU_CHECK(c, "fmi2GetReal");
  if (nvr > 0 && (!vr || !value)) return fmi2Error;
  for (k = 0; k < nvr; ++k) {
    if (bad_vr(c, "fmi2GetReal", vr[k], FMU_NR, "Real")) return fmi2Error;
    if (REAL_KIND[vr[k]] == FMU_KIND_CALC) st = fmu_refresh(c);
    if (st > fmi2Warning) return st;
  }
  for (k = 0; k < nvr; ++k) value[k] = c->r[vr[k]];
  return st;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  fmu_instance *c = (fmu_instance *)comp;
  size_t k;
  fmi2Status st = fmi2OK;
  FMU_CHECK(c, "fmi2GetInteger");
  if (nvr > 0 && (!vr || !value)) return fmi2Error;
  for (k = 0; k < nvr; ++k) {
    if (bad_vr(c, "fmi2GetInteger", vr[k], FMU_NI, "Integer")) return fmi2Error;
    if (INT_KIND[vr[k]] == FMU_KIND_CALC) st = fmu_refresh(c);
    if (st > fmi2Warning) return st;
  }
  for (k = 0; k < nvr; ++k) value[k] = c->i[vr[k]];
  return st;
}

/* Whether a variable of this kind may be set now; logs why not. */
static int settable(const fmu_instance *c, const char *fn, int kind, const char *name) {
  if (c->mode == FMU_MODE_TERMINATED) {
    fmu_bad_mode(c, fn);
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
  FMU_CHECK(c, "fmi2SetReal");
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
  FMU_CHECK(c, "fmi2SetInteger");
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
  FMU_CHECK(c, fn);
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

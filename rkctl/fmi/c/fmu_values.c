/*
 * rkctl FMU core: getting and setting variable values (see fmu_common.h), for
 * both FMI versions: value references arrive as the API got them and are
 * mapped to the arrays here (FMU_REAL_BASE, FMU_INT_BASE).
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

fmu_status fmu_refresh(fmu_instance *c) {
  fmu_status st;
  if (!c->dirty || (c->mode != FMU_MODE_INIT && c->mode != FMU_MODE_STEP)) return FMU_OK;
  st = fmu_model_compute(c);
  if (st <= FMU_WARNING) c->dirty = 0;
  return st;
}

/* The array index of value reference vr of a type whose references start at base, or -1 (logged). */
static long index_of(const fmu_instance *c, const char *fn, fmu_vr vr, unsigned long base, unsigned long n, const char *type) {
  if (vr >= base && vr - base < n) return (long)(vr - base);
  if (FMU_FMI_VERSION == 3 && vr == 0) {
    fmu_log(c, FMU_ERROR, "%s: value reference 0 is the independent variable time (a Float64)", fn);
  } else {
    fmu_log(c, FMU_ERROR, "%s: no %s variable has value reference %lu", fn, type, (unsigned long)vr);
  }
  return -1;
}

fmu_status fmu_get_reals(fmu_instance *c, const char *fn, const fmu_vr vr[], size_t nvr, fmu_real value[]) {
  size_t k;
  fmu_status st = FMU_OK;
  if (nvr > 0 && (!vr || !value)) return FMU_ERROR;
  for (k = 0; k < nvr; ++k) {
    long j;
    if (FMU_FMI_VERSION == 3 && vr[k] == 0) continue; /* time */
    j = index_of(c, fn, vr[k], FMU_REAL_BASE, FMU_NR, FMU_REAL_TYPE);
    if (j < 0) return FMU_ERROR;
    if (REAL_KIND[j] == FMU_KIND_CALC) st = fmu_refresh(c);
    if (st > FMU_WARNING) return st;
  }
  for (k = 0; k < nvr; ++k) value[k] = (FMU_FMI_VERSION == 3 && vr[k] == 0) ? fmu_time(c) : c->r[vr[k] - FMU_REAL_BASE];
  return st;
}

fmu_status fmu_get_ints(fmu_instance *c, const char *fn, const fmu_vr vr[], size_t nvr, fmu_int value[]) {
  size_t k;
  fmu_status st = FMU_OK;
  if (nvr > 0 && (!vr || !value)) return FMU_ERROR;
  for (k = 0; k < nvr; ++k) {
    long j = index_of(c, fn, vr[k], FMU_INT_BASE, FMU_NI, FMU_INT_TYPE);
    if (j < 0) return FMU_ERROR;
    if (INT_KIND[j] == FMU_KIND_CALC) st = fmu_refresh(c);
    if (st > FMU_WARNING) return st;
  }
  for (k = 0; k < nvr; ++k) value[k] = c->i[vr[k] - FMU_INT_BASE];
  return st;
}

/* Whether a variable of this kind may be set now; logs why not. */
static int settable(const fmu_instance *c, const char *fn, int kind, const char *name) {
  if (c->mode == FMU_MODE_TERMINATED) {
    fmu_bad_mode(c, fn);
    return 0;
  }
  if (kind == FMU_KIND_CALC || kind == FMU_KIND_CONST) {
    fmu_log(c, FMU_ERROR, "%s: %s is %s and cannot be set", fn, name, kind == FMU_KIND_CALC ? "computed by the FMU" : "a constant");
    return 0;
  }
  if (kind == FMU_KIND_FIXED && c->mode == FMU_MODE_STEP) {
    fmu_log(c, FMU_ERROR, "%s: %s is a fixed parameter: set it before %s (or call %s)", fn, name, FMU_API("ExitInitializationMode"),
            FMU_API("Reset"));
    return 0;
  }
  return 1;
}

fmu_status fmu_set_reals(fmu_instance *c, const char *fn, const fmu_vr vr[], size_t nvr, const fmu_real value[]) {
  fmu_real saved[FMU_NR];
  size_t k;
  int tuned = 0;
  if (nvr > 0 && (!vr || !value)) return FMU_ERROR;
  for (k = 0; k < nvr; ++k) { /* check everything first: a failed call changes nothing */
    long j = index_of(c, fn, vr[k], FMU_REAL_BASE, FMU_NR, FMU_REAL_TYPE);
    if (j < 0) return FMU_ERROR;
    if (!settable(c, fn, REAL_KIND[j], REAL_NAME[j])) return FMU_ERROR;
    if (REAL_FINITE[j] && !isfinite(value[k])) {
      fmu_log(c, FMU_ERROR, "%s: %s must be a finite number, got %g", fn, REAL_NAME[j], value[k]);
      return FMU_ERROR;
    }
    if (REAL_KIND[j] == FMU_KIND_TUNABLE && c->mode == FMU_MODE_STEP) tuned = 1;
  }
  if (tuned) memcpy(saved, c->r, sizeof saved);
  for (k = 0; k < nvr; ++k) c->r[vr[k] - FMU_REAL_BASE] = value[k];
  if (tuned) {
    fmu_status st = fmu_model_tune(c);
    if (st > FMU_WARNING) {
      memcpy(c->r, saved, sizeof saved);
      return st;
    }
  }
  if (nvr > 0) c->dirty = 1;
  return FMU_OK;
}

fmu_status fmu_set_ints(fmu_instance *c, const char *fn, const fmu_vr vr[], size_t nvr, const fmu_int value[]) {
  size_t k;
  if (nvr > 0 && (!vr || !value)) return FMU_ERROR;
  for (k = 0; k < nvr; ++k) {
    long j = index_of(c, fn, vr[k], FMU_INT_BASE, FMU_NI, FMU_INT_TYPE);
    if (j < 0) return FMU_ERROR;
    if (!settable(c, fn, INT_KIND[j], INT_NAME[j])) return FMU_ERROR;
    if (INT_KIND[j] != FMU_KIND_INPUT) { /* no Integer parameters */
      fmu_log(c, FMU_ERROR, "%s: %s cannot be set", fn, INT_NAME[j]);
      return FMU_ERROR;
    }
  }
  for (k = 0; k < nvr; ++k) c->i[vr[k] - FMU_INT_BASE] = value[k];
  if (nvr > 0) c->dirty = 1;
  return FMU_OK;
}

fmu_status fmu_no_variables(fmu_instance *c, const char *fn, size_t nvr, const char *type) {
  FMU_CHECK(c, fn);
  if (nvr == 0) return FMU_OK;
  fmu_log(c, FMU_ERROR, "%s: this FMU has no %s variables", fn, type);
  return FMU_ERROR;
}

/*
 * rkctl FMU core: status queries, and the functions of capabilities this FMU
 * does not have (modelDescription.xml says so): they report an error.
 * Hand-written; C99.
 */
#include "fmu_common.h"

fmi2Status fmi2CancelStep(fmi2Component comp) {
  fmu_instance *c = (fmu_instance *)comp;
  FMU_CHECK(c, "fmi2CancelStep");
  fmu_log(c, fmi2Error, "fmi2CancelStep: fmi2DoStep is synchronous, there is nothing to cancel");
  return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
  (void)s;
  (void)value;
  FMU_CHECK(comp, "fmi2GetStatus");
  return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
  fmu_instance *c = (fmu_instance *)comp;
  FMU_CHECK(c, "fmi2GetRealStatus");
  if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
  *value = fmu_time(c);
  return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
  (void)s;
  (void)value;
  FMU_CHECK(comp, "fmi2GetIntegerStatus");
  return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
  FMU_CHECK(comp, "fmi2GetBooleanStatus");
  if (s != fmi2Terminated || !value) return fmi2Discard;
  *value = fmi2False;
  return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
  (void)s;
  (void)value;
  FMU_CHECK(comp, "fmi2GetStringStatus");
  return fmi2Discard;
}

/* ---- capabilities this FMU does not have (modelDescription.xml says so) ---------- */

static fmi2Status unsupported(fmi2Component comp, const char *fn, const char *flag) {
  fmu_instance *c = (fmu_instance *)comp;
  FMU_CHECK(c, fn);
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

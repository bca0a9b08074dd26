/*
 * rkctl FMU: the FMI 2.0 co-simulation API on the core of fmu_common.c and
 * fmu_values.c (compiled when fmu_config.h sets FMU_FMI_VERSION 2): thin
 * wrappers, status queries, and the functions of capabilities this FMU does
 * not have (modelDescription.xml says so), which report an error.
 * Hand-written; C99.
 */
#include "fmu_common.h"

/* ---- creation, destruction, set-up ------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  fmu_env cb;
  fmu_instance *c;
  (void)fmuResourceLocation;
  (void)visible;
  if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
  cb.logger = functions->logger;
  cb.env = functions->componentEnvironment;
  cb.alloc = functions->allocateMemory;
  cb.free = functions->freeMemory;
  c = fmu_new(&cb, instanceName, fmuGUID, loggingOn);
  if (c && fmuType != fmi2CoSimulation) {
    fmu_log(c, fmi2Error, "fmi2Instantiate: %s is a co-simulation FMU only (no model exchange)", FMU_MODEL_IDENTIFIER);
    fmu_delete(c);
    return NULL;
  }
  return c;
}

void fmi2FreeInstance(fmi2Component comp) { fmu_delete((fmu_instance *)comp); }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  FMU_CHECK(comp, "fmi2SetDebugLogging");
  return fmu_debug_logging((fmu_instance *)comp, loggingOn, nCategories, categories);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  (void)toleranceDefined;
  (void)tolerance;
  (void)stopTimeDefined;
  (void)stopTime;
  FMU_CHECK(comp, "fmi2SetupExperiment");
  return fmu_start_time((fmu_instance *)comp, "fmi2SetupExperiment", startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
  FMU_CHECK(comp, "fmi2EnterInitializationMode");
  return fmu_enter_init((fmu_instance *)comp, "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
  FMU_CHECK(comp, "fmi2ExitInitializationMode");
  return fmu_exit_init((fmu_instance *)comp, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component comp) {
  FMU_CHECK(comp, "fmi2Terminate");
  return fmu_terminate((fmu_instance *)comp, "fmi2Terminate");
}

fmi2Status fmi2Reset(fmi2Component comp) {
  FMU_CHECK(comp, "fmi2Reset");
  fmu_reset((fmu_instance *)comp);
  return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  (void)noSetFMUStatePriorToCurrentPoint;
  FMU_CHECK(comp, "fmi2DoStep");
  return fmu_do_step((fmu_instance *)comp, "fmi2DoStep", currentCommunicationPoint, communicationStepSize);
}

/* ---- values -------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  FMU_CHECK(comp, "fmi2GetReal");
  return fmu_get_reals((fmu_instance *)comp, "fmi2GetReal", vr, nvr, value);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  FMU_CHECK(comp, "fmi2GetInteger");
  return fmu_get_ints((fmu_instance *)comp, "fmi2GetInteger", vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
  FMU_CHECK(comp, "fmi2SetReal");
  return fmu_set_reals((fmu_instance *)comp, "fmi2SetReal", vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
  FMU_CHECK(comp, "fmi2SetInteger");
  return fmu_set_ints((fmu_instance *)comp, "fmi2SetInteger", vr, nvr, value);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  (void)vr;
  (void)value;
  return fmu_no_variables((fmu_instance *)comp, "fmi2GetBoolean", nvr, "Boolean");
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
  (void)vr;
  (void)value;
  return fmu_no_variables((fmu_instance *)comp, "fmi2GetString", nvr, "String");
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
  (void)vr;
  (void)value;
  return fmu_no_variables((fmu_instance *)comp, "fmi2SetBoolean", nvr, "Boolean");
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
  (void)vr;
  (void)value;
  return fmu_no_variables((fmu_instance *)comp, "fmi2SetString", nvr, "String");
}

/* ---- status queries ------------------------------------------------------------ */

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

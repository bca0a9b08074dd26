/*
 * rkctl FMU: the FMI 3.0 co-simulation API on the core of fmu_common.c and
 * fmu_values.c (compiled when fmu_config.h sets FMU_FMI_VERSION 3): the
 * functions this FMU supports. The functions of interface types and
 * capabilities it does not have are in fmu_fmi3_stubs.c.
 *
 * Co-simulation without event mode (hasEventMode = false): after
 * fmi3ExitInitializationMode the instance is in step mode; fmi3DoStep never
 * asks for event handling, never returns early and never terminates the
 * simulation on its own. Value references: 0 is time, then the Float64
 * variables, then the Int32 variables (FMU_REAL_BASE, FMU_INT_BASE).
 * Hand-written; C99.
 */
#include <stdlib.h>

#include "fmu_common.h"

/* ---- creation, destruction, set-up ------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                         fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
  fmu_env cb;
  fmu_instance *c;
  (void)resourcePath;
  (void)visible;
  (void)earlyReturnAllowed; /* never used: this FMU does not return early */
  (void)requiredIntermediateVariables;
  (void)intermediateUpdate;
  cb.logger = logMessage;
  cb.env = instanceEnvironment;
  cb.alloc = calloc;
  cb.free = free;
  c = fmu_new(&cb, instanceName, instantiationToken, loggingOn);
  if (c && (eventModeUsed || nRequiredIntermediateVariables > 0)) {
    fmu_log(c, fmi3Error, "fmi3InstantiateCoSimulation: %s has no event mode and no intermediate update "
            "(hasEventMode = providesIntermediateUpdate = false in modelDescription.xml)", FMU_MODEL_IDENTIFIER);
    fmu_delete(c);
    return NULL;
  }
  return c;
}

void fmi3FreeInstance(fmi3Instance instance) { fmu_delete((fmu_instance *)instance); }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories, const fmi3String categories[]) {
  FMU_CHECK(instance, "fmi3SetDebugLogging");
  return fmu_debug_logging((fmu_instance *)instance, loggingOn, nCategories, categories);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
  fmu_instance *c = (fmu_instance *)instance;
  fmi3Status st;
  (void)toleranceDefined;
  (void)tolerance;
  (void)stopTimeDefined;
  (void)stopTime;
  FMU_CHECK(c, "fmi3EnterInitializationMode");
  st = fmu_start_time(c, "fmi3EnterInitializationMode", startTime);
  if (st > fmi3Warning) return st;
  return fmu_enter_init(c, "fmi3EnterInitializationMode");
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
  FMU_CHECK(instance, "fmi3ExitInitializationMode");
  return fmu_exit_init((fmu_instance *)instance, "fmi3ExitInitializationMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
  FMU_CHECK(instance, "fmi3Terminate");
  return fmu_terminate((fmu_instance *)instance, "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance instance) {
  FMU_CHECK(instance, "fmi3Reset");
  fmu_reset((fmu_instance *)instance);
  return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
  fmu_instance *c = (fmu_instance *)instance;
  fmi3Status st;
  (void)noSetFMUStatePriorToCurrentPoint;
  FMU_CHECK(c, "fmi3DoStep");
  st = fmu_do_step(c, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
  if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  if (earlyReturn) *earlyReturn = fmi3False;
  if (lastSuccessfulTime) *lastSuccessfulTime = fmu_time(c);
  return st;
}

/* ---- values: Float64 and Int32 (scalars: nValues = nValueReferences) ------------ */

static int scalars(fmu_instance *c, const char *fn, size_t nvr, size_t n_values) {
  if (n_values == nvr) return 1;
  fmu_log(c, fmi3Error, "%s: %lu values for %lu value references; every variable of this FMU is a scalar", fn,
          (unsigned long)n_values, (unsigned long)nvr);
  return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
  fmu_instance *c = (fmu_instance *)instance;
  FMU_CHECK(c, "fmi3GetFloat64");
  if (!scalars(c, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
  return fmu_get_reals(c, "fmi3GetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
  fmu_instance *c = (fmu_instance *)instance;
  FMU_CHECK(c, "fmi3SetFloat64");
  if (!scalars(c, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
  return fmu_set_reals(c, "fmi3SetFloat64", valueReferences, nValueReferences, values);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
  fmu_instance *c = (fmu_instance *)instance;
  FMU_CHECK(c, "fmi3GetInt32");
  if (!scalars(c, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
  return fmu_get_ints(c, "fmi3GetInt32", valueReferences, nValueReferences, values);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
  fmu_instance *c = (fmu_instance *)instance;
  FMU_CHECK(c, "fmi3SetInt32");
  if (!scalars(c, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
  return fmu_set_ints(c, "fmi3SetInt32", valueReferences, nValueReferences, values);
}

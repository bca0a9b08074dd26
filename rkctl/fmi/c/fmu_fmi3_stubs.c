/*
 * rkctl FMU, FMI 3.0: the functions of interface types and capabilities this
 * co-simulation FMU does not have (modelDescription.xml says so), and the
 * getters and setters of the types it has no variables of. Every function of
 * fmi3Functions.h is exported, as importers such as FMPy load them all; these
 * report an error (or, for a type without variables, succeed on zero value
 * references). Hand-written; C99.
 */
#include "fmu_common.h"

static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *flag) {
  fmu_instance *c = (fmu_instance *)instance;
  FMU_CHECK(c, fn);
  fmu_log(c, fmi3Error, "%s: not supported (%s: see modelDescription.xml)", fn, flag);
  return fmi3Error;
}

static fmi3Instance not_instantiated(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *what) {
  if (log) log(env, fmi3Error, "logStatusError", what);
  return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                          fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
  (void)instanceName;
  (void)instantiationToken;
  (void)resourcePath;
  (void)visible;
  (void)loggingOn;
  return not_instantiated(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange: " FMU_MODEL_IDENTIFIER
                          " is a co-simulation FMU only (no model exchange)");
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
                                               fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
  (void)instanceName;
  (void)instantiationToken;
  (void)resourcePath;
  (void)visible;
  (void)loggingOn;
  (void)clockUpdate;
  (void)lockPreemption;
  (void)unlockPreemption;
  return not_instantiated(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution: " FMU_MODEL_IDENTIFIER
                          " is a co-simulation FMU only (no scheduled execution)");
}


/* ---- types without variables ---------------------------------------------------- */

fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float32 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetFloat32", nValueReferences, "Float32");
}

fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float32 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetFloat32", nValueReferences, "Float32");
}

fmi3Status fmi3GetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                       fmi3Int8 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetInt8", nValueReferences, "Int8");
}

fmi3Status fmi3SetInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                       const fmi3Int8 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetInt8", nValueReferences, "Int8");
}

fmi3Status fmi3GetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3UInt8 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetUInt8", nValueReferences, "UInt8");
}

fmi3Status fmi3SetUInt8(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3UInt8 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetUInt8", nValueReferences, "UInt8");
}

fmi3Status fmi3GetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int16 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetInt16", nValueReferences, "Int16");
}

fmi3Status fmi3SetInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int16 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetInt16", nValueReferences, "Int16");
}

fmi3Status fmi3GetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3UInt16 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetUInt16", nValueReferences, "UInt16");
}

fmi3Status fmi3SetUInt16(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3UInt16 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetUInt16", nValueReferences, "UInt16");
}

fmi3Status fmi3GetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3UInt32 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetUInt32", nValueReferences, "UInt32");
}

fmi3Status fmi3SetUInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3UInt32 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetUInt32", nValueReferences, "UInt32");
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int64 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetInt64", nValueReferences, "Int64");
}

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int64 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetInt64", nValueReferences, "Int64");
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3UInt64 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetUInt64", nValueReferences, "UInt64");
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3UInt64 values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetUInt64", nValueReferences, "UInt64");
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetBoolean", nValueReferences, "Boolean");
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetBoolean", nValueReferences, "Boolean");
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3String values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetString", nValueReferences, "String");
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) {
  (void)valueReferences;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetString", nValueReferences, "String");
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
  (void)valueReferences;
  (void)valueSizes;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetBinary", nValueReferences, "Binary");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
  (void)valueReferences;
  (void)valueSizes;
  (void)values;
  (void)nValues;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetBinary", nValueReferences, "Binary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
  (void)valueReferences;
  (void)values;
  return fmu_no_variables((fmu_instance *)instance, "fmi3GetClock", nValueReferences, "Clock");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
  (void)valueReferences;
  (void)values;
  return fmu_no_variables((fmu_instance *)instance, "fmi3SetClock", nValueReferences, "Clock");
}


/* ---- capabilities and interface types this FMU does not have --------------------- */

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {

  return unsupported(instance, "fmi3EnterEventMode", "hasEventMode");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined,
                                    fmi3Float64* nextEventTime) {
  (void)discreteStatesNeedUpdate;
  (void)terminateSimulation;
  (void)nominalsOfContinuousStatesChanged;
  (void)valuesOfContinuousStatesChanged;
  (void)nextEventTimeDefined;
  (void)nextEventTime;
  return unsupported(instance, "fmi3UpdateDiscreteStates", "hasEventMode");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {

  return unsupported(instance, "fmi3EnterStepMode", "hasEventMode");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
  (void)FMUState;
  return unsupported(instance, "fmi3GetFMUState", "canGetAndSetFMUState");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
  (void)FMUState;
  return unsupported(instance, "fmi3SetFMUState", "canGetAndSetFMUState");
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
  (void)FMUState;
  return unsupported(instance, "fmi3FreeFMUState", "canGetAndSetFMUState");
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size) {
  (void)FMUState;
  (void)size;
  return unsupported(instance, "fmi3SerializedFMUStateSize", "canSerializeFMUState");
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
  (void)FMUState;
  (void)serializedState;
  (void)size;
  return unsupported(instance, "fmi3SerializeFMUState", "canSerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState* FMUState) {
  (void)serializedState;
  (void)size;
  (void)FMUState;
  return unsupported(instance, "fmi3DeserializeFMUState", "canSerializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
  (void)unknowns;
  (void)nUnknowns;
  (void)knowns;
  (void)nKnowns;
  (void)seed;
  (void)nSeed;
  (void)sensitivity;
  (void)nSensitivity;
  return unsupported(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
  (void)unknowns;
  (void)nUnknowns;
  (void)knowns;
  (void)nKnowns;
  (void)seed;
  (void)nSeed;
  (void)sensitivity;
  (void)nSensitivity;
  return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t* nDependencies) {
  (void)valueReference;
  (void)nDependencies;
  return unsupported(instance, "fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
  (void)dependent;
  (void)elementIndicesOfDependent;
  (void)independents;
  (void)elementIndicesOfIndependents;
  (void)dependencyKinds;
  (void)nDependencies;
  return unsupported(instance, "fmi3GetVariableDependencies", "providesPerElementDependencies");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {

  return unsupported(instance, "fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)orders;
  (void)values;
  (void)nValues;
  return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder > 0");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {

  return unsupported(instance, "fmi3EnterConfigurationMode", "structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {

  return unsupported(instance, "fmi3ExitConfigurationMode", "structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)intervals;
  (void)qualifiers;
  return unsupported(instance, "fmi3GetIntervalDecimal", "clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)counters;
  (void)resolutions;
  (void)qualifiers;
  return unsupported(instance, "fmi3GetIntervalFraction", "clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)shifts;
  return unsupported(instance, "fmi3GetShiftDecimal", "clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)counters;
  (void)resolutions;
  return unsupported(instance, "fmi3GetShiftFraction", "clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)intervals;
  return unsupported(instance, "fmi3SetIntervalDecimal", "clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)counters;
  (void)resolutions;
  return unsupported(instance, "fmi3SetIntervalFraction", "clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)shifts;
  return unsupported(instance, "fmi3SetShiftDecimal", "clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
  (void)valueReferences;
  (void)nValueReferences;
  (void)counters;
  (void)resolutions;
  return unsupported(instance, "fmi3SetShiftFraction", "clocks");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {

  return unsupported(instance, "fmi3EnterContinuousTimeMode", "ModelExchange");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation) {
  (void)noSetFMUStatePriorToCurrentPoint;
  (void)enterEventMode;
  (void)terminateSimulation;
  return unsupported(instance, "fmi3CompletedIntegratorStep", "ModelExchange");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
  (void)time;
  return unsupported(instance, "fmi3SetTime", "ModelExchange");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
  (void)continuousStates;
  (void)nContinuousStates;
  return unsupported(instance, "fmi3SetContinuousStates", "ModelExchange");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
  (void)derivatives;
  (void)nContinuousStates;
  return unsupported(instance, "fmi3GetContinuousStateDerivatives", "ModelExchange");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
  (void)eventIndicators;
  (void)nEventIndicators;
  return unsupported(instance, "fmi3GetEventIndicators", "ModelExchange");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
  (void)continuousStates;
  (void)nContinuousStates;
  return unsupported(instance, "fmi3GetContinuousStates", "ModelExchange");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
  (void)nominals;
  (void)nContinuousStates;
  return unsupported(instance, "fmi3GetNominalsOfContinuousStates", "ModelExchange");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
  (void)nEventIndicators;
  return unsupported(instance, "fmi3GetNumberOfEventIndicators", "ModelExchange");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
  (void)nContinuousStates;
  return unsupported(instance, "fmi3GetNumberOfContinuousStates", "ModelExchange");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
  (void)clockReference;
  (void)activationTime;
  return unsupported(instance, "fmi3ActivateModelPartition", "ScheduledExecution");
}

/* cs_fmi3.c: FMI 3.0 co-simulation interface over cs_core.h (workbench, BSD-3-Clause).
 *
 * Value references: 0 time, inputs 1..NU, outputs NU+1..NU+NY, parameters
 * NU+NY+1..NU+NY+NP. Parameters are fixed: they may be set before initialization
 * only. No event mode, no intermediate update; the functions of other interface
 * types and of features the model description does not announce return fmi3Error
 * (their stubs below follow the signatures of fmi3FunctionTypes.h).
 */
#include <stdio.h>

#include "fmi3Functions.h"
#include "cs_core.h"

typedef struct {
  wb_core core;
  fmi3InstanceEnvironment env;
  fmi3LogMessageCallback log;
  char name[128];
  int mode;
  int logging;
} wb3;

static fmi3Status wb3_fail(wb3 *m, const char *msg) {
  if (m->log) m->log(m->env, fmi3Error, "logStatusError", msg);
  return fmi3Error;
}

static fmi3Status wb3_unsupported(fmi3Instance instance, const char *function) {
  char msg[128];
  snprintf(msg, sizeof(msg), "%s: not provided by this FMU", function);
  return wb3_fail((wb3 *)instance, msg);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
  (void)nCategories;
  (void)categories;
  ((wb3 *)instance)->logging = loggingOn ? 1 : 0;
  return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
  wb3 *m;
  (void)resourcePath;
  (void)visible;
  (void)earlyReturnAllowed;
  (void)requiredIntermediateVariables;
  (void)nRequiredIntermediateVariables;
  (void)intermediateUpdate;
  if (!instantiationToken || strcmp(instantiationToken, WB_INSTANTIATION_TOKEN) != 0 ||
      eventModeUsed) {
    if (logMessage)
      logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                 "fmi3InstantiateCoSimulation: the instantiation token must match and "
                 "event mode is not supported");
    return NULL;
  }
  m = (wb3 *)calloc(1, sizeof(wb3));
  if (!m) return NULL;
  if (wb_core_init(&m->core)) {
    free(m);
    return NULL;
  }
  m->env = instanceEnvironment;
  m->log = logMessage;
  strncpy(m->name, instanceName ? instanceName : "", sizeof(m->name) - 1);
  m->logging = loggingOn ? 1 : 0;
  m->mode = WB_INSTANTIATED;
  return m;
}

void fmi3FreeInstance(fmi3Instance instance) {
  wb3 *m = (wb3 *)instance;
  if (!m) return;
  wb_core_free(&m->core);
  free(m);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
  wb3 *m = (wb3 *)instance;
  (void)toleranceDefined;
  (void)tolerance;
  (void)stopTimeDefined;
  (void)stopTime;
  if (wb_core_enter_init(&m->mode)) return wb3_fail(m, "fmi3EnterInitializationMode: wrong state");
  m->core.t = startTime;
  return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
  wb3 *m = (wb3 *)instance;
  switch (wb_core_exit_init(&m->core, &m->mode)) {
    case 0:
      return fmi3OK;
    case 1:
      return wb3_fail(m, "fmi3ExitInitializationMode: wrong state");
    default:
      return wb3_fail(m, "fmi3ExitInitializationMode: the outputs are not finite");
  }
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
  wb3 *m = (wb3 *)instance;
  return m->mode == WB_STEP ? fmi3OK : wb3_fail(m, "fmi3EnterStepMode: wrong state");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
  ((wb3 *)instance)->mode = WB_TERMINATED;
  return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
  wb3 *m = (wb3 *)instance;
  wb_core_reset(&m->core);
  m->mode = WB_INSTANTIATED;
  return fmi3OK;
}

static double *wb3_slot(wb3 *m, fmi3ValueReference vr, int writing, int *ok) {
  return wb_core_slot(&m->core, vr, writing, wb_params_writable(m->mode), ok);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
  wb3 *m = (wb3 *)instance;
  size_t i;
  int ok;
  char msg[128];
  if (nValues != nValueReferences) return wb3_fail(m, "fmi3SetFloat64: scalars only");
  for (i = 0; i < nValueReferences; ++i) {
    double *slot = wb3_slot(m, valueReferences[i], 1, &ok);
    if (!ok) {
      snprintf(msg, sizeof(msg), "fmi3SetFloat64: value reference %u cannot be set now",
               (unsigned)valueReferences[i]);
      return wb3_fail(m, msg);
    }
    *slot = values[i];
  }
  return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
  wb3 *m = (wb3 *)instance;
  size_t i;
  int ok;
  char msg[128];
  if (nValues != nValueReferences) return wb3_fail(m, "fmi3GetFloat64: scalars only");
  if (m->mode == WB_INIT && wb_core_outputs(&m->core))
    return wb3_fail(m, "fmi3GetFloat64: the outputs are not finite");
  for (i = 0; i < nValueReferences; ++i) {
    double *slot = wb3_slot(m, valueReferences[i], 0, &ok);
    if (!ok) {
      snprintf(msg, sizeof(msg), "fmi3GetFloat64: unknown value reference %u",
               (unsigned)valueReferences[i]);
      return wb3_fail(m, msg);
    }
    values[i] = *slot;
  }
  return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
  wb3 *m = (wb3 *)instance;
  int flag;
  char msg[160];
  (void)currentCommunicationPoint;
  (void)noSetFMUStatePriorToCurrentPoint;
  if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  if (earlyReturn) *earlyReturn = fmi3False;
  if (m->mode != WB_STEP) return wb3_fail(m, "fmi3DoStep: not initialized");
  if (!(communicationStepSize > 0.0)) return wb3_fail(m, "fmi3DoStep: step size must be > 0");
  flag = wb_core_step(&m->core, communicationStepSize);
  if (lastSuccessfulTime) *lastSuccessfulTime = m->core.t;
  if (flag) {
    snprintf(msg, sizeof(msg), "fmi3DoStep at t = %g s: %s", m->core.t,
             flag == 2 ? "the state or outputs are not finite"
                       : "the model matrices are not finite (check the parameters)");
    m->mode = WB_FAILED;
    return wb3_fail(m, msg);
  }
  return fmi3OK;
}

/* ---- not provided ---------------------------------------------------------------- */
/* Get and set of the types this FMU has no variables of. */
#define WB3_NO_GET(T)                                                                        \
  fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],   \
                        size_t nValueReferences, fmi3##T values[], size_t nValues) {         \
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;              \
    return wb3_unsupported(instance, "fmi3Get" #T);                                          \
  }
#define WB3_NO_SET(T)                                                                        \
  fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],   \
                        size_t nValueReferences, const fmi3##T values[], size_t nValues) {   \
    (void)valueReferences; (void)nValueReferences; (void)values; (void)nValues;              \
    return wb3_unsupported(instance, "fmi3Set" #T);                                          \
  }
WB3_NO_GET(Float32)
WB3_NO_SET(Float32)
WB3_NO_GET(Int8)
WB3_NO_SET(Int8)
WB3_NO_GET(UInt8)
WB3_NO_SET(UInt8)
WB3_NO_GET(Int16)
WB3_NO_SET(Int16)
WB3_NO_GET(UInt16)
WB3_NO_SET(UInt16)
WB3_NO_GET(Int32)
WB3_NO_SET(Int32)
WB3_NO_GET(UInt32)
WB3_NO_SET(UInt32)
WB3_NO_GET(Int64)
WB3_NO_SET(Int64)
WB3_NO_GET(UInt64)
WB3_NO_SET(UInt64)
WB3_NO_GET(Boolean)
WB3_NO_SET(Boolean)
WB3_NO_GET(String)
WB3_NO_SET(String)
fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName,
    fmi3String instantiationToken,
    fmi3String resourcePath,
    fmi3Boolean visible,
    fmi3Boolean loggingOn,
    fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage) {
  (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)instanceEnvironment; (void)logMessage;
  return NULL;
}
fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName,
    fmi3String instantiationToken,
    fmi3String resourcePath,
    fmi3Boolean visible,
    fmi3Boolean loggingOn,
    fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption) {
  (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn; (void)instanceEnvironment; (void)logMessage; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
  return NULL;
}
fmi3Status fmi3EnterEventMode(
    fmi3Instance instance) {
  return wb3_unsupported(instance, "fmi3EnterEventMode");
}
fmi3Status fmi3GetBinary(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    size_t valueSizes[],
    fmi3Binary values[],
    size_t nValues) {
  (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
  return wb3_unsupported(instance, "fmi3GetBinary");
}
fmi3Status fmi3GetClock(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Clock values[]) {
  (void)valueReferences; (void)nValueReferences; (void)values;
  return wb3_unsupported(instance, "fmi3GetClock");
}
fmi3Status fmi3SetBinary(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const size_t valueSizes[],
    const fmi3Binary values[],
    size_t nValues) {
  (void)valueReferences; (void)nValueReferences; (void)valueSizes; (void)values; (void)nValues;
  return wb3_unsupported(instance, "fmi3SetBinary");
}
fmi3Status fmi3SetClock(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Clock values[]) {
  (void)valueReferences; (void)nValueReferences; (void)values;
  return wb3_unsupported(instance, "fmi3SetClock");
}
fmi3Status fmi3GetNumberOfVariableDependencies(
    fmi3Instance instance,
    fmi3ValueReference valueReference,
    size_t* nDependencies) {
  (void)valueReference; (void)nDependencies;
  return wb3_unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(
    fmi3Instance instance,
    fmi3ValueReference dependent,
    size_t elementIndicesOfDependent[],
    fmi3ValueReference independents[],
    size_t elementIndicesOfIndependents[],
    fmi3DependencyKind dependencyKinds[],
    size_t nDependencies) {
  (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
  return wb3_unsupported(instance, "fmi3GetVariableDependencies");
}
fmi3Status fmi3GetFMUState(
    fmi3Instance instance,
    fmi3FMUState* FMUState) {
  (void)FMUState;
  return wb3_unsupported(instance, "fmi3GetFMUState");
}
fmi3Status fmi3SetFMUState(
    fmi3Instance instance,
    fmi3FMUState FMUState) {
  (void)FMUState;
  return wb3_unsupported(instance, "fmi3SetFMUState");
}
fmi3Status fmi3FreeFMUState(
    fmi3Instance instance,
    fmi3FMUState* FMUState) {
  (void)FMUState;
  return wb3_unsupported(instance, "fmi3FreeFMUState");
}
fmi3Status fmi3SerializedFMUStateSize(
    fmi3Instance instance,
    fmi3FMUState FMUState,
    size_t* size) {
  (void)FMUState; (void)size;
  return wb3_unsupported(instance, "fmi3SerializedFMUStateSize");
}
fmi3Status fmi3SerializeFMUState(
    fmi3Instance instance,
    fmi3FMUState FMUState,
    fmi3Byte serializedState[],
    size_t size) {
  (void)FMUState; (void)serializedState; (void)size;
  return wb3_unsupported(instance, "fmi3SerializeFMUState");
}
fmi3Status fmi3DeserializeFMUState(
    fmi3Instance instance,
    const fmi3Byte serializedState[],
    size_t size,
    fmi3FMUState* FMUState) {
  (void)serializedState; (void)size; (void)FMUState;
  return wb3_unsupported(instance, "fmi3DeserializeFMUState");
}
fmi3Status fmi3GetDirectionalDerivative(
    fmi3Instance instance,
    const fmi3ValueReference unknowns[],
    size_t nUnknowns,
    const fmi3ValueReference knowns[],
    size_t nKnowns,
    const fmi3Float64 seed[],
    size_t nSeed,
    fmi3Float64 sensitivity[],
    size_t nSensitivity) {
  (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
  return wb3_unsupported(instance, "fmi3GetDirectionalDerivative");
}
fmi3Status fmi3GetAdjointDerivative(
    fmi3Instance instance,
    const fmi3ValueReference unknowns[],
    size_t nUnknowns,
    const fmi3ValueReference knowns[],
    size_t nKnowns,
    const fmi3Float64 seed[],
    size_t nSeed,
    fmi3Float64 sensitivity[],
    size_t nSensitivity) {
  (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity; (void)nSensitivity;
  return wb3_unsupported(instance, "fmi3GetAdjointDerivative");
}
fmi3Status fmi3EnterConfigurationMode(
    fmi3Instance instance) {
  return wb3_unsupported(instance, "fmi3EnterConfigurationMode");
}
fmi3Status fmi3ExitConfigurationMode(
    fmi3Instance instance) {
  return wb3_unsupported(instance, "fmi3ExitConfigurationMode");
}
fmi3Status fmi3GetIntervalDecimal(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Float64 intervals[],
    fmi3IntervalQualifier qualifiers[]) {
  (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
  return wb3_unsupported(instance, "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3UInt64 counters[],
    fmi3UInt64 resolutions[],
    fmi3IntervalQualifier qualifiers[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
  return wb3_unsupported(instance, "fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3Float64 shifts[]) {
  (void)valueReferences; (void)nValueReferences; (void)shifts;
  return wb3_unsupported(instance, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    fmi3UInt64 counters[],
    fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return wb3_unsupported(instance, "fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Float64 intervals[]) {
  (void)valueReferences; (void)nValueReferences; (void)intervals;
  return wb3_unsupported(instance, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3UInt64 counters[],
    const fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return wb3_unsupported(instance, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Float64 shifts[]) {
  (void)valueReferences; (void)nValueReferences; (void)shifts;
  return wb3_unsupported(instance, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3UInt64 counters[],
    const fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return wb3_unsupported(instance, "fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(
    fmi3Instance instance) {
  return wb3_unsupported(instance, "fmi3EvaluateDiscreteStates");
}
fmi3Status fmi3UpdateDiscreteStates(
    fmi3Instance instance,
    fmi3Boolean* discreteStatesNeedUpdate,
    fmi3Boolean* terminateSimulation,
    fmi3Boolean* nominalsOfContinuousStatesChanged,
    fmi3Boolean* valuesOfContinuousStatesChanged,
    fmi3Boolean* nextEventTimeDefined,
    fmi3Float64* nextEventTime) {
  (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
  return wb3_unsupported(instance, "fmi3UpdateDiscreteStates");
}
fmi3Status fmi3EnterContinuousTimeMode(
    fmi3Instance instance) {
  return wb3_unsupported(instance, "fmi3EnterContinuousTimeMode");
}
fmi3Status fmi3CompletedIntegratorStep(
    fmi3Instance instance,
    fmi3Boolean noSetFMUStatePriorToCurrentPoint,
    fmi3Boolean* enterEventMode,
    fmi3Boolean* terminateSimulation) {
  (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
  return wb3_unsupported(instance, "fmi3CompletedIntegratorStep");
}
fmi3Status fmi3SetTime(
    fmi3Instance instance,
    fmi3Float64 time) {
  (void)time;
  return wb3_unsupported(instance, "fmi3SetTime");
}
fmi3Status fmi3SetContinuousStates(
    fmi3Instance instance,
    const fmi3Float64 continuousStates[],
    size_t nContinuousStates) {
  (void)continuousStates; (void)nContinuousStates;
  return wb3_unsupported(instance, "fmi3SetContinuousStates");
}
fmi3Status fmi3GetContinuousStateDerivatives(
    fmi3Instance instance,
    fmi3Float64 derivatives[],
    size_t nContinuousStates) {
  (void)derivatives; (void)nContinuousStates;
  return wb3_unsupported(instance, "fmi3GetContinuousStateDerivatives");
}
fmi3Status fmi3GetEventIndicators(
    fmi3Instance instance,
    fmi3Float64 eventIndicators[],
    size_t nEventIndicators) {
  (void)eventIndicators; (void)nEventIndicators;
  return wb3_unsupported(instance, "fmi3GetEventIndicators");
}
fmi3Status fmi3GetContinuousStates(
    fmi3Instance instance,
    fmi3Float64 continuousStates[],
    size_t nContinuousStates) {
  (void)continuousStates; (void)nContinuousStates;
  return wb3_unsupported(instance, "fmi3GetContinuousStates");
}
fmi3Status fmi3GetNominalsOfContinuousStates(
    fmi3Instance instance,
    fmi3Float64 nominals[],
    size_t nContinuousStates) {
  (void)nominals; (void)nContinuousStates;
  return wb3_unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}
fmi3Status fmi3GetNumberOfEventIndicators(
    fmi3Instance instance,
    size_t* nEventIndicators) {
  (void)nEventIndicators;
  return wb3_unsupported(instance, "fmi3GetNumberOfEventIndicators");
}
fmi3Status fmi3GetNumberOfContinuousStates(
    fmi3Instance instance,
    size_t* nContinuousStates) {
  (void)nContinuousStates;
  return wb3_unsupported(instance, "fmi3GetNumberOfContinuousStates");
}
fmi3Status fmi3GetOutputDerivatives(
    fmi3Instance instance,
    const fmi3ValueReference valueReferences[],
    size_t nValueReferences,
    const fmi3Int32 orders[],
    fmi3Float64 values[],
    size_t nValues) {
  (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
  return wb3_unsupported(instance, "fmi3GetOutputDerivatives");
}
fmi3Status fmi3ActivateModelPartition(
    fmi3Instance instance,
    fmi3ValueReference clockReference,
    fmi3Float64 activationTime) {
  (void)clockReference; (void)activationTime;
  return wb3_unsupported(instance, "fmi3ActivateModelPartition");
}

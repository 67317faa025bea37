/* cs_fmi2.c: FMI 2.0 co-simulation interface over cs_core.h (workbench, BSD-3-Clause).
 *
 * Value references: inputs 1..NU, outputs NU+1..NU+NY, parameters NU+NY+1..NU+NY+NP.
 * Parameters are fixed: they may be set before initialization only. Functions the FMU
 * does not provide (FMU state, directional derivatives, input derivatives) return
 * fmi2Error, as the model description announces.
 */
#include <stdio.h>

#include "fmi2Functions.h"
#include "cs_core.h"

typedef struct {
  wb_core core;
  fmi2CallbackFunctions cb;
  char name[128];
  int mode;
  int logging;
} wb2;

static void wb2_log(wb2 *m, fmi2Status status, const char *category, const char *msg) {
  if (m->cb.logger && (m->logging || status >= fmi2Warning))
    m->cb.logger(m->cb.componentEnvironment, m->name, status, category, "%s", msg);
}

static fmi2Status wb2_fail(wb2 *m, const char *msg) {
  wb2_log(m, fmi2Error, "logStatusError", msg);
  return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  (void)nCategories;
  (void)categories;
  ((wb2 *)c)->logging = loggingOn ? 1 : 0;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
  wb2 *m;
  (void)fmuResourceLocation;
  (void)visible;
  if (!functions || fmuType != fmi2CoSimulation || !fmuGUID ||
      strcmp(fmuGUID, WB_INSTANTIATION_TOKEN) != 0) {
    if (functions && functions->logger)
      functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                        "logStatusError",
                        "fmi2Instantiate: co-simulation only, and the GUID must match");
    return NULL;
  }
  m = (wb2 *)calloc(1, sizeof(wb2));
  if (!m) return NULL;
  if (wb_core_init(&m->core)) {
    free(m);
    return NULL;
  }
  m->cb = *functions;
  strncpy(m->name, instanceName ? instanceName : "", sizeof(m->name) - 1);
  m->logging = loggingOn ? 1 : 0;
  m->mode = WB_INSTANTIATED;
  return m;
}

void fmi2FreeInstance(fmi2Component c) {
  wb2 *m = (wb2 *)c;
  if (!m) return;
  wb_core_free(&m->core);
  free(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  (void)toleranceDefined;
  (void)tolerance;
  (void)stopTimeDefined;
  (void)stopTime;
  ((wb2 *)c)->core.t = startTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  wb2 *m = (wb2 *)c;
  if (wb_core_enter_init(&m->mode)) return wb2_fail(m, "fmi2EnterInitializationMode: wrong state");
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  wb2 *m = (wb2 *)c;
  switch (wb_core_exit_init(&m->core, &m->mode)) {
    case 0:
      return fmi2OK;
    case 1:
      return wb2_fail(m, "fmi2ExitInitializationMode: wrong state");
    default:
      return wb2_fail(m, "fmi2ExitInitializationMode: the outputs are not finite");
  }
}

fmi2Status fmi2Terminate(fmi2Component c) {
  ((wb2 *)c)->mode = WB_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  wb2 *m = (wb2 *)c;
  wb_core_reset(&m->core);
  m->mode = WB_INSTANTIATED;
  return fmi2OK;
}

static double *wb2_slot(wb2 *m, fmi2ValueReference vr, int writing, int *ok) {
  /* value reference 0 (time) is not in the FMI 2 description */
  if (vr == 0) {
    *ok = 0;
    return NULL;
  }
  return wb_core_slot(&m->core, vr, writing, wb_params_writable(m->mode), ok);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
  wb2 *m = (wb2 *)c;
  size_t i;
  int ok;
  char msg[128];
  for (i = 0; i < nvr; ++i) {
    double *slot = wb2_slot(m, vr[i], 1, &ok);
    if (!ok) {
      snprintf(msg, sizeof(msg), "fmi2SetReal: value reference %u cannot be set now",
               (unsigned)vr[i]);
      return wb2_fail(m, msg);
    }
    *slot = value[i];
  }
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
  wb2 *m = (wb2 *)c;
  size_t i;
  int ok;
  char msg[128];
  if (m->mode == WB_INIT && wb_core_outputs(&m->core))
    return wb2_fail(m, "fmi2GetReal: the outputs are not finite");
  for (i = 0; i < nvr; ++i) {
    double *slot = wb2_slot(m, vr[i], 0, &ok);
    if (!ok) {
      snprintf(msg, sizeof(msg), "fmi2GetReal: unknown value reference %u", (unsigned)vr[i]);
      return wb2_fail(m, msg);
    }
    value[i] = *slot;
  }
  return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  wb2 *m = (wb2 *)c;
  int flag;
  char msg[160];
  (void)noSetFMUStatePriorToCurrentPoint;
  (void)currentCommunicationPoint;
  if (m->mode != WB_STEP) return wb2_fail(m, "fmi2DoStep: not initialized");
  if (!(communicationStepSize > 0.0)) return wb2_fail(m, "fmi2DoStep: step size must be > 0");
  flag = wb_core_step(&m->core, communicationStepSize);
  if (flag) {
    snprintf(msg, sizeof(msg), "fmi2DoStep at t = %g s: %s", m->core.t,
             flag == 2 ? "the state or outputs are not finite"
                       : "the model matrices are not finite (check the parameters)");
    m->mode = WB_FAILED;
    return wb2_fail(m, msg);
  }
  return fmi2OK;
}

/* Not provided (the model description says so). */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
  (void)vr; (void)value;
  return nvr ? wb2_fail((wb2 *)c, "fmi2GetInteger: no integer variables") : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
  (void)vr; (void)value;
  return nvr ? wb2_fail((wb2 *)c, "fmi2GetBoolean: no boolean variables") : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
  (void)vr; (void)value;
  return nvr ? wb2_fail((wb2 *)c, "fmi2GetString: no string variables") : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
  (void)vr; (void)value;
  return nvr ? wb2_fail((wb2 *)c, "fmi2SetInteger: no integer variables") : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
  (void)vr; (void)value;
  return nvr ? wb2_fail((wb2 *)c, "fmi2SetBoolean: no boolean variables") : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
  (void)vr; (void)value;
  return nvr ? wb2_fail((wb2 *)c, "fmi2SetString: no string variables") : fmi2OK;
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
  (void)FMUstate;
  return wb2_fail((wb2 *)c, "fmi2GetFMUstate: not provided");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
  (void)FMUstate;
  return wb2_fail((wb2 *)c, "fmi2SetFMUstate: not provided");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
  (void)FMUstate;
  return wb2_fail((wb2 *)c, "fmi2FreeFMUstate: not provided");
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
  (void)FMUstate; (void)size;
  return wb2_fail((wb2 *)c, "fmi2SerializedFMUstateSize: not provided");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
  (void)FMUstate; (void)serializedState; (void)size;
  return wb2_fail((wb2 *)c, "fmi2SerializeFMUstate: not provided");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
  (void)serializedState; (void)size; (void)FMUstate;
  return wb2_fail((wb2 *)c, "fmi2DeSerializeFMUstate: not provided");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
  (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
  (void)dvUnknown;
  return wb2_fail((wb2 *)c, "fmi2GetDirectionalDerivative: not provided");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
  (void)vr; (void)nvr; (void)order; (void)value;
  return wb2_fail((wb2 *)c, "fmi2SetRealInputDerivatives: not provided (inputs are held)");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
  (void)vr; (void)nvr; (void)order; (void)value;
  return wb2_fail((wb2 *)c, "fmi2GetRealOutputDerivatives: not provided");
}
fmi2Status fmi2CancelStep(fmi2Component c) {
  return wb2_fail((wb2 *)c, "fmi2CancelStep: steps are synchronous");
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
  (void)s; (void)value;
  return wb2_fail((wb2 *)c, "fmi2GetStatus: steps are synchronous");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
  wb2 *m = (wb2 *)c;
  if (s == fmi2LastSuccessfulTime) {
    *value = m->core.t;
    return fmi2OK;
  }
  return wb2_fail(m, "fmi2GetRealStatus: only fmi2LastSuccessfulTime");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
  (void)s; (void)value;
  return wb2_fail((wb2 *)c, "fmi2GetIntegerStatus: not provided");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
  (void)s; (void)value;
  return wb2_fail((wb2 *)c, "fmi2GetBooleanStatus: not provided");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
  (void)s; (void)value;
  return wb2_fail((wb2 *)c, "fmi2GetStringStatus: not provided");
}

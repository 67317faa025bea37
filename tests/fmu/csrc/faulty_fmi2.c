/* faulty_fmi2.c: a small FMI 2.0 co-simulation FMU that fails on purpose (tests only).
 *
 * Four segments with the workbench's names: inputs Qdot_1..Qdot_4 (vr 1..4, W) and
 * theta_a (vr 5, K), outputs theta_mid_1..theta_mid_4 (vr 6..9, K); each segment a
 * first-order lag towards theta_a + R Qdot_i.
 *
 * FAULT (compile time) says what goes wrong at the FAULT_AT-th call of fmi2DoStep
 * since the library was loaded (environment variable WB_FAULT_AT, default 3; 0: in
 * fmi2ExitInitializationMode instead):
 *   0 nothing, 1 segfault, 2 abort, 3 hang (ignoring SIGTERM), 4 exit(3),
 *   5 return fmi2Error, 6 return fmi2Fatal, 7 return the status 7 (not FMI),
 *   8 return fmi2Error and log "forbidden <function>" for every later call that FMI
 *   does not allow after an error,
 *   9 write junk into every open file descriptor from 3 up (the pipes of a child process
 *   included) and return fmi2OK.
 * Every call is appended to the file named by WB_FMU_LOG (if set), so that a test can
 * see which FMI functions were called and with which values; loading the library
 * writes "load".
 */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

#ifndef FAULT
#define FAULT 0
#endif

#define S 4

typedef struct {
  double u[S + 1];
  double x[S];
  double t;
  int failed;
  fmi2CallbackFunctions cb;
} inst;

static long steps = 0;

static void note(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
#include <stdarg.h>
static void note(const char *fmt, ...) {
  const char *path = getenv("WB_FMU_LOG");
  FILE *f;
  va_list ap;
  if (!path) return;
  f = fopen(path, "a");
  if (!f) return;
  va_start(ap, fmt);
  vfprintf(f, fmt, ap);
  va_end(ap);
  fputc('\n', f);
  fclose(f);
}

__attribute__((constructor)) static void on_load(void) { note("load"); }

static int fault_at(void) {
  const char *s = getenv("WB_FAULT_AT");
  return s ? atoi(s) : 3;
}

/* FAULT 8 records every call FMI forbids after an error (all but free and reset). */
#define GUARD(m, fn) \
  if (FAULT == 8 && (m) && (m)->failed) note("forbidden %s", fn)

static fmi2Status fault(inst *m, const char *where) {
  note("fault %d in %s", FAULT, where);
  switch (FAULT) {
    case 1: {
      volatile int *p = NULL;
      fprintf(stderr, "faulty FMU: about to dereference NULL in %s\n", where);
      fflush(stderr);
      *p = 1;
      return fmi2OK;
    }
    case 2:
      abort();
    case 3:
      signal(SIGTERM, SIG_IGN);
      for (;;) sleep(1);
    case 4:
      exit(3);
    case 5:
    case 8:
      m->failed = 1;
      if (m->cb.logger)
        m->cb.logger(m->cb.componentEnvironment, "faulty", fmi2Error, "logStatusError",
                     "the faulty FMU fails on purpose");
      return fmi2Error;
    case 6:
      m->failed = 1;
      return fmi2Fatal;
    case 7:
      return (fmi2Status)7;
    case 9: {
      int fd;
      for (fd = 3; fd < 64; ++fd) (void)!write(fd, "junk junk junk junk", 19);
      return fmi2OK;
    }
    default:
      return fmi2OK;
  }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String k[]) {
  (void)c, (void)on, (void)n, (void)k;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  inst *m = (inst *)calloc(1, sizeof(inst));
  (void)name, (void)type, (void)guid, (void)resources, (void)visible, (void)loggingOn;
  note("Instantiate");
  if (m && functions) m->cb = *functions;
  return m;
}

void fmi2FreeInstance(fmi2Component c) {
  note("FreeInstance");
  free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean sd, fmi2Real t1) {
  (void)td, (void)tol, (void)sd, (void)t1;
  GUARD((inst *)c, "SetupExperiment");
  note("SetupExperiment");
  ((inst *)c)->t = t0;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  GUARD((inst *)c, "EnterInitializationMode");
  note("EnterInitializationMode");
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  inst *m = (inst *)c;
  int i;
  GUARD(m, "ExitInitializationMode");
  note("ExitInitializationMode");
  for (i = 0; i < S; ++i) m->x[i] = m->u[S];
  if (fault_at() == 0) return fault(m, "fmi2ExitInitializationMode");
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  GUARD((inst *)c, "Terminate");
  note("Terminate");
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  inst *m = (inst *)c;
  note("Reset");
  memset(m->u, 0, sizeof(m->u));
  memset(m->x, 0, sizeof(m->x));
  m->t = 0;
  m->failed = 0;
  return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
  inst *m = (inst *)c;
  char line[512];
  size_t i, len = 0;
  GUARD(m, "SetReal");
  line[0] = 0;
  for (i = 0; i < n; ++i) {
    if (vr[i] < 1 || vr[i] > S + 1) return fmi2Error;
    m->u[vr[i] - 1] = v[i];
    if (len < sizeof(line) - 40)
      len += (size_t)snprintf(line + len, sizeof(line) - len, " %u=%g", (unsigned)vr[i], v[i]);
  }
  note("SetReal%s", line);
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
  inst *m = (inst *)c;
  size_t i;
  GUARD(m, "GetReal");
  for (i = 0; i < n; ++i) {
    if (vr[i] >= 1 && vr[i] <= S + 1)
      v[i] = m->u[vr[i] - 1];
    else if (vr[i] >= S + 2 && vr[i] <= 2 * S + 1)
      v[i] = m->x[vr[i] - S - 2];
    else
      return fmi2Error;
  }
  return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
  inst *m = (inst *)c;
  int i;
  (void)t, (void)noSet;
  GUARD(m, "DoStep");
  note("DoStep");
  if (++steps == fault_at()) return fault(m, "fmi2DoStep");
  for (i = 0; i < S; ++i) {
    double target = m->u[S] + 2.0 * m->u[i];
    m->x[i] += (target - m->x[i]) * (1.0 - 1.0 / (1.0 + h / 100.0));
  }
  m->t += h;
  return fmi2OK;
}

#define UNSUPPORTED(...) \
  {                      \
    (void)c;             \
    return fmi2Error;    \
  }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) UNSUPPORTED()
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) UNSUPPORTED()
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) UNSUPPORTED()
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) UNSUPPORTED()
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) UNSUPPORTED()
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) UNSUPPORTED()
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) UNSUPPORTED()
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) UNSUPPORTED()
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) UNSUPPORTED()
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) UNSUPPORTED()
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[],
                                 size_t n) UNSUPPORTED()
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) UNSUPPORTED()
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na,
                                        const fmi2ValueReference b[], size_t nb,
                                        const fmi2Real d[], fmi2Real e[]) UNSUPPORTED()
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) UNSUPPORTED()
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) UNSUPPORTED()
fmi2Status fmi2CancelStep(fmi2Component c) UNSUPPORTED()
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) UNSUPPORTED()
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) UNSUPPORTED()
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k,
                                fmi2Integer *v) UNSUPPORTED()
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k,
                                fmi2Boolean *v) UNSUPPORTED()
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k,
                               fmi2String *v) UNSUPPORTED()

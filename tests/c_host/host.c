/*
 * Minimal FMI 2.0 co-simulation host, for the dpcosim conformance tests.
 *
 * It does what the FMI Compliance Checker does, and nothing more:
 * dlopen the FMU's binary, then for each of NINST instances (one after the other):
 * fmi2Instantiate, fmi2SetupExperiment, fmi2EnterInitializationMode,
 * fmi2ExitInitializationMode, NSTEPS x fmi2DoStep(h), fmi2GetReal of the requested
 * value references, fmi2Terminate, fmi2FreeInstance. Then dlclose and exit(0).
 *
 * Every result line is printed (and flushed) before the process exits, so a test can
 * tell "results complete" from "exit status": an abort after "HOST DONE" is a defect
 * in the FMU's teardown at process exit, not in the simulation.
 *
 * Usage: host UNZIPDIR MODEL_IDENTIFIER GUID NINST NSTEPS H [VR ...]
 * Environment: HOST_QUICK_EXIT=1 ends with _exit(0) after flushing (the workaround).
 * HOST_PROBE_STEP=h2: after the NSTEPS steps of each instance, one fmi2DoStep with h2
 * (what the FMI Compliance Checker does with its own default step), then what the checker
 * asks after a Discard: fmi2GetRealStatus(fmi2LastSuccessfulTime) and
 * fmi2GetBooleanStatus(fmi2Terminated), printed as "PROBE ..."; then the step retried
 * with H, printed as "RETRY status=...".
 * Exit status: 0 all FMI calls returned fmi2OK; 2 usage; 3 dlopen/dlsym; 4 an FMI call failed.
 *
 * Uses only the FMI 2.0 headers shipped with fmpy (fmpy/c-code).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stdout, "LOG [%s] status=%d %s: ", name ? name : "?", (int)status, category ? category : "");
    vfprintf(stdout, message, ap);
    fprintf(stdout, "\n");
    fflush(stdout);
    va_end(ap);
}

#define LOAD(T, f)                                                        \
    T f = (T)dlsym(lib, #f);                                              \
    if (!f) {                                                             \
        fprintf(stderr, "HOST: dlsym(%s) failed: %s\n", #f, dlerror());   \
        return 3;                                                         \
    }

#define CHECK(call)                                                       \
    do {                                                                  \
        fmi2Status s_ = (call);                                           \
        if (s_ != fmi2OK) {                                               \
            fprintf(stdout, "HOST: %s returned status %d\n", #call, (int)s_); \
            fflush(stdout);                                               \
            return 4;                                                     \
        }                                                                 \
    } while (0)

int main(int argc, char **argv) {
    if (argc < 7) {
        fprintf(stderr, "usage: %s UNZIPDIR MODEL_IDENTIFIER GUID NINST NSTEPS H [VR ...]\n", argv[0]);
        return 2;
    }
    const char *dir = argv[1], *mid = argv[2], *guid = argv[3];
    int ninst = atoi(argv[4]), nsteps = atoi(argv[5]);
    double h = atof(argv[6]);
    int nvr = argc - 7;
    fmi2ValueReference vrs[64];
    fmi2Real vals[64];
    if (nvr > 64) nvr = 64;
    for (int i = 0; i < nvr; i++) vrs[i] = (fmi2ValueReference)strtoul(argv[7 + i], NULL, 10);

    char so[4096], uri[4096];
    snprintf(so, sizeof so, "%s/binaries/linux64/%s.so", dir, mid);
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "HOST: dlopen(%s) failed: %s\n", so, dlerror());
        return 3;
    }
    LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
    LOAD(fmi2DoStepTYPE *, fmi2DoStep)
    LOAD(fmi2GetRealTYPE *, fmi2GetReal)
    LOAD(fmi2TerminateTYPE *, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
    LOAD(fmi2GetBooleanStatusTYPE *, fmi2GetBooleanStatus)
    LOAD(fmi2GetRealStatusTYPE *, fmi2GetRealStatus)
    const char *probe = getenv("HOST_PROBE_STEP");

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (int k = 0; k < ninst; k++) {
        char name[64];
        snprintf(name, sizeof name, "inst%d", k);
        fmi2Component c = fmi2Instantiate(name, fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
        if (!c) {
            fprintf(stdout, "HOST: fmi2Instantiate(%s) returned NULL\n", name);
            fflush(stdout);
            return 4;
        }
        CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(fmi2EnterInitializationMode(c));
        CHECK(fmi2ExitInitializationMode(c));
        double t = 0.0;
        for (int i = 0; i < nsteps; i++) {
            CHECK(fmi2DoStep(c, t, h, fmi2True));
            t = (i + 1) * h; /* integer step count, no float accumulation */
        }
        if (probe) {
            fmi2Status ps = fmi2DoStep(c, t, atof(probe), fmi2True);
            fmi2Boolean term = fmi2False;
            fmi2Real last = -1.0;
            fmi2Status rs = fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &last);
            fmi2Status bs = fmi2GetBooleanStatus(c, fmi2Terminated, &term);
            fprintf(stdout, "PROBE status=%d last_status=%d last=%.17g terminated_status=%d terminated=%d\n", (int)ps,
                    (int)rs, last, (int)bs, (int)term);
            fmi2Status rt = fmi2DoStep(c, t, h, fmi2True);
            fprintf(stdout, "RETRY status=%d\n", (int)rt);
            fflush(stdout);
            if (rt == fmi2OK) t += h;
        }
        if (nvr > 0) CHECK(fmi2GetReal(c, vrs, (size_t)nvr, vals));
        for (int i = 0; i < nvr; i++) fprintf(stdout, "RESULT %s t=%.17g vr=%u value=%.17g\n", name, t, vrs[i], vals[i]);
        CHECK(fmi2Terminate(c));
        fmi2FreeInstance(c);
        fprintf(stdout, "HOST: %s done\n", name);
        fflush(stdout);
    }
    dlclose(lib);
    fprintf(stdout, "HOST DONE\n");
    fflush(stdout);
    if (getenv("HOST_QUICK_EXIT")) {
        /* Workaround for hosts of pythonfmu 0.7.0 FMUs (docs/FMI-NOTES.md): leave without
         * running exit handlers, so the binary's ELF destructor never touches its already
         * destroyed static std::shared_ptr<PyState>. Everything is flushed above. */
        _exit(0);
    }
    return 0;
}

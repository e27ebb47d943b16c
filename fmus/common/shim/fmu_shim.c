/*
 * The binary of every dpcosim FMU on Linux: binaries/linux64/<modelIdentifier>.so.
 *
 * pythonfmu's own binary (shipped beside this one as libpythonfmu-export.so) embeds a
 * Python interpreter but does not say which one: it calls the Python C API without
 * linking libpython, and CPython then takes its prefix from the first `python3` on
 * PATH. This shim, compiled by `dpcosim build` (master/system/build.py), exports the
 * FMI 2.0 co-simulation functions and, at the first fmi2Instantiate of the process:
 *
 *   1. uses the Python that already runs in the process, if there is one (a Python
 *      host such as fmpy or libcosimpy; a second FMU in a C host); its version must
 *      be the one the FMU was built for;
 *   2. otherwise chooses an interpreter, in this order, and checks it by running it
 *      once (`python -c ...`: its version, its libpython, `import numpy, scipy`):
 *        a. $DPCOSIM_PYTHON, if set (then nothing else is tried),
 *        b. the interpreter the FMU was built with (recorded at build time),
 *        c. python3.<minor>, then python3, on PATH;
 *      loads that interpreter's libpython RTLD_GLOBAL (so the extension modules it
 *      imports later find its symbols) and sets the interpreter's own path as
 *      Python's program name, so that its prefix, standard library and
 *      site-packages (a virtual environment's included) are the interpreter's, not
 *      those of whatever `python3` comes first on PATH;
 *   3. loads pythonfmu's binary and forwards every call to it.
 *
 * If no interpreter fits, fmi2Instantiate logs one line (status fmi2Error) that says
 * what was tried, why each was refused, what the FMU needs and how to point it at a
 * Python (DPCOSIM_PYTHON), and returns NULL. Nothing is printed on the host's
 * stdout/stderr.
 *
 * Status codes. pythonfmu 0.7.0 lets a Python slave say "no" only through doStep
 * (returning false, which it reports as fmi2Discard *and* as fmi2Terminated = true),
 * and ignores what the other callbacks return (docs/FMI-NOTES.md). The adapter
 * (fmus/common/adapter.py) keeps a verdict per instance that this shim reads through
 * a private Integer value reference (DPC_STATUS_VR, not in the modelDescription):
 *   0 OK, 1 the last call was refused and changed nothing (a retry with other
 *   arguments may succeed), 2 the instance cannot go on (configuration refused,
 *   model state not usable) until a valid FMU state is set or it is reset.
 * From it: fmi2DoStep returns fmi2Discard for 1 and fmi2Error for 2;
 * fmi2GetBooleanStatus(fmi2Terminated) answers fmi2True only for 2;
 * fmi2ExitInitializationMode returns fmi2Error for 2; fmi2SetFMUstate returns
 * fmi2Error for a refused state (1), with the instance left as it was.
 *
 * Compile-time definitions (set by the build): DPC_MODEL, DPC_PY_VERSION ("3.11"),
 * DPC_RECORDED_PYTHON, DPC_REAL_BINARY, DPC_STATUS_VR.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <wchar.h>

#include "fmi2Functions.h"

#ifndef DPC_MODEL
#define DPC_MODEL "fmu"
#endif
#ifndef DPC_PY_VERSION
#define DPC_PY_VERSION "3.11"
#endif
#ifndef DPC_RECORDED_PYTHON
#define DPC_RECORDED_PYTHON ""
#endif
#ifndef DPC_REAL_BINARY
#define DPC_REAL_BINARY "libpythonfmu-export.so"
#endif
#ifndef DPC_STATUS_VR
#define DPC_STATUS_VR 2147483000u
#endif

extern char **environ;

/* ------------------------------------------------------------------ the real binary */
static struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} R;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int load_state = 0; /* 0 not tried, 1 loaded, -1 failed (reason in load_error) */
static char load_error[8192];
static wchar_t *program_name; /* kept for the life of the process, as Python requires */

/* One instance: pythonfmu's component and the host's callbacks (pythonfmu keeps a
 * pointer to the callbacks struct it is given, so ours lives as long as the instance). */
typedef struct {
    fmi2Component real;
    fmi2CallbackFunctions cb; /* the host's, copied */
    int verdict; /* the adapter's verdict after the last call that can refuse */
} Inst;

#define I(c) ((Inst *)(c))

/* ------------------------------------------------------------------ text helpers */
static void append(char *buf, size_t size, const char *fmt, ...) {
    size_t n = strlen(buf);
    if (n + 1 >= size) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf + n, size - n, fmt, ap);
    va_end(ap);
}

/* '%' would be read as a format directive by hosts that format log messages */
static void no_percent(char *s) {
    for (; *s; s++)
        if (*s == '%') *s = '?';
}

/* ------------------------------------------------------------------ probing a Python */
static const char PROBE[] =
    "import sys\n"
    "print('version=%d.%d' % sys.version_info[:2])\n"
    "lib = ''\n"
    "try:\n"
    "    for line in open('/proc/self/maps'):\n"
    "        p = line.split()\n"
    "        if len(p) >= 6 and '/libpython' in p[5] and '.so' in p[5]:\n"
    "            lib = p[5]\n"
    "            break\n"
    "except OSError:\n"
    "    pass\n"
    "if not lib:\n"
    "    import os, sysconfig\n"
    "    d = sysconfig.get_config_var('LIBDIR') or ''\n"
    "    for n in (sysconfig.get_config_var('INSTSONAME'), sysconfig.get_config_var('LDLIBRARY')):\n"
    "        if n and '.so' in n and os.path.isfile(os.path.join(d, n)):\n"
    "            lib = os.path.join(d, n)\n"
    "            break\n"
    "print('libpython=' + lib)\n"
    "for m in ('numpy', 'scipy'):\n"
    "    try:\n"
    "        print(m + '=' + __import__(m).__version__)\n"
    "    except Exception as e:\n"
    "        print(m + '=!' + (str(e) or type(e).__name__).replace(chr(10), ' '))\n";

typedef struct {
    char version[32], libpython[PATH_MAX], numpy[512], scipy[512];
} Probe;

static void field(const char *out, const char *key, char *dst, size_t size) {
    size_t k = strlen(key);
    dst[0] = 0;
    for (const char *p = out; p && *p;) {
        const char *e = strchr(p, '\n');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (len > k && strncmp(p, key, k) == 0 && p[k] == '=') {
            size_t n = len - k - 1 < size - 1 ? len - k - 1 : size - 1;
            memcpy(dst, p + k + 1, n);
            dst[n] = 0;
            return;
        }
        p = e ? e + 1 : NULL;
    }
}

/* Run `exe -c PROBE`; 0 and *pr filled if it ran, else -1 and why in err. */
static int run_probe(const char *exe, Probe *pr, char *err, size_t errsize) {
    int fd[2];
    if (pipe(fd) != 0) {
        snprintf(err, errsize, "cannot run it (pipe: %s)", strerror(errno));
        return -1;
    }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
    posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addclose(&fa, fd[0]);
    posix_spawn_file_actions_addclose(&fa, fd[1]);
    char *argv[] = {(char *)exe, "-c", (char *)PROBE, NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, exe, &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    close(fd[1]);
    if (rc != 0) {
        close(fd[0]);
        snprintf(err, errsize, "cannot run it (%s)", strerror(rc));
        return -1;
    }
    char out[8192];
    size_t n = 0;
    for (;;) {
        ssize_t r = read(fd[0], out + n, sizeof out - 1 - n);
        if (r > 0) {
            n += (size_t)r;
            if (n >= sizeof out - 1) break;
        } else if (r == 0 || errno != EINTR) {
            break;
        }
    }
    out[n] = 0;
    close(fd[0]);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    field(out, "version", pr->version, sizeof pr->version);
    field(out, "libpython", pr->libpython, sizeof pr->libpython);
    field(out, "numpy", pr->numpy, sizeof pr->numpy);
    field(out, "scipy", pr->scipy, sizeof pr->scipy);
    if (!pr->version[0]) {
        snprintf(err, errsize, "it did not run as a Python (exit status %d)",
                 WIFEXITED(status) ? WEXITSTATUS(status) : -1);
        return -1;
    }
    return 0;
}

/* Is the Python `exe` suitable? 0 yes (its libpython in lib), else -1 and why. */
static int check_python(const char *exe, char *lib, size_t libsize, char *why, size_t whysize) {
    if (access(exe, X_OK) != 0) {
        snprintf(why, whysize, "not usable (%s)", strerror(errno));
        return -1;
    }
    Probe pr;
    if (run_probe(exe, &pr, why, whysize) != 0) return -1;
    if (strcmp(pr.version, DPC_PY_VERSION) != 0) {
        snprintf(why, whysize, "Python %s, not %s", pr.version, DPC_PY_VERSION);
        return -1;
    }
    why[0] = 0;
    if (pr.numpy[0] == '!' || !pr.numpy[0]) append(why, whysize, "no numpy (%s)", pr.numpy[0] ? pr.numpy + 1 : "?");
    if (pr.scipy[0] == '!' || !pr.scipy[0])
        append(why, whysize, "%sno scipy (%s)", why[0] ? ", " : "", pr.scipy[0] ? pr.scipy + 1 : "?");
    if (why[0]) return -1;
    if (!pr.libpython[0]) {
        snprintf(why, whysize, "Python %s without a shared libpython (a statically linked interpreter)", pr.version);
        return -1;
    }
    snprintf(lib, libsize, "%s", pr.libpython);
    return 0;
}

/* The first executable `name` on PATH, as an absolute path in out; 0 if found. */
static int which(const char *name, char *out, size_t size) {
    const char *path = getenv("PATH");
    if (!path) return -1;
    while (*path) {
        const char *e = strchr(path, ':');
        size_t len = e ? (size_t)(e - path) : strlen(path);
        if (len > 0 && len < size - strlen(name) - 2) {
            char cand[PATH_MAX];
            snprintf(cand, sizeof cand, "%.*s/%s", (int)len, path, name);
            if (access(cand, X_OK) == 0) {
                int n;
                if (cand[0] != '/') {
                    char cwd[PATH_MAX];
                    if (!getcwd(cwd, sizeof cwd)) return -1;
                    n = snprintf(out, size, "%s/%s", cwd, cand);
                } else {
                    n = snprintf(out, size, "%s", cand);
                }
                return n > 0 && (size_t)n < size ? 0 : -1;
            }
        }
        if (!e) break;
        path = e + 1;
    }
    return -1;
}

/* ------------------------------------------------------------------ loading */
static int set_program_name(void *scope, const char *exe) {
    typedef wchar_t *(*decode_t)(const char *, size_t *);
    typedef void (*setname_t)(const wchar_t *);
    decode_t decode = (decode_t)dlsym(scope, "Py_DecodeLocale");
    setname_t setname = (setname_t)dlsym(scope, "Py_SetProgramName");
    if (!decode || !setname) return -1;
    program_name = decode(exe, NULL);
    if (!program_name) return -1;
    setname(program_name);
    return 0;
}

static int choose_python(void) {
    char lib[PATH_MAX], why[2048], exe[PATH_MAX];
    char tried[6144] = "";
    const char *env = getenv("DPCOSIM_PYTHON");
    int found = 0;
    if (env && *env) {
        snprintf(exe, sizeof exe, "%s", env);
        if (check_python(exe, lib, sizeof lib, why, sizeof why) == 0)
            found = 1;
        else
            append(tried, sizeof tried, "DPCOSIM_PYTHON=%s: %s", exe, why);
    } else {
        const char *recorded = DPC_RECORDED_PYTHON;
        if (recorded[0]) {
            snprintf(exe, sizeof exe, "%s", recorded);
            if (check_python(exe, lib, sizeof lib, why, sizeof why) == 0)
                found = 1;
            else
                append(tried, sizeof tried, "the build's Python %s: %s", exe, why);
        }
        const char *names[] = {"python" DPC_PY_VERSION, "python3"};
        for (int i = 0; i < 2 && !found; i++) {
            if (which(names[i], exe, sizeof exe) != 0) {
                append(tried, sizeof tried, "%s%s on PATH: not found", tried[0] ? "; " : "", names[i]);
                continue;
            }
            if (check_python(exe, lib, sizeof lib, why, sizeof why) == 0)
                found = 1;
            else
                append(tried, sizeof tried, "%s%s on PATH = %s: %s", tried[0] ? "; " : "", names[i], exe, why);
        }
    }
    if (!found) {
        snprintf(load_error, sizeof load_error,
                 "%s: no suitable Python found: the FMU needs Python %s with numpy and scipy and a shared libpython; "
                 "tried %s; set DPCOSIM_PYTHON to such an interpreter (e.g. DPCOSIM_PYTHON=/path/to/venv/bin/python)",
                 DPC_MODEL, DPC_PY_VERSION, tried[0] ? tried : "nothing");
        return -1;
    }
    if (!dlopen(lib, RTLD_NOW | RTLD_GLOBAL)) {
        load_error[0] = 0;
        append(load_error, sizeof load_error, "%s: cannot load %s, the libpython of %s: %s", DPC_MODEL, lib, exe,
               dlerror());
        return -1;
    }
    if (set_program_name(RTLD_DEFAULT, exe) != 0) {
        snprintf(load_error, sizeof load_error, "%s: %s does not export Py_SetProgramName", DPC_MODEL, lib);
        return -1;
    }
    return 0;
}

/* The Python already in the process (a Python host, or an FMU loaded before): 1 if it runs
 * and is of the right version, 2 if its libpython is loaded but not started, 0 if there is
 * none, -1 (why in load_error) if it is of another version. */
static int python_in_process(void) {
    typedef int (*isinit_t)(void);
    typedef const char *(*version_t)(void);
    isinit_t isinit = (isinit_t)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    version_t version = (version_t)dlsym(RTLD_DEFAULT, "Py_GetVersion");
    if (!isinit || !version) return 0;
    if (!isinit()) return 2; /* libpython loaded, Python not started: choose the interpreter for its paths */
    const char *v = version();
    size_t k = strlen(DPC_PY_VERSION);
    if (strncmp(v, DPC_PY_VERSION, k) != 0 || v[k] != '.') {
        char head[64];
        snprintf(head, sizeof head, "%.*s", (int)strcspn(v, " "), v);
        snprintf(load_error, sizeof load_error,
                 "%s: this process already runs Python %s; the FMU needs Python %s (run it in a host with that Python, "
                 "or in a process without Python and DPCOSIM_PYTHON set)",
                 DPC_MODEL, head, DPC_PY_VERSION);
        return -1;
    }
    return 1;
}

static int load_real(void) {
    Dl_info info;
    if (!dladdr((void *)&load_real, &info) || !info.dli_fname) {
        snprintf(load_error, sizeof load_error, "%s: cannot find the FMU's own binary (dladdr)", DPC_MODEL);
        return -1;
    }
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash)
        snprintf(slash + 1, sizeof path - (size_t)(slash + 1 - path), "%s", DPC_REAL_BINARY);
    else
        snprintf(path, sizeof path, "%s", DPC_REAL_BINARY);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL | RTLD_NODELETE);
    if (!h) {
        snprintf(load_error, sizeof load_error, "%s: cannot load pythonfmu's binary %s: %s", DPC_MODEL, path, dlerror());
        return -1;
    }
#define SYM(f)                                                                                         \
    if (!(*(void **)&R.f = dlsym(h, "fmi2" #f))) {                                                    \
        snprintf(load_error, sizeof load_error, "%s: %s does not export fmi2" #f, DPC_MODEL, path);  \
        return -1;                                                                                     \
    }
    SYM(Instantiate) SYM(FreeInstance) SYM(SetDebugLogging) SYM(SetupExperiment) SYM(EnterInitializationMode)
    SYM(ExitInitializationMode) SYM(Terminate) SYM(Reset) SYM(GetReal) SYM(GetInteger) SYM(GetBoolean)
    SYM(GetString) SYM(SetReal) SYM(SetInteger) SYM(SetBoolean) SYM(SetString) SYM(GetFMUstate) SYM(SetFMUstate)
    SYM(FreeFMUstate) SYM(SerializedFMUstateSize) SYM(SerializeFMUstate) SYM(DeSerializeFMUstate)
    SYM(GetDirectionalDerivative) SYM(SetRealInputDerivatives) SYM(GetRealOutputDerivatives) SYM(DoStep)
    SYM(CancelStep) SYM(GetStatus) SYM(GetRealStatus) SYM(GetIntegerStatus) SYM(GetBooleanStatus)
    SYM(GetStringStatus)
#undef SYM
    return 0;
}

static int load(void) {
    pthread_mutex_lock(&load_lock);
    if (load_state == 0) {
        int present = python_in_process();
        int ok = present >= 0 && (present == 1 || choose_python() == 0) && load_real() == 0;
        /* present == 2: choose_python() sets the chosen interpreter's paths; dlopen of the same
         * libpython file returns the one already loaded */
        load_state = ok ? 1 : -1;
        no_percent(load_error);
    }
    int s = load_state;
    pthread_mutex_unlock(&load_lock);
    return s;
}

/* ------------------------------------------------------------------ the adapter's verdict */
static int verdict(Inst *x) {
    const fmi2ValueReference vr = DPC_STATUS_VR;
    fmi2Integer v = 0;
    if (R.GetInteger(x->real, &vr, 1, &v) != fmi2OK) return 0;
    x->verdict = (int)v;
    return (int)v;
}

/* ------------------------------------------------------------------ the FMI functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (load() != 1) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", load_error);
        return NULL;
    }
    Inst *x = (Inst *)calloc(1, sizeof *x);
    if (!x) return NULL;
    x->cb = *functions;
    x->real = R.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &x->cb, visible, loggingOn);
    if (!x->real) {
        free(x);
        return NULL;
    }
    return x;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    R.FreeInstance(I(c)->real);
    free(c);
}

#define FWD(call) return R.call

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    FWD(SetDebugLogging(I(c)->real, on, n, cats));
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    FWD(SetupExperiment(I(c)->real, tolDefined, tol, start, stopDefined, stop));
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { FWD(EnterInitializationMode(I(c)->real)); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    fmi2Status s = R.ExitInitializationMode(I(c)->real);
    if (s == fmi2OK && verdict(I(c)) == 2) return fmi2Error; /* configuration refused, logged by the adapter */
    return s;
}
fmi2Status fmi2Terminate(fmi2Component c) { FWD(Terminate(I(c)->real)); }
fmi2Status fmi2Reset(fmi2Component c) {
    I(c)->verdict = 0;
    FWD(Reset(I(c)->real));
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    FWD(GetReal(I(c)->real, vr, n, v));
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    FWD(GetInteger(I(c)->real, vr, n, v));
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    FWD(GetBoolean(I(c)->real, vr, n, v));
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    FWD(GetString(I(c)->real, vr, n, v));
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    FWD(SetReal(I(c)->real, vr, n, v));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    FWD(SetInteger(I(c)->real, vr, n, v));
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    FWD(SetBoolean(I(c)->real, vr, n, v));
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    FWD(SetString(I(c)->real, vr, n, v));
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { FWD(GetFMUstate(I(c)->real, s)); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    fmi2Status st = R.SetFMUstate(I(c)->real, s);
    if (st == fmi2OK && verdict(I(c)) == 1) return fmi2Error; /* refused, the instance as it was; logged */
    return st;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { FWD(FreeFMUstate(I(c)->real, s)); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    FWD(SerializedFMUstateSize(I(c)->real, s, n));
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    FWD(SerializeFMUstate(I(c)->real, s, b, n));
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    FWD(DeSerializeFMUstate(I(c)->real, b, n, s));
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    FWD(GetDirectionalDerivative(I(c)->real, u, nu, z, nz, dv, dz));
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    FWD(SetRealInputDerivatives(I(c)->real, vr, n, order, v));
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    FWD(GetRealOutputDerivatives(I(c)->real, vr, n, order, v));
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    fmi2Status s = R.DoStep(I(c)->real, t, h, noSetPrior);
    if (s == fmi2Discard && verdict(I(c)) == 2) return fmi2Error; /* the instance cannot go on */
    if (s == fmi2OK) I(c)->verdict = 0;
    return s;
}
fmi2Status fmi2CancelStep(fmi2Component c) { FWD(CancelStep(I(c)->real)); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    FWD(GetStatus(I(c)->real, k, v));
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    FWD(GetRealStatus(I(c)->real, k, v));
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    FWD(GetIntegerStatus(I(c)->real, k, v));
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k == fmi2Terminated && v) {
        /* pythonfmu answers true after every Discard; only an instance that cannot go on wants to stop */
        *v = I(c)->verdict == 2 ? fmi2True : fmi2False;
        return fmi2OK;
    }
    FWD(GetBooleanStatus(I(c)->real, k, v));
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    FWD(GetStringStatus(I(c)->real, k, v));
}

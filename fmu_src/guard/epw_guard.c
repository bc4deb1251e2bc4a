/*
 * EnginePylonWing FMU guard: the FMI 2.0 co-simulation entry points of the
 * Python FMU, in front of pythonfmu's own library.
 *
 * pythonfmu 0.7.0's library (shipped beside this one as
 * EPW_INNER_NAME.so / .dll) maps every Python exception to fmi2Fatal and
 * cannot return fmi2Error or fmi2Warning at all; after a fatal status it has
 * released the Python instance, and the next call on it reads freed memory.
 * This wrapper:
 *
 *   - returns the status the Python slave means: the slave logs each problem
 *     with its status (warning, discard, error), the wrapper sees the log
 *     (it always asks the library for every message; errors and discarded
 *     steps always reach the host, other messages only what the host asked
 *     for with loggingOn and its categories) and returns the worst status logged
 *     during the call, or the library's own when that is worse;
 *   - never calls into an instance again after a fatal status (every later
 *     call is an error, freeing it frees only the wrapper's part);
 *   - checks what the host hands in before the library sees it: the
 *     instance pointer (instances live in a registry: an unknown or freed
 *     pointer is an error, a second free is ignored), null arrays, the FMU
 *     state pointers (each instance knows the states it made), the size of
 *     a serialisation buffer, the GUID at instantiation and, with the
 *     native FMU's rules and messages (fmu_src/native/epw_fmi_args.h), the
 *     other arguments of fmi2Instantiate: pythonfmu aborts on a NULL
 *     instance name and crashes on a location that is not a folder of
 *     this FMU, so those never reach it (it gets the decoded folder as a
 *     file:// URI);
 *   - passes message text to the host's logger as "%s" (pythonfmu passes it
 *     as the format string);
 *   - says what a host that cannot run the embedded Python is missing, each
 *     case by name (see "the Python in the process" below): no Python
 *     library loaded (LD_PRELOAD), a Python older than the package supports,
 *     a Python that did not find its own standard library (PYTHONHOME), or
 *     numpy / scipy not importable (PYTHONPATH).
 *
 * C99, libc (and libdl / kernel32) only.  It holds no model data.
 */

#ifndef _WIN32
#define _GNU_SOURCE     /* dladdr */
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#include <pthread.h>
#include <unistd.h>     /* access */
#endif

#include "fmi2Functions.h"
#include "epw_fmi_args.h"   /* fmu_src/native/: the rules for fmi2Instantiate's arguments, shared */

#ifndef EPW_INNER_NAME
#define EPW_INNER_NAME "EnginePylonWing_pythonfmu"
#endif
#ifndef EPW_GUID
#define EPW_GUID ""
#endif
/* what resources/ holds (build_fmu.py passes the names it builds with) */
#ifndef EPW_SLAVE_SCRIPT
#define EPW_SLAVE_SCRIPT "EnginePylonWing.py"
#endif
#ifndef EPW_MODEL_PACKAGE
#define EPW_MODEL_PACKAGE "epw_mmae"
#endif
/* The oldest Python the package supports: build_fmu.py passes it from the
 * distribution's requires-python (pyproject.toml), the one place it is
 * written. */
#if !defined(EPW_PYTHON_MIN_MAJOR) || !defined(EPW_PYTHON_MIN_MINOR)
#error "EPW_PYTHON_MIN_MAJOR/MINOR undefined: build_fmu.py sets them from requires-python"
#endif
#define EPW_STR_(x) #x
#define EPW_STR(x) EPW_STR_(x)
#define EPW_PYTHON_MIN EPW_STR(EPW_PYTHON_MIN_MAJOR) "." EPW_STR(EPW_PYTHON_MIN_MINOR)
/* the end of every message about the host's Python */
#define HOST_ENV_HINT "run `python -m harness host-env` in the venv that has the FMU's " \
                      "dependencies"

#define GUARD_MAGIC 0x45505747u       /* "EPWG" */
#define MAX_STATE_BYTES ((size_t)64 << 20)

/* ------------------------------------------------------------------------ */
/* the library behind                                                        */
/* ------------------------------------------------------------------------ */

typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *getReal;
    fmi2GetIntegerTYPE *getInteger;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2GetStringTYPE *getString;
    fmi2SetRealTYPE *setReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *serializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *deSerializeFMUstate;
    fmi2DoStepTYPE *doStep;
    fmi2GetRealStatusTYPE *getRealStatus;
    fmi2GetBooleanStatusTYPE *getBooleanStatus;
} Inner;

static Inner inner;
static int inner_loaded = 0;
static char inner_error[8192];

#ifdef _WIN32
static HMODULE inner_handle = NULL;
static CRITICAL_SECTION guard_lock;
static LONG lock_ready = 0;
static void lock(void)
{
    if (InterlockedCompareExchange(&lock_ready, 1, 0) == 0) {
        InitializeCriticalSection(&guard_lock);
        InterlockedExchange(&lock_ready, 2);
    }
    while (lock_ready != 2) Sleep(0);
    EnterCriticalSection(&guard_lock);
}
static void unlock(void) { LeaveCriticalSection(&guard_lock); }
static void *inner_symbol(const char *name) { return (void *)GetProcAddress(inner_handle, name); }
#else
static void *inner_handle = NULL;
static pthread_mutex_t guard_lock = PTHREAD_MUTEX_INITIALIZER;
static void lock(void) { pthread_mutex_lock(&guard_lock); }
static void unlock(void) { pthread_mutex_unlock(&guard_lock); }
static void *inner_symbol(const char *name) { return dlsym(inner_handle, name); }
#endif

#ifndef _WIN32
static void (*inner_finalize)(void) = NULL;
static int exit_hook_registered = 0;

/* At exit (or when this library is unloaded): end pythonfmu's Python state
 * while its static objects are alive (see load_inner). */
static void guard_finalize_inner(void)
{
    if (inner_finalize) inner_finalize();
}
#endif

/* ------------------------------------------------------------------------ */
/* the Python in the process                                                 */
/* ------------------------------------------------------------------------ */
/*
 * pythonfmu's library embeds Python without linking it: a C host loads the
 * Python library first (Linux: LD_PRELOAD); Python then takes its standard
 * library from PYTHONHOME or, without it, from beside the first `python3` on
 * PATH (pythonfmu sets no program name), and the packages from PYTHONPATH.
 * What a C host meets (pythonfmu 0.7.0; CPython 3.10, 3.11, 3.13; tests/test_host_env.py):
 *
 *   - no Python library: dlopen of pythonfmu's library fails, "undefined
 *     symbol: _Py_NoneStruct";
 *   - PYTHONHOME not set and the first python3 on PATH of another
 *     installation of the same version (e.g. /usr/bin/python3 with a pyenv
 *     or python.org libpython): Python starts with that installation's
 *     standard library and the slave's import fails, "No module named
 *     '_struct'"; pythonfmu's fmi2Instantiate logs it as fatal, returns NULL;
 *   - no standard library of that version where Python looks: "Fatal Python
 *     error: init_fs_encoding ... No module named 'encodings'", and Python
 *     exits the process (status 1) inside fmi2Instantiate;
 *   - numpy or scipy not on PYTHONPATH: "No module named 'numpy'" from the
 *     slave, fmi2Instantiate returns NULL.
 *
 * The guard checks what it can before Python starts (a Python library in the
 * process, its version, a PYTHONHOME with its standard library), names the
 * missing piece when the slave's import fails, and, if Python exits the
 * process while starting, says why on stderr from an exit handler.
 */

/* a message built in parts, truncated at the buffer's end */
typedef struct {
    char *buf;
    size_t cap, len;
} Text;

static void add(Text *t, const char *fmt, ...)
{
    va_list ap;
    int n;
    if (t->len + 1 >= t->cap) return;
    va_start(ap, fmt);
    n = vsnprintf(t->buf + t->len, t->cap - t->len, fmt, ap);
    va_end(ap);
    if (n > 0) t->len = (size_t)n >= t->cap - t->len ? t->cap - 1 : t->len + (size_t)n;
}

static void add_home(Text *t)
{
    const char *home = getenv("PYTHONHOME");
    if (home && home[0])
        add(t, "PYTHONHOME is '%s'", home);
    else
        add(t, "PYTHONHOME is not set");
}

static void add_pythonpath(Text *t)
{
    const char *path = getenv("PYTHONPATH");
    if (path && path[0])
        add(t, "PYTHONPATH is '%s'", path);
    else
        add(t, "PYTHONPATH is not set");
}

/* The top-level module of the first "No module named 'x.y'" in text into
 * out ("" if there is none). */
static void missing_module(const char *text, char *out, size_t n)
{
    static const char key[] = "No module named '";
    const char *k = text ? strstr(text, key) : NULL;
    size_t i = 0;
    out[0] = '\0';
    if (!k) return;
    k += sizeof key - 1;
    while (k[i] && k[i] != '\'' && k[i] != '.' && i + 1 < n) {
        out[i] = k[i];
        i++;
    }
    out[i] = '\0';
}

/* numpy and scipy (and on Python 3.10 tomli): what the host's environment
 * must provide; the FMU brings pythonfmu and the model package itself. */
static int dependency_module(const char *m)
{
    return strcmp(m, "numpy") == 0 || strcmp(m, "scipy") == 0 || strcmp(m, "tomli") == 0;
}

/* modules the FMU ships in resources/: their absence is not the host's */
static int own_module(const char *m)
{
    return strcmp(m, "pythonfmu") == 0 || strncmp(m, "epw_", 4) == 0 ||
           strncmp(m, "EnginePylonWing", 15) == 0;
}

#ifndef _WIN32
typedef struct {
    int loaded;              /* the Python C API is in the process */
    int initialized;         /* Python runs already (the host's, or an earlier instance's) */
    int major, minor;        /* its version (0: unknown) */
    char version[64];        /* e.g. "3.11.7" */
    char file[4096];         /* the file that holds it: libpython3.X.so.1.0, or the host */
    char prefix[4096];       /* the installation of that file (its standard library), or "" */
    char path_python[4096];  /* the first python3 on PATH, or "" */
} PyInfo;

static void *py_sym(const char *name) { return dlsym(RTLD_DEFAULT, name); }

/* Does prefix[0..len) hold the standard library of Python major.minor?  The
 * landmark Python looks for: lib/pythonX.Y/os.py (lib64/ where that is the
 * platform's library folder), or the zipped lib/pythonXY.zip. */
static int has_stdlib(const char *prefix, size_t len, int major, int minor)
{
    char p[4200];
    if (len == 0 || len > 4000) return 0;
    snprintf(p, sizeof p, "%.*s/lib/python%d.%d/os.py", (int)len, prefix, major, minor);
    if (access(p, F_OK) == 0) return 1;
    snprintf(p, sizeof p, "%.*s/lib64/python%d.%d/os.py", (int)len, prefix, major, minor);
    if (access(p, F_OK) == 0) return 1;
    snprintf(p, sizeof p, "%.*s/lib/python%d%d.zip", (int)len, prefix, major, minor);
    return access(p, F_OK) == 0;
}

static void python_info(PyInfo *p)
{
    int (*is_init)(void);
    const char *(*get_version)(void);
    Dl_info di;
    memset(p, 0, sizeof *p);
    *(void **)(&is_init) = py_sym("Py_IsInitialized");
    *(void **)(&get_version) = py_sym("Py_GetVersion");
    {   /* the first python3 on PATH: where Python looks without PYTHONHOME */
        const char *path = getenv("PATH");
        while (path && *path) {
            size_t n = strcspn(path, ":");
            if (n > 0 && n < 4000) {
                snprintf(p->path_python, sizeof p->path_python, "%.*s/python3", (int)n, path);
                if (access(p->path_python, X_OK) == 0) break;
            }
            p->path_python[0] = '\0';
            path += n;
            if (*path == ':') path++;
        }
    }
    if (!is_init) return;
    p->loaded = 1;
    p->initialized = is_init() != 0;
    if (get_version) {
        const char *v = get_version();
        size_t k = 0;
        while (v && v[k] && v[k] != ' ' && k + 1 < sizeof p->version) {
            p->version[k] = v[k];
            k++;
        }
        p->version[k] = '\0';
        if (sscanf(p->version, "%d.%d", &p->major, &p->minor) != 2) p->major = p->minor = 0;
    }
    if (dladdr(*(void **)(&is_init), &di) && di.dli_fname && di.dli_fname[0]) {
        char dir[4096];
        int level;
        if (!realpath(di.dli_fname, p->file))
            snprintf(p->file, sizeof p->file, "%s", di.dli_fname);
        /* its installation: the nearest folder above it with its standard
         * library (prefix/lib/libpython3.X.so, or /usr/lib/<multiarch>/) */
        memcpy(dir, p->file, sizeof dir);
        for (level = 0; p->major && level < 4; level++) {
            char *slash = strrchr(dir, '/');
            if (!slash || slash == dir) break;
            *slash = '\0';
            if (has_stdlib(dir, strlen(dir), p->major, p->minor)) {
                memcpy(p->prefix, dir, sizeof p->prefix);
                break;
            }
        }
    }
}

static void add_python(Text *t, const PyInfo *p)
{
    add(t, "the Python in this process (Python %s, %s)", p->version[0] ? p->version : "?",
        p->file[0] ? p->file : "file unknown");
}

/* sys.base_prefix of the running Python into out: where it took its standard
 * library from (0 if Python is not running). */
static int python_base_prefix(char *out, size_t n)
{
    int (*is_init)(void);
    int (*ensure)(void);
    void (*release)(int);
    void *(*sys_get)(const char *);
    const char *(*as_utf8)(void *);
    void (*clear)(void);
    const char *s = NULL;
    void *o;
    int st;
    *(void **)(&is_init) = py_sym("Py_IsInitialized");
    *(void **)(&ensure) = py_sym("PyGILState_Ensure");
    *(void **)(&release) = py_sym("PyGILState_Release");
    *(void **)(&sys_get) = py_sym("PySys_GetObject");
    *(void **)(&as_utf8) = py_sym("PyUnicode_AsUTF8");
    *(void **)(&clear) = py_sym("PyErr_Clear");
    out[0] = '\0';
    if (!is_init || !ensure || !release || !sys_get || !as_utf8 || !clear || !is_init())
        return 0;
    st = ensure();
    o = sys_get("base_prefix");
    if (o) s = as_utf8(o);
    if (s)
        snprintf(out, n, "%s", s);
    else
        clear();
    release(st);
    return s != NULL;
}

/* Before Python starts: a version the package supports, and a PYTHONHOME,
 * if set, that has the standard library (else Python exits the process). */
static int python_ready(const PyInfo *p, Text *t)
{
    const char *home = getenv("PYTHONHOME");
    if (p->major && (p->major < EPW_PYTHON_MIN_MAJOR ||
                     (p->major == EPW_PYTHON_MIN_MAJOR && p->minor < EPW_PYTHON_MIN_MINOR))) {
        add_python(t, p);
        add(t, " is older than the Python " EPW_PYTHON_MIN "+ this FMU needs: preload the "
            "library of a Python " EPW_PYTHON_MIN "+ that has numpy and scipy (LD_PRELOAD), "
            "with PYTHONHOME and PYTHONPATH for it; " HOST_ENV_HINT);
        return 0;
    }
    if (!p->initialized && p->major && home && home[0] &&
        !has_stdlib(home, strcspn(home, ":"), p->major, p->minor)) {
        add(t, "PYTHONHOME is '%s', which has no standard library of Python %d.%d (no "
            "lib/python%d.%d/os.py there): Python would exit the process at start (\"No module "
            "named 'encodings'\"). Set PYTHONHOME to the installation of ", home, p->major,
            p->minor, p->major, p->minor);
        add_python(t, p);
        if (p->prefix[0]) add(t, ": PYTHONHOME=%s", p->prefix);
        add(t, "; " HOST_ENV_HINT);
        return 0;
    }
    return 1;
}

/* Python exiting the process while it starts (inside pythonfmu's
 * fmi2Instantiate): the reason, written at exit on stderr. */
static volatile int python_starting = 0;
static char start_failure[8192];
static int start_hook_registered = 0;

static void guard_python_start_exit(void)
{
    if (python_starting) {
        fputs(start_failure, stderr);
        fflush(stderr);
    }
}

static void watch_python_start(const PyInfo *p)
{
    Text t = {start_failure, sizeof start_failure, 0};
    add(&t, "EnginePylonWing FMU: fmi2Instantiate: ");
    add_python(&t, p);
    add(&t, " exited the process while starting: it did not find its standard library (the "
        "\"Fatal Python error\" above). ");
    add_home(&t);
    if (!getenv("PYTHONHOME") || !getenv("PYTHONHOME")[0]) {
        if (p->path_python[0])
            add(&t, ": without it Python looks beside the first python3 on PATH (%s), then "
                "where it was built for", p->path_python);
        else
            add(&t, ": without it, and with no python3 on PATH, Python looks where it was built "
                "for");
    }
    if (p->prefix[0])
        add(&t, "; set PYTHONHOME=%s, the installation of that library", p->prefix);
    else
        add(&t, "; set PYTHONHOME to the installation of that library");
    add(&t, "; " HOST_ENV_HINT "\n");
    if (!start_hook_registered) {
        atexit(guard_python_start_exit);
        start_hook_registered = 1;
    }
    python_starting = 1;
}
#endif

/* After pythonfmu's fmi2Instantiate failed: what the slave's Python error
 * (err, the last error it logged) says the host is missing, into t; 0 when
 * it is not a missing piece of the host's (the error reached the host
 * already). */
static int explain_failure(const char *err, Text *t)
{
    char mod[128];
    int deps;
#ifndef _WIN32
    PyInfo p;
    char base[4096];
    python_info(&p);
#endif
    missing_module(err, mod, sizeof mod);
    deps = mod[0] ? dependency_module(mod)
                  : (err && strstr(err, "ImportError") &&
                     (strstr(err, "numpy") || strstr(err, "scipy")));
    if (deps) {
#ifndef _WIN32
        add_python(t, &p);
        add(t, " started, but ");
#else
        add(t, "Python started, but ");
#endif
        if (mod[0])
            add(t, "%s is not importable (No module named '%s')", mod, mod);
        else
            add(t, "numpy or scipy cannot be imported (the ImportError above)");
        add(t, ": the FMU needs numpy and scipy");
#ifndef _WIN32
        if (p.major) add(t, " built for Python %d.%d", p.major, p.minor);
        add(t, ". ");
        add_pythonpath(t);
        add(t, ": set it to the site-packages folder that has them; " HOST_ENV_HINT);
#else
        add(t, ". ");
        add_pythonpath(t);
        add(t, ": set it to the Lib\\site-packages folder that has them; " HOST_ENV_HINT);
#endif
        return 1;
    }
    if (!mod[0] || own_module(mod)) return 0;
    /* a standard-library module (_struct, encodings, ...) */
#ifndef _WIN32
    add_python(t, &p);
    add(t, " did not find its own standard library (No module named '%s')", mod);
    if (python_base_prefix(base, sizeof base)) {
        add(t, ": it took the one of %s (sys.base_prefix)", base);
        if (p.prefix[0] && strcmp(p.prefix, base) != 0)
            add(t, ", not of %s, the installation of that library", p.prefix);
    }
    add(t, ". ");
    add_home(t);
    if (!getenv("PYTHONHOME") || !getenv("PYTHONHOME")[0]) {
        if (p.path_python[0])
            add(t, ": without it Python takes the standard library beside the first python3 on "
                "PATH (%s)", p.path_python);
        else
            add(t, ": without it Python takes the standard library it was built for");
    }
    if (p.prefix[0])
        add(t, "; set PYTHONHOME=%s; " HOST_ENV_HINT, p.prefix);
    else
        add(t, "; set PYTHONHOME to the installation of that library; " HOST_ENV_HINT);
#else
    add(t, "Python did not find its own standard library (No module named '%s'). ", mod);
    add_home(t);
    add(t, ": set it to the Python installation whose python3.dll the host loads, or unset "
        "it; " HOST_ENV_HINT);
#endif
    return 1;
}

/* Load the library behind from the folder of this one (called locked). */
static int load_inner(void)
{
    if (inner_loaded) return 1;
#ifdef _WIN32
    wchar_t path[4096];
    HMODULE self = NULL;
    if (!GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS |
                                GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCWSTR)(void *)&load_inner, &self)) {
        snprintf(inner_error, sizeof inner_error, "cannot find the FMU's own library");
        return 0;
    }
    DWORD n = GetModuleFileNameW(self, path, 4096);
    if (n == 0 || n >= 4096 - 64) {
        snprintf(inner_error, sizeof inner_error, "the FMU's library path is too long");
        return 0;
    }
    wchar_t *slash = wcsrchr(path, L'\\');
    if (!slash) slash = wcsrchr(path, L'/');
    if (!slash) {
        snprintf(inner_error, sizeof inner_error, "unexpected library path");
        return 0;
    }
    swprintf(slash + 1, 4096 - (size_t)(slash + 1 - path), L"%hs.dll", EPW_INNER_NAME);
    inner_handle = LoadLibraryExW(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (!inner_handle) {
        DWORD e = GetLastError();
        Text t = {inner_error, sizeof inner_error, 0};
        add(&t, "cannot load pythonfmu's library %s.dll (error %lu", EPW_INNER_NAME,
            (unsigned long)e);
        if (e == ERROR_MOD_NOT_FOUND)
            add(&t, ": a DLL it needs was not found, python3.dll or the Visual C++ runtime");
        add(&t, "): a host needs Python " EPW_PYTHON_MIN "+ with numpy and scipy: the folder "
            "of its python3.dll on PATH and PYTHONPATH naming the Lib\\site-packages folder "
            "that has numpy and scipy; " HOST_ENV_HINT);
        return 0;
    }
#else
    Dl_info info;
    char path[4096];
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        snprintf(inner_error, sizeof inner_error, "cannot find the FMU's own library");
        return 0;
    }
    const char *slash = strrchr(info.dli_fname, '/');
    size_t dir = slash ? (size_t)(slash - info.dli_fname) + 1 : 0;
    if (dir + strlen(EPW_INNER_NAME) + 4 >= sizeof path) {
        snprintf(inner_error, sizeof inner_error, "the FMU's library path is too long");
        return 0;
    }
    memcpy(path, info.dli_fname, dir);
    snprintf(path + dir, sizeof path - dir, "%s.so", EPW_INNER_NAME);
    inner_handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!inner_handle) {
        const char *e = dlerror();
        char why[2048];
        Text t = {inner_error, sizeof inner_error, 0};
        PyInfo py;
        snprintf(why, sizeof why, "%s", e ? e : "unknown error");  /* dlsym resets it */
        python_info(&py);
        add(&t, "cannot load pythonfmu's library %s (%s): ", path, why);
        if (!py.loaded) {
            add(&t, "no Python library is loaded in this process. A C host needs the shared "
                "library of a Python " EPW_PYTHON_MIN "+ preloaded (LD_PRELOAD=.../"
                "libpython3.X.so.1.0), PYTHONHOME set to that Python's installation and "
                "PYTHONPATH to the site-packages folder that has numpy and scipy; ");
        } else {
            add_python(&t, &py);
            add(&t, " is loaded; ");
        }
        add(&t, HOST_ENV_HINT);
        return 0;
    }
#endif
#define SYM(field, name)                                                                      \
    do {                                                                                      \
        *(void **)(&inner.field) = inner_symbol(name);                                        \
        if (!inner.field) {                                                                   \
            snprintf(inner_error, sizeof inner_error, "pythonfmu's library has no %s", name); \
            return 0;                                                                         \
        }                                                                                     \
    } while (0)
    SYM(instantiate, "fmi2Instantiate");
    SYM(freeInstance, "fmi2FreeInstance");
    SYM(setupExperiment, "fmi2SetupExperiment");
    SYM(enterInitializationMode, "fmi2EnterInitializationMode");
    SYM(exitInitializationMode, "fmi2ExitInitializationMode");
    SYM(terminate, "fmi2Terminate");
    SYM(reset, "fmi2Reset");
    SYM(getReal, "fmi2GetReal");
    SYM(getInteger, "fmi2GetInteger");
    SYM(getBoolean, "fmi2GetBoolean");
    SYM(getString, "fmi2GetString");
    SYM(setReal, "fmi2SetReal");
    SYM(setInteger, "fmi2SetInteger");
    SYM(setBoolean, "fmi2SetBoolean");
    SYM(setString, "fmi2SetString");
    SYM(getFMUstate, "fmi2GetFMUstate");
    SYM(setFMUstate, "fmi2SetFMUstate");
    SYM(freeFMUstate, "fmi2FreeFMUstate");
    SYM(serializedFMUstateSize, "fmi2SerializedFMUstateSize");
    SYM(serializeFMUstate, "fmi2SerializeFMUstate");
    SYM(deSerializeFMUstate, "fmi2DeSerializeFMUstate");
    SYM(doStep, "fmi2DoStep");
    SYM(getRealStatus, "fmi2GetRealStatus");
    SYM(getBooleanStatus, "fmi2GetBooleanStatus");
#undef SYM
    inner_loaded = 1;
#ifndef _WIN32
    /* pythonfmu's library cannot be unloaded (it has unique C++ symbols, so
     * dlclose keeps it), and its unload hook (finalizePythonInterpreter,
     * an ELF destructor run by _dl_fini) assigns to its static
     * std::shared_ptr<PyState> after that object's own destructor has run
     * from the exit handlers: a write into freed memory at every process
     * exit, seen as "corrupted double-linked list" or a segfault.  Calling the
     * hook from an exit handler registered now, after the library's static
     * constructors, runs it first, while the object is alive; the later call
     * then finds it empty. */
    *(void **)(&inner_finalize) = inner_symbol("finalizePythonInterpreter");
    if (inner_finalize && !exit_hook_registered) {
        atexit(guard_finalize_inner);
        exit_hook_registered = 1;
    }
#endif
    return 1;
}

#ifndef _WIN32
/* Unload the library behind with this one (its own unload hook ends its
 * Python state).  On Windows it stays loaded: FreeLibrary from DllMain is
 * not safe. */
__attribute__((destructor)) static void guard_unload(void)
{
    if (inner_handle) {
        dlclose(inner_handle);
        inner_handle = NULL;
        inner_loaded = 0;
    }
}
#endif

/* ------------------------------------------------------------------------ */
/* instances                                                                 */
/* ------------------------------------------------------------------------ */

typedef struct Guard {
    unsigned magic;
    fmi2Component c;                 /* the library's instance */
    fmi2CallbackFunctions host;      /* the host's callbacks (copied) */
    fmi2CallbackFunctions mine;      /* what the library gets: our logger */
    char *name;
    int logging;                     /* the host's loggingOn */
    size_t ncat;
    char **cats;                     /* the host's categories (none: all) */
    int dead;                        /* the library returned fmi2Fatal */
    fmi2Status worst;                /* worst status logged during the current call */
    fmi2FMUstate *states;            /* the states this instance made */
    size_t nstates, capstates;
    char last_error[2048];           /* the last error or fatal message the library logged */
    struct Guard *next;
} Guard;

static Guard *registry = NULL;

static Guard *lookup(fmi2Component c)
{
    Guard *g;
    if (!c) return NULL;
    lock();
    for (g = registry; g; g = g->next)
        if ((void *)g == c) break;
    unlock();
    return (g && g->magic == GUARD_MAGIC) ? g : NULL;
}

static int category_on(const Guard *g, const char *cat)
{
    size_t k;
    if (!g->logging) return 0;
    if (g->ncat == 0) return 1;
    for (k = 0; k < g->ncat; k++) {
        if (strcmp(g->cats[k], "logAll") == 0) return 1;
        if (cat && strcmp(g->cats[k], cat) == 0) return 1;
    }
    return 0;
}

/* Errors and discarded steps always reach the host; the rest only when it
 * turned logging on (and asked for the category). */
static int forward(const Guard *g, fmi2Status s, const char *cat)
{
    return (s >= fmi2Discard && s != fmi2Pending) || category_on(g, cat);
}

static const char *status_category(fmi2Status s)
{
    switch (s) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* The library's messages: remember the worst status, forward what the host
 * asked for.  pythonfmu passes the text as the format with no arguments. */
static void guard_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    Guard *g = (Guard *)env;
    (void)name;
    if (!g || g->magic != GUARD_MAGIC) return;
    if (status > g->worst && status != fmi2Pending) g->worst = status;
    if (status >= fmi2Error && status != fmi2Pending)
        snprintf(g->last_error, sizeof g->last_error, "%s", message ? message : "");
    if (forward(g, status, category) && g->host.logger)
        g->host.logger(g->host.componentEnvironment, g->name, status,
                       category ? category : status_category(status), "%s",
                       message ? message : "");
}

/* A message of the wrapper's own. */
static void glog(Guard *g, fmi2Status status, const char *fmt, ...)
{
    char buf[4096];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (forward(g, status, status_category(status)) && g->host.logger)
        g->host.logger(g->host.componentEnvironment, g->name, status, status_category(status),
                       "%s", buf);
}

static char *dup_str(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

static void free_cats(Guard *g)
{
    size_t k;
    for (k = 0; k < g->ncat; k++) free(g->cats[k]);
    free(g->cats);
    g->cats = NULL;
    g->ncat = 0;
}

static int state_index(const Guard *g, fmi2FMUstate s)
{
    size_t k;
    for (k = 0; k < g->nstates; k++)
        if (g->states[k] == s) return (int)k;
    return -1;
}

static int add_state(Guard *g, fmi2FMUstate s)
{
    if (g->nstates == g->capstates) {
        size_t cap = g->capstates ? 2 * g->capstates : 8;
        fmi2FMUstate *p = (fmi2FMUstate *)realloc(g->states, cap * sizeof *p);
        if (!p) return 0;
        g->states = p;
        g->capstates = cap;
    }
    g->states[g->nstates++] = s;
    return 1;
}

static void drop_state(Guard *g, int k)
{
    g->states[k] = g->states[--g->nstates];
}

/* The status of a call: the library's, or worse if the slave logged worse. */
static fmi2Status finish(Guard *g, fmi2Status st)
{
    if (st == fmi2Fatal) {
        g->dead = 1;
        return fmi2Fatal;
    }
    if (g->worst > st && g->worst <= fmi2Error) st = g->worst;
    return st;
}

#define BEGIN(fname)                                                                          \
    Guard *g = lookup(c);                                                                     \
    if (!g) return fmi2Error;                                                                 \
    if (g->dead) {                                                                            \
        glog(g, fmi2Error, "%s: the instance was lost after a fatal error; free it", fname); \
        return fmi2Error;                                                                     \
    }                                                                                         \
    g->worst = fmi2OK

#define NEED(cond, fname, what)                                                               \
    do {                                                                                      \
        if (!(cond)) {                                                                        \
            glog(g, fmi2Error, "%s: %s", fname, what);                                        \
            return fmi2Error;                                                                 \
        }                                                                                     \
    } while (0)

/* ------------------------------------------------------------------------ */
/* FMI 2.0                                                                   */
/* ------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    static const epw_resource need[] = {{EPW_SLAVE_SCRIPT, 0}, {EPW_MODEL_PACKAGE, 1}};
    epw_instantiate_args args;
    char uri[EPW_ARGS_PATH_MAX + 16];
    Guard tmp, *g;
    int ok;
#ifndef _WIN32
    PyInfo py;
#endif
    /* the same rules as the native FMU's: what pythonfmu would crash on
     * (a NULL name, a location that is not a folder of this FMU) never
     * reaches it */
    memset(&args, 0, sizeof args);
    args.name = instanceName;
    args.type = fmuType;
    args.location = fmuResourceLocation;
    args.functions = functions;
    args.need = need;
    args.n_need = sizeof need / sizeof need[0];
    ok = epw_check_instantiate(&args);
    if (ok == EPW_ARGS_SILENT) return NULL;  /* not even a logger to say why */
    memset(&tmp, 0, sizeof tmp);
    tmp.magic = GUARD_MAGIC;
    tmp.host = *functions;
    tmp.logging = loggingOn ? 1 : 0;
    tmp.name = (char *)epw_log_name(instanceName);
    if (ok != EPW_ARGS_OK) {
        glog(&tmp, fmi2Error, "%s", args.msg);
        return NULL;
    }
    if (EPW_GUID[0] && (!fmuGUID || strcmp(fmuGUID, EPW_GUID) != 0)) {
        glog(&tmp, fmi2Error, "fmi2Instantiate: GUID %s is not this FMU's %s (a "
             "modelDescription.xml of another build?)", fmuGUID ? fmuGUID : "(null)", EPW_GUID);
        return NULL;
    }
    /* pythonfmu strips "file://" and decodes nothing: it gets the folder the
     * rules found, as the URI of a plain (decoded) path */
#ifdef _WIN32
    if (args.dir[0] && args.dir[1] == ':')
        snprintf(uri, sizeof uri, "file:///%s", args.dir);
    else if (args.dir[0] == '/' && args.dir[1] == '/')
        snprintf(uri, sizeof uri, "file:%s", args.dir);
    else
        snprintf(uri, sizeof uri, "file://%s", args.dir);
#else
    snprintf(uri, sizeof uri, "file://%s", args.dir);
#endif
    lock();
    ok = load_inner();
#ifndef _WIN32
    if (ok) {
        Text t = {inner_error, sizeof inner_error, 0};
        python_info(&py);
        ok = python_ready(&py, &t);
    }
#endif
    unlock();
    if (!ok) {
        glog(&tmp, fmi2Error, "fmi2Instantiate: %s", inner_error);
        return NULL;
    }
    g = (Guard *)calloc(1, sizeof *g);
    if (!g) return NULL;
    *g = tmp;
    g->name = dup_str(instanceName);
    g->logging = loggingOn ? 1 : 0;
    g->mine = *functions;
    g->mine.logger = guard_logger;
    g->mine.componentEnvironment = (fmi2ComponentEnvironment)g;
    g->worst = fmi2OK;
    if (!g->name) {
        free(g);
        return NULL;
    }
    /* the library logs everything to us; we filter for the host */
#ifndef _WIN32
    if (!py.initialized) {
        lock();
        watch_python_start(&py);
        unlock();
    }
#endif
    g->c = inner.instantiate(instanceName, fmuType, fmuGUID, uri, &g->mine,
                             visible, fmi2True);
#ifndef _WIN32
    python_starting = 0;
#endif
    if (!g->c) {
        char why[4096];
        Text t = {why, sizeof why, 0};
        if (explain_failure(g->last_error, &t)) glog(g, fmi2Error, "fmi2Instantiate: %s", why);
        free(g->name);
        free(g);
        return NULL;
    }
    lock();
    g->next = registry;
    registry = g;
    unlock();
    return (fmi2Component)g;
}

void fmi2FreeInstance(fmi2Component c)
{
    Guard *g = lookup(c), **p;
    size_t k;
    if (!g) return;                  /* unknown or already freed */
    lock();
    for (p = &registry; *p; p = &(*p)->next)
        if (*p == g) {
            *p = g->next;
            break;
        }
    unlock();
    if (!g->dead) {
        for (k = 0; k < g->nstates; k++) inner.freeFMUstate(g->c, &g->states[k]);
        inner.freeInstance(g->c);
    }
    free(g->states);
    free_cats(g);
    g->magic = 0;
    free(g->name);
    free(g);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    size_t k;
    BEGIN("fmi2SetDebugLogging");
    NEED(nCategories == 0 || categories, "fmi2SetDebugLogging", "categories is NULL");
    free_cats(g);
    g->logging = loggingOn ? 1 : 0;
    if (nCategories) {
        g->cats = (char **)calloc(nCategories, sizeof *g->cats);
        if (!g->cats) return fmi2Error;
        for (k = 0; k < nCategories; k++) {
            g->cats[k] = dup_str(categories[k] ? categories[k] : "");
            if (!g->cats[k]) {
                free_cats(g);
                return fmi2Error;
            }
            g->ncat = k + 1;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN("fmi2SetupExperiment");
    return finish(g, inner.setupExperiment(g->c, toleranceDefined, tolerance, startTime,
                                           stopTimeDefined, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN("fmi2EnterInitializationMode");
    return finish(g, inner.enterInitializationMode(g->c));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN("fmi2ExitInitializationMode");
    return finish(g, inner.exitInitializationMode(g->c));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN("fmi2Terminate");
    return finish(g, inner.terminate(g->c));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN("fmi2Reset");
    return finish(g, inner.reset(g->c));
}

#define GETSET(fn, field, T)                                                                  \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[])     \
    {                                                                                         \
        BEGIN(#fn);                                                                           \
        if (nvr == 0) return fmi2OK;                                                          \
        NEED(vr && value, #fn, "vr or value is NULL");                                        \
        NEED(nvr <= (size_t)1 << 24, #fn, "too many value references");                       \
        return finish(g, inner.field(g->c, vr, nvr, value));                                  \
    }

GETSET(fmi2GetReal, getReal, fmi2Real)
GETSET(fmi2GetInteger, getInteger, fmi2Integer)
GETSET(fmi2GetBoolean, getBoolean, fmi2Boolean)
GETSET(fmi2GetString, getString, fmi2String)
GETSET(fmi2SetReal, setReal, const fmi2Real)
GETSET(fmi2SetInteger, setInteger, const fmi2Integer)
GETSET(fmi2SetBoolean, setBoolean, const fmi2Boolean)

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    size_t k;
    BEGIN("fmi2SetString");
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "fmi2SetString", "vr or value is NULL");
    NEED(nvr <= (size_t)1 << 24, "fmi2SetString", "too many value references");
    for (k = 0; k < nvr; k++)
        NEED(value[k], "fmi2SetString", "a string value is NULL");
    return finish(g, inner.setString(g->c, vr, nvr, value));
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    fmi2Status st;
    fmi2FMUstate s = NULL;
    int k;
    BEGIN("fmi2GetFMUstate");
    NEED(FMUstate, "fmi2GetFMUstate", "FMUstate is NULL");
    if (*FMUstate) {                 /* the host gives an old state back to be reused */
        k = state_index(g, *FMUstate);
        NEED(k >= 0, "fmi2GetFMUstate", "*FMUstate is not a state of this instance");
        inner.freeFMUstate(g->c, &g->states[k]);
        drop_state(g, k);
        *FMUstate = NULL;
    }
    st = finish(g, inner.getFMUstate(g->c, &s));
    if (st <= fmi2Warning && s) {
        if (!add_state(g, s)) {
            inner.freeFMUstate(g->c, &s);
            return fmi2Error;
        }
        *FMUstate = s;
    } else if (s && !g->dead) {
        inner.freeFMUstate(g->c, &s);
    }
    return st;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN("fmi2SetFMUstate");
    NEED(FMUstate && state_index(g, FMUstate) >= 0, "fmi2SetFMUstate",
         "FMUstate is not a state of this instance (made by fmi2GetFMUstate or "
         "fmi2DeSerializeFMUstate on it, and not freed)");
    return finish(g, inner.setFMUstate(g->c, FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    int k;
    BEGIN("fmi2FreeFMUstate");
    if (!FMUstate || !*FMUstate) return fmi2OK;
    k = state_index(g, *FMUstate);
    NEED(k >= 0, "fmi2FreeFMUstate", "*FMUstate is not a state of this instance (freed twice?)");
    inner.freeFMUstate(g->c, &g->states[k]);
    drop_state(g, k);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    fmi2Status st;
    BEGIN("fmi2SerializedFMUstateSize");
    NEED(size, "fmi2SerializedFMUstateSize", "size is NULL");
    NEED(FMUstate && state_index(g, FMUstate) >= 0, "fmi2SerializedFMUstateSize",
         "FMUstate is not a state of this instance");
    st = finish(g, inner.serializedFMUstateSize(g->c, FMUstate, size));
    if (st <= fmi2Warning && *size == 0) {
        glog(g, fmi2Error, "fmi2SerializedFMUstateSize: the state cannot be serialised");
        return fmi2Error;
    }
    return st;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte bytes[],
                                 size_t size)
{
    size_t need = 0;
    fmi2Status st;
    BEGIN("fmi2SerializeFMUstate");
    NEED(FMUstate && state_index(g, FMUstate) >= 0, "fmi2SerializeFMUstate",
         "FMUstate is not a state of this instance");
    NEED(bytes || size == 0, "fmi2SerializeFMUstate", "bytes is NULL");
    st = finish(g, inner.serializedFMUstateSize(g->c, FMUstate, &need));
    if (st > fmi2Warning) return st;
    if (need == 0) {
        glog(g, fmi2Error, "fmi2SerializeFMUstate: the state cannot be serialised");
        return fmi2Error;
    }
    if (size < need) {
        glog(g, fmi2Error, "fmi2SerializeFMUstate: the buffer of %lu bytes is smaller than the "
             "state's %lu bytes (ask fmi2SerializedFMUstateSize)", (unsigned long)size,
             (unsigned long)need);
        return fmi2Error;
    }
    g->worst = fmi2OK;
    return finish(g, inner.serializeFMUstate(g->c, FMUstate, bytes, need));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    fmi2Status st;
    fmi2FMUstate s = NULL;
    BEGIN("fmi2DeSerializeFMUstate");
    NEED(FMUstate, "fmi2DeSerializeFMUstate", "FMUstate is NULL");
    NEED(serializedState || size == 0, "fmi2DeSerializeFMUstate", "serializedState is NULL");
    if (size > MAX_STATE_BYTES) {
        glog(g, fmi2Error, "fmi2DeSerializeFMUstate: %lu bytes is larger than the limit of %lu "
             "bytes", (unsigned long)size, (unsigned long)MAX_STATE_BYTES);
        return fmi2Error;
    }
    st = finish(g, inner.deSerializeFMUstate(g->c, serializedState ? serializedState : "",
                                             size, &s));
    if (st > fmi2Warning || !s) {
        if (s && !g->dead) inner.freeFMUstate(g->c, &s);
        *FMUstate = NULL;
        return st > fmi2Warning ? st : fmi2Error;
    }
    /* the slave cannot log from its decoder (see fmu_src/EnginePylonWing.py):
     * bytes it refused give a state that serialises to nothing */
    {
        size_t n = 0;
        fmi2Status st2 = finish(g, inner.serializedFMUstateSize(g->c, s, &n));
        if (st2 > fmi2Warning || n == 0) {
            if (!g->dead) inner.freeFMUstate(g->c, &s);
            *FMUstate = NULL;
            glog(g, fmi2Error, "fmi2DeSerializeFMUstate: the %lu bytes are refused: not a "
                 "state of this FMU (wrong magic bytes, version, length or checksum, or "
                 "unreadable contents)", (unsigned long)size);
            return fmi2Error;
        }
    }
    if (!add_state(g, s)) {
        inner.freeFMUstate(g->c, &s);
        return fmi2Error;
    }
    *FMUstate = s;
    return st;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    BEGIN("fmi2GetDirectionalDerivative");
    (void)vUnknown; (void)nUnknown; (void)vKnown; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    glog(g, fmi2Error, "fmi2GetDirectionalDerivative: not provided by this FMU");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    BEGIN("fmi2SetRealInputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    glog(g, fmi2Error, "fmi2SetRealInputDerivatives: not provided (canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    BEGIN("fmi2GetRealOutputDerivatives");
    (void)vr; (void)nvr; (void)order; (void)value;
    glog(g, fmi2Error, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN("fmi2DoStep");
    return finish(g, inner.doStep(g->c, currentCommunicationPoint, communicationStepSize,
                                  noSetFMUStatePriorToCurrentPoint));
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN("fmi2CancelStep");
    glog(g, fmi2Error, "fmi2CancelStep: not provided (doStep never returns fmi2Pending)");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    BEGIN("fmi2GetStatus");
    (void)s; (void)value;
    glog(g, fmi2Discard, "fmi2GetStatus: not provided (doStep never returns fmi2Pending)");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN("fmi2GetRealStatus");
    NEED(value, "fmi2GetRealStatus", "value is NULL");
    return finish(g, inner.getRealStatus(g->c, s, value));
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN("fmi2GetIntegerStatus");
    (void)s; (void)value;
    glog(g, fmi2Discard, "fmi2GetIntegerStatus: no integer status");
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN("fmi2GetBooleanStatus");
    NEED(value, "fmi2GetBooleanStatus", "value is NULL");
    return finish(g, inner.getBooleanStatus(g->c, s, value));
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN("fmi2GetStringStatus");
    (void)s; (void)value;
    glog(g, fmi2Discard, "fmi2GetStringStatus: no string status");
    return fmi2Discard;
}

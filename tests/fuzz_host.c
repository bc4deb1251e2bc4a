/*
 * A seeded fuzz host for the FMI 2.0 co-simulation layer of an FMU's binary
 * (tests/test_fuzz.py compiles it, with the FMU's C code, under
 * -fsanitize=address,undefined).
 *
 * It loads the binary with dlopen and runs random call sequences, each one
 * from its own seed (the run's seed and the sequence's index), so that any
 * sequence replays alone:
 *
 *   - fmi2Instantiate with good and hostile arguments: NULL / empty / blank /
 *     non-UTF-8 instance names (and long, format-string and non-ASCII UTF-8
 *     ones, which are good), wrong fmuType, bad GUIDs, NULL
 *     callbacks or logger, resource locations that are not file URIs, name
 *     another host, a file, a missing folder, a path that is not UTF-8 (a
 *     symbolic link to resources/ made at start), have bad percent-escapes,
 *     are too long; and the good forms hosts pass (file:///, file:/,
 *     file://localhost/, a plain path, percent-encoded, a trailing slash);
 *   - up to --instances instances interleaved, in random orders of the
 *     phase calls (setup, enter / exit initialisation, terminate, reset);
 *   - get / set of Real, Integer, Boolean and String with valid and invalid
 *     value references (another type's, huge, just past the last), NULL
 *     arrays, NaN / Inf / huge / subnormal values, long and odd strings;
 *   - doStep with step sizes 0, negative, NaN, Inf, subnormal, huge, and
 *     communication points that are not the FMU's time;
 *   - FMU states: get (new, reused, another instance's), set, free (twice,
 *     stale), serialise (too small a buffer), deserialise (into the same or
 *     another instance) whole, truncated, extended, with a bit flipped, and
 *     mutated and re-sealed (the checksums of the layout recomputed, so that
 *     the mutation reaches the checks behind them: the native FMU's two
 *     CRC-32s, fmu_src/native/epw_fmi2.c and epw_core.c; the Python FMU's
 *     one, fmu_src/epw_mmae/fmu_state.py);
 *   - a NULL instance, a pointer to host memory that is not an instance, and
 *     (--stale, for the Python FMU's guard, which keeps a registry) freed
 *     instances.
 *
 * A sequence is "legal" (a third of them) or "hostile".  A legal sequence
 * makes only the calls the FMI 2.0 co-simulation state machine allows in the
 * state the host is in (it follows the statuses: fmi2Discard from doStep to
 * stepFailed, fmi2Error to error, a restored FMU state to the state it was
 * saved in), so after fmi2Error only the calls allowed there (getters, the
 * FMU state, reset, free), after fmi2Fatal only freeInstance; with valid
 * value references and, in half of them, only values in the variables'
 * ranges ("clean").  A hostile sequence makes any call at any time.
 *
 * Invariants (the first one broken ends the run with exit status 1 and a
 * line "FUZZ FAIL seed=S sequence=I call=K: ..." and the command that
 * replays it):
 *   - every status is one of fmi2OK .. fmi2Fatal (no fmi2Pending: the FMUs
 *     are not asynchronous); the logger gets a known status, a category and
 *     a message, and the componentEnvironment it was given;
 *   - a refused instantiate returns NULL (and says why when it has a
 *     logger); a good one returns an instance;
 *   - fmi2GetReal with fmi2OK returns no NaN or Inf for a variable that is
 *     not an input (an input reads back as the host set it); Booleans read
 *     back 0 or 1; strings are not NULL;
 *   - an unknown value reference, a NULL array, another instance's or a
 *     freed FMU state, a too small serialisation buffer, truncated /
 *     extended / bit-flipped state bytes, a NULL or foreign instance are
 *     refused (fmi2Error or worse);
 *   - after fmi2Fatal every call on that instance but freeInstance is
 *     fmi2Error or worse;
 *   - in legal sequences: no fmi2Fatal; the FMU state calls, reset,
 *     terminate, setup and enter are fmi2Warning or better, and so are the
 *     getters unless the instance had an fmi2Error since its last reset;
 *     doStep and exit initialisation too (doStep: fmi2Discard) when the
 *     values set are clean;
 *   - no signal and no sanitizer report (the death callback prints the seed
 *     and the sequence).
 *
 * At the end: "FUZZ DONE sequences=N calls=C" and the counts of each status
 * per function (lines STATUS, INSTANTIATE, STATE, CALL).
 *
 *   fuzz_host FMU_DIR [--lib PATH] [--seed S] [--first I] [--sequences N]
 *             [--calls K] [--instances M] [--preload LIB] [--stale]
 *             [--param NAME=VALUE] [--verbose] [--no-unload]
 *   FMU_DIR       the unzipped FMU (modelDescription.xml, resources/)
 *   --lib         the binary (default FMU_DIR/binaries/linux64/<modelIdentifier>.so)
 *   --preload     dlopen LIB with RTLD_GLOBAL first (the Python library that
 *                 pythonfmu's library needs, instead of LD_PRELOAD)
 *   --param       a parameter set after every good instantiate (its value is the
 *                 one legal sequences use): a cheaper model for the slow Python FMU
 *   --stale       also call freed instances (for an FMU that keeps a registry)
 *   --first I --sequences 1   replays sequence I of seed S alone
 *
 * C99, POSIX (dlopen).
 */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "fmi2Functions.h"

#if defined(__SANITIZE_ADDRESS__)
#define FUZZ_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define FUZZ_ASAN 1
#endif
#endif
#ifdef FUZZ_ASAN
#include <sanitizer/common_interface_defs.h>
#endif

#define MAX_INST 4
#define MAX_STATES 6
#define MAX_STALE 8
#define MAX_BLOBS 4
#define MAX_VARS 100000

/* ------------------------------------------------------------------------ */
/* the random numbers: splitmix64                                            */
/* ------------------------------------------------------------------------ */

typedef struct {
    uint64_t s;
} Rng;

static uint64_t rnext(Rng *r)
{
    uint64_t z = (r->s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static unsigned below(Rng *r, unsigned n) { return n ? (unsigned)(rnext(r) % n) : 0; }

static double unif(Rng *r) { return (double)(rnext(r) >> 11) * (1.0 / 9007199254740992.0); }

static int chance(Rng *r, double p) { return unif(r) < p; }

/* ------------------------------------------------------------------------ */
/* the FMU                                                                    */
/* ------------------------------------------------------------------------ */

typedef struct {
    fmi2GetTypesPlatformTYPE *getTypesPlatform;
    fmi2GetVersionTYPE *getVersion;
    fmi2SetDebugLoggingTYPE *setDebugLogging;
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
    fmi2GetDirectionalDerivativeTYPE *getDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *setRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *getRealOutputDerivatives;
    fmi2DoStepTYPE *doStep;
    fmi2CancelStepTYPE *cancelStep;
    fmi2GetStatusTYPE *getStatus;
    fmi2GetRealStatusTYPE *getRealStatus;
    fmi2GetIntegerStatusTYPE *getIntegerStatus;
    fmi2GetBooleanStatusTYPE *getBooleanStatus;
    fmi2GetStringStatusTYPE *getStringStatus;
} Api;

enum { T_REAL, T_INT, T_BOOL, T_STRING };
enum { C_PARAMETER, C_CALCULATED, C_INPUT, C_OUTPUT, C_LOCAL, C_OTHER };

typedef struct {
    int type, caus, fixed;
    unsigned vr;
    double lo, hi, start;
    char *sstart;
    char *name;
} Var;

typedef struct {
    char guid[256], ident[256];
    Var *v;
    int nv;
    unsigned maxvr;
} Md;

/* the FMI functions, for the counts */
enum {
    F_INSTANTIATE, F_FREE, F_SETDEBUG, F_SETUP, F_ENTER, F_EXIT, F_TERMINATE, F_RESET,
    F_GETR, F_GETI, F_GETB, F_GETS, F_SETR, F_SETI, F_SETB, F_SETS,
    F_GETSTATE, F_SETSTATE, F_FREESTATE, F_SIZE, F_SER, F_DESER,
    F_DIRDER, F_SETDER, F_GETDER, F_DOSTEP, F_CANCEL, F_STATUS, F_RSTATUS, F_ISTATUS,
    F_BSTATUS, F_SSTATUS, F_N
};
static const char *const FN_NAME[F_N] = {
    "fmi2Instantiate", "fmi2FreeInstance", "fmi2SetDebugLogging", "fmi2SetupExperiment",
    "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset",
    "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus",
    "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus"};
static const char *const ST_NAME[5] = {"fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error",
                                       "fmi2Fatal"};

/* the FMI 2.0 co-simulation states a legal sequence follows */
enum { S_INST = 1, S_INIT = 2, S_STEP = 4, S_FAILED = 8, S_TERM = 16, S_ERROR = 32, S_FATAL = 64 };
#define S_ANY_ALIVE (S_INST | S_INIT | S_STEP | S_FAILED | S_TERM | S_ERROR)
static const char *spec_name(int s)
{
    switch (s) {
    case S_INST: return "instantiated";
    case S_INIT: return "initializationMode";
    case S_STEP: return "stepComplete";
    case S_FAILED: return "stepFailed";
    case S_TERM: return "terminated";
    case S_ERROR: return "error";
    case S_FATAL: return "fatal";
    default: return "?";
    }
}

/* ------------------------------------------------------------------------ */
/* the run                                                                    */
/* ------------------------------------------------------------------------ */

typedef struct {
    unsigned magic;
    int id;
} EnvTag;
#define ENV_MAGIC 0x46555a5au

typedef struct {
    fmi2FMUstate h;
    int spec, setup_done, tainted, erred;
    double t;
} Saved;

typedef struct {
    fmi2Component c;
    int spec;                 /* legal sequences: the state machine's state */
    int setup_done;           /* legal: setupExperiment since instantiation / reset */
    int tainted;              /* legal: a value that is not clean was set */
    int erred;                /* legal: fmi2Error since the last reset (or in the state restored) */
    int fatal;                /* it returned fmi2Fatal */
    double t;                 /* the host's communication point */
    Saved st[MAX_STATES];
    int nst;
    fmi2FMUstate stale[MAX_STALE];   /* states it freed */
    int nstale;
    fmi2CallbackFunctions *cb;   /* alive as long as the instance (a host keeps it) */
} Inst;

typedef struct {
    unsigned char *b;
    size_t n;
    int spec, setup_done, tainted, erred;
    double t;
} Blob;

typedef struct {
    Rng r;
    long index;
    int legal, clean;
    Inst in[MAX_INST];
    int nin;
    Blob blob[MAX_BLOBS];
    int nblob;
    fmi2Component freed[MAX_STALE];   /* --stale: instances it freed */
    int nfreed;
} Seq;

static Api api;
static Md md;
static void *lib;
static char fmu_dir[4096], res_dir[4200], lib_path[4500], preload[4096], md_path[4200];
static unsigned long long seed = 1;
static long first = 0, n_seq = 100, max_calls = 60;
static int max_inst = 3, stale_ok = 0, verbose = 0, unload = 1;
/* --param NAME=VALUE: set after every good instantiate, and the value legal
 * sequences set that parameter to (a cheaper model for a slow FMU) */
#define MAX_PARAMS 8
static Var *param_var[MAX_PARAMS];
static int n_params = 0;
static char **g_argv;
static int g_argc;

/* where the run is, for the failure messages and the death callback */
static volatile long cur_seq = -1, cur_call = 0;
static const char *volatile cur_fn = "(none)";

static long counts[F_N][5];
static double seconds[F_N];              /* time spent in each function */
static double t_call;                    /* when the current call began */

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
static long n_calls = 0, n_legal = 0, n_hostile = 0;
static long inst_good = 0, inst_refused = 0, inst_silent = 0;
static long de_ok = 0, de_refused = 0, de_cut_refused = 0, de_flip_refused = 0,
            de_sealed_ok = 0, de_sealed_refused = 0, fatal_refusals = 0;
static long n_log = 0;
static fmi2Status log_worst = fmi2OK;   /* the worst status logged during the current call */
static long log_count_call = 0;
static EnvTag tags[MAX_INST * 4];

static void replay_hint(FILE *f)
{
    int k;
    fprintf(f, "FUZZ replay:");
    for (k = 0; k < g_argc; k++) {
        const char *a = g_argv[k];
        if (!strcmp(a, "--first") || !strcmp(a, "--sequences") || !strcmp(a, "--seed")) {
            k++;
            continue;
        }
        if (!strcmp(a, "--verbose") || !strcmp(a, "--no-unload")) continue;
        fprintf(f, " %s", a);
    }
    fprintf(f, " --seed %llu --first %ld --sequences 1 --verbose --no-unload\n", seed,
            (long)cur_seq);
}

static void fail(const char *fmt, ...)
{
    va_list ap;
    fflush(stdout);
    fprintf(stderr, "FUZZ FAIL seed=%llu sequence=%ld call=%ld (%s): ", seed, (long)cur_seq,
            (long)cur_call, cur_fn);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    replay_hint(stderr);
    fflush(stderr);
    _exit(1);            /* no exit handlers: the leak check would only add noise */
}

/* a signal or a sanitizer report: where it happened (async-signal-safe) */
static void put_num(char *buf, size_t *n, unsigned long long v)
{
    char tmp[24];
    int k = 0;
    do {
        tmp[k++] = (char)('0' + v % 10);
        v /= 10;
    } while (v && k < 24);
    while (k) buf[(*n)++] = tmp[--k];
}

static void say_where(const char *what)
{
    char buf[512];
    size_t n = 0, k;
    const char *fn = cur_fn;
    const char *parts[2] = {"FUZZ DIED (", ") seed="};
    for (k = 0; parts[0][k]; k++) buf[n++] = parts[0][k];
    for (k = 0; what[k] && n < 100; k++) buf[n++] = what[k];
    for (k = 0; parts[1][k]; k++) buf[n++] = parts[1][k];
    put_num(buf, &n, seed);
    memcpy(buf + n, " sequence=", 10);
    n += 10;
    put_num(buf, &n, (unsigned long long)(cur_seq < 0 ? 0 : cur_seq));
    memcpy(buf + n, " call=", 6);
    n += 6;
    put_num(buf, &n, (unsigned long long)cur_call);
    buf[n++] = ' ';
    for (k = 0; fn && fn[k] && n < 480; k++) buf[n++] = fn[k];
    buf[n++] = '\n';
    if (write(2, buf, n) < 0) return;
}

#ifndef FUZZ_ASAN
static void on_signal(int sig)
{
    say_where(sig == SIGSEGV ? "SIGSEGV" : sig == SIGBUS ? "SIGBUS" : sig == SIGFPE ? "SIGFPE"
              : sig == SIGILL ? "SIGILL" : sig == SIGABRT ? "SIGABRT" : "signal");
    signal(sig, SIG_DFL);
    raise(sig);
}

#else
static void on_sanitizer_death(void) { say_where("sanitizer report"); }
#endif

/* ------------------------------------------------------------------------ */
/* modelDescription.xml                                                       */
/* ------------------------------------------------------------------------ */

static char *read_all(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    char *b;
    long n;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    b = (char *)malloc((size_t)n + 1);
    if (!b || fread(b, 1, (size_t)n, f) != (size_t)n) {
        fclose(f);
        free(b);
        return NULL;
    }
    fclose(f);
    b[n] = 0;
    if (len) *len = (size_t)n;
    return b;
}

/* The value of attribute `name` of the tag at `tag` ('<'), XML entities
 * decoded, into out; 0 when it has none. */
static int attr(const char *tag, const char *name, char *out, size_t n)
{
    const char *s = tag + 1;
    size_t nl = strlen(name);
    while (*s && *s != ' ' && *s != '\t' && *s != '\n' && *s != '\r' && *s != '>' && *s != '/')
        s++;
    for (;;) {
        const char *an;
        size_t alen, k = 0;
        char q;
        while (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r') s++;
        if (!*s || *s == '>' || *s == '/' || *s == '?') return 0;
        an = s;
        while (*s && *s != '=' && *s != ' ' && *s != '>') s++;
        alen = (size_t)(s - an);
        while (*s == ' ') s++;
        if (*s != '=') return 0;
        s++;
        while (*s == ' ') s++;
        q = *s;
        if (q != '"' && q != '\'') return 0;
        s++;
        if (alen == nl && strncmp(an, name, nl) == 0) {
            while (*s && *s != q && k + 1 < n) {
                if (*s == '&') {
                    static const char *const ent[5][2] = {{"&amp;", "&"}, {"&lt;", "<"},
                                                          {"&gt;", ">"}, {"&quot;", "\""},
                                                          {"&apos;", "'"}};
                    int e;
                    for (e = 0; e < 5; e++)
                        if (strncmp(s, ent[e][0], strlen(ent[e][0])) == 0) break;
                    if (e < 5) {
                        out[k++] = ent[e][1][0];
                        s += strlen(ent[e][0]);
                        continue;
                    }
                }
                out[k++] = *s++;
            }
            out[k] = 0;
            return 1;
        }
        while (*s && *s != q) s++;
        if (*s) s++;
    }
}

static double num_attr(const char *tag, const char *name, double dflt)
{
    char buf[64];
    if (!attr(tag, name, buf, sizeof buf)) return dflt;
    if (!strcmp(buf, "true")) return 1.0;
    if (!strcmp(buf, "false")) return 0.0;
    return strtod(buf, NULL);
}

static void read_md(void)
{
    char *x = read_all(md_path, NULL), buf[256];
    const char *p, *e;
    int cap = 256;
    if (!x) {
        fprintf(stderr, "fuzz_host: cannot read %s\n", md_path);
        exit(2);
    }
    p = strstr(x, "<fmiModelDescription");
    if (!p || !attr(p, "guid", md.guid, sizeof md.guid)) {
        fprintf(stderr, "fuzz_host: no guid in %s\n", md_path);
        exit(2);
    }
    p = strstr(x, "<CoSimulation");
    if (!p || !attr(p, "modelIdentifier", md.ident, sizeof md.ident)) {
        fprintf(stderr, "fuzz_host: no CoSimulation modelIdentifier in %s\n", md_path);
        exit(2);
    }
    md.v = (Var *)calloc((size_t)cap, sizeof(Var));
    for (p = strstr(x, "<ScalarVariable"); p; p = strstr(e, "<ScalarVariable")) {
        Var v;
        const char *t;
        memset(&v, 0, sizeof v);
        e = strstr(p, "</ScalarVariable>");
        if (!e) e = p + strlen(p);
        v.vr = (unsigned)num_attr(p, "valueReference", 0);
        v.caus = C_LOCAL;
        if (attr(p, "causality", buf, sizeof buf)) {
            v.caus = !strcmp(buf, "parameter") ? C_PARAMETER
                     : !strcmp(buf, "calculatedParameter") ? C_CALCULATED
                     : !strcmp(buf, "input") ? C_INPUT
                     : !strcmp(buf, "output") ? C_OUTPUT
                     : !strcmp(buf, "local") ? C_LOCAL : C_OTHER;
        }
        v.fixed = attr(p, "variability", buf, sizeof buf) && !strcmp(buf, "fixed");
        v.name = strdup(attr(p, "name", buf, sizeof buf) ? buf : "");
        t = strchr(p + 1, '<');
        if (!t || t >= e) continue;
        if (!strncmp(t, "<Real", 5)) v.type = T_REAL;
        else if (!strncmp(t, "<Integer", 8) || !strncmp(t, "<Enumeration", 12)) v.type = T_INT;
        else if (!strncmp(t, "<Boolean", 8)) v.type = T_BOOL;
        else if (!strncmp(t, "<String", 7)) v.type = T_STRING;
        else continue;
        v.lo = num_attr(t, "min", -INFINITY);
        v.hi = num_attr(t, "max", INFINITY);
        v.start = num_attr(t, "start", 0.0);
        if (v.type == T_STRING) {
            char sbuf[4096];
            if (!attr(t, "start", sbuf, sizeof sbuf)) sbuf[0] = 0;
            v.sstart = strdup(sbuf);
        }
        if (md.nv == cap) {
            cap *= 2;
            md.v = (Var *)realloc(md.v, (size_t)cap * sizeof(Var));
        }
        if (v.vr > md.maxvr) md.maxvr = v.vr;
        md.v[md.nv++] = v;
        if (md.nv > MAX_VARS) break;
    }
    free(x);
    if (md.nv == 0) {
        fprintf(stderr, "fuzz_host: no variables in %s\n", md_path);
        exit(2);
    }
}

static const Var *find_var(int type, unsigned vr)
{
    int k;
    for (k = 0; k < md.nv; k++)
        if (md.v[k].type == type && md.v[k].vr == vr) return &md.v[k];
    return NULL;
}

/* a random variable of `type` (and, if caus >= 0, of that causality) */
static const Var *pick_var(Rng *r, int type, int caus)
{
    int k, n = 0, want;
    for (k = 0; k < md.nv; k++)
        if (md.v[k].type == type && (caus < 0 || md.v[k].caus == caus)) n++;
    if (!n) return NULL;
    want = (int)below(r, (unsigned)n);
    for (k = 0; k < md.nv; k++)
        if (md.v[k].type == type && (caus < 0 || md.v[k].caus == caus) && want-- == 0)
            return &md.v[k];
    return NULL;
}

/* ------------------------------------------------------------------------ */
/* the calls: status checks and counts                                        */
/* ------------------------------------------------------------------------ */

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char buf[4096];
    va_list ap;
    EnvTag *tag = (EnvTag *)env;
    n_log++;
    log_count_call++;
    if ((int)status < (int)fmi2OK || (int)status > (int)fmi2Fatal)
        fail("the logger got status %d", (int)status);
    if (!message) fail("the logger got a NULL message");
    if (!category) fail("the logger got a NULL category");
    if (!name) fail("the logger got a NULL instance name");
    if (tag && (tag < tags || tag >= tags + sizeof tags / sizeof tags[0] ||
                tag->magic != ENV_MAGIC))
        fail("the logger got a componentEnvironment the host never gave (%p)", env);
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    if (status > log_worst) log_worst = status;
    if (verbose)
        printf("      log %s %s [%.60s] %.300s\n", ST_NAME[status], category, name, buf);
}

static long n_alloc_calls = 0;
static void *alloc_mem(size_t n, size_t size)
{
    n_alloc_calls++;
    return calloc(n, size);
}
static void free_mem(void *p) { free(p); }

static void before(Seq *S, int fn)
{
    (void)S;
    cur_fn = FN_NAME[fn];
    t_call = now();
    cur_call++;
    n_calls++;
    log_worst = fmi2OK;
    log_count_call = 0;
}

/* the status of a call on instance `in` (NULL: not one of the sequence's) */
static fmi2Status got(Seq *S, Inst *in, int fn, fmi2Status st)
{
    double dt = now() - t_call;
    seconds[fn] += dt;
    if ((int)st < (int)fmi2OK || (int)st > (int)fmi2Fatal)
        fail("returned %d: not a status of a synchronous FMU (fmi2OK .. fmi2Fatal)", (int)st);
    counts[fn][st]++;
    if (!in) {
        if (verbose) printf("    %s -> %s (%.1f ms)\n", FN_NAME[fn], ST_NAME[st], 1e3 * dt);
        return st;
    }
    if (in->fatal && st < fmi2Error)
        fail("%s after an earlier fmi2Fatal of this instance (allowed: fmi2Error or worse)",
             ST_NAME[st]);
    if (in->fatal) fatal_refusals++;
    if (st == fmi2Fatal) {
        if (S->legal) fail("fmi2Fatal from a call the state machine allows");
        in->fatal = 1;
    }
    if (S->legal) {
        if (st == fmi2Error) in->spec = S_ERROR, in->erred = 1;
        else if (st == fmi2Fatal) in->spec = S_FATAL;
    }
    if (verbose)
        printf("    [%d] %s -> %s%s%s (%.1f ms)\n", (int)(in - S->in), FN_NAME[fn],
               ST_NAME[st], S->legal ? " in " : "", S->legal ? spec_name(in->spec) : "",
               1e3 * dt);
    return st;
}

#define CALL(S, in, fn, expr) (before((S), (fn)), got((S), (in), (fn), (expr)))

/* legal sequences: a call the state machine allows must not give worse */
static void expect_at_most(Seq *S, fmi2Status st, fmi2Status worst, const char *what)
{
    if (S->legal && st > worst)
        fail("%s from %s (expected %s or better)", ST_NAME[st], what, ST_NAME[worst]);
}

static void expect_refused(fmi2Status st, const char *what)
{
    if (st < fmi2Error) fail("%s for %s (expected fmi2Error or worse)", ST_NAME[st], what);
}

/* ------------------------------------------------------------------------ */
/* values                                                                     */
/* ------------------------------------------------------------------------ */

static double hostile_double(Rng *r, const Var *v)
{
    double lo = v && isfinite(v->lo) ? v->lo : -1e6, hi = v && isfinite(v->hi) ? v->hi : 1e6;
    uint64_t bits;
    double d;
    switch (below(r, 22)) {
    case 0: return NAN;
    case 1: return -NAN;
    case 2: return INFINITY;
    case 3: return -INFINITY;
    case 4: return DBL_MAX;
    case 5: return -DBL_MAX;
    case 6: return 1e308;
    case 7: return -1e300;
    case 8: return DBL_MIN;
    case 9: return 4.9406564584124654e-324;
    case 10: return -0.0;
    case 11: return 0.0;
    case 12: return v ? nextafter(lo, -INFINITY) : -1.0;
    case 13: return v ? nextafter(hi, INFINITY) : 1.0;
    case 14: return lo;
    case 15: return hi;
    case 16: return v ? v->start : 1.0;
    case 17: return 1e12 * (unif(r) - 0.5);
    case 18:
        bits = rnext(r);
        memcpy(&d, &bits, sizeof d);
        return d;                                 /* any bit pattern, signalling NaNs too */
    default: return lo + (hi - lo) * unif(r);
    }
}

/* a value in the variable's range (near its start for the wide ones) */
static double clean_double(Rng *r, const Var *v)
{
    double lo = v->lo, hi = v->hi, s = v->start, x;
    if (chance(r, 0.3)) return s;
    if (isfinite(lo) && isfinite(hi) && hi - lo <= 1e3) return lo + (hi - lo) * unif(r);
    x = s != 0.0 ? s * (0.5 + 1.5 * unif(r)) : 10.0 * (unif(r) - 0.5);
    if (x < lo) x = lo;
    if (x > hi) x = hi;
    return x;
}

static unsigned bad_vr(Rng *r)
{
    static const unsigned bad[] = {0xFFFFFFFFu, 0xFFFFFFFEu, 0x80000000u, 0x7FFFFFFFu,
                                   1000000u, 1000001u, 65536u};
    switch (below(r, 3)) {
    case 0: return md.maxvr + 1 + below(r, 4);
    case 1: return (unsigned)rnext(r);
    default: return bad[below(r, sizeof bad / sizeof bad[0])];
    }
}

/* nvr value references for `type`: *all_valid says whether each is a
 * variable of that type; legal: only valid ones (inputs only for a set of
 * Reals when `inputs_only`) */
static unsigned *make_vrs(Seq *S, int type, size_t nvr, int legal, int inputs_only,
                          int *all_valid)
{
    unsigned *vr = (unsigned *)malloc((nvr ? nvr : 1) * sizeof(unsigned));
    size_t k;
    *all_valid = 1;
    for (k = 0; k < nvr; k++) {
        const Var *v = pick_var(&S->r, type, inputs_only ? C_INPUT : -1);
        if (!legal && chance(&S->r, 0.12)) {
            int other = (int)below(&S->r, 4);
            const Var *w = pick_var(&S->r, other, -1);
            vr[k] = w ? w->vr : bad_vr(&S->r);
        } else if (!legal && chance(&S->r, 0.08)) {
            vr[k] = bad_vr(&S->r);
        } else if (v) {
            vr[k] = v->vr;
        } else {
            vr[k] = bad_vr(&S->r);
        }
        if (!find_var(type, vr[k])) *all_valid = 0;
    }
    return vr;
}

static size_t pick_nvr(Seq *S, int legal)
{
    unsigned u = below(&S->r, 20);
    if (u == 0) return 0;
    if (!legal && u == 1) return 64 + below(&S->r, 200);
    return 1 + below(&S->r, 8);
}

/* ------------------------------------------------------------------------ */
/* FMU state bytes: the layouts, re-sealing                                   */
/* ------------------------------------------------------------------------ */

static uint32_t crc32_of(const unsigned char *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    size_t i;
    int k;
    for (i = 0; i < n; i++) {
        c ^= p[i];
        for (k = 0; k < 8; k++) c = (c & 1u) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    }
    return c ^ 0xFFFFFFFFu;
}
static uint32_t rd32(const unsigned char *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) |
           ((uint32_t)b[3] << 24);
}
static uint64_t rd64(const unsigned char *b) { return rd32(b) | ((uint64_t)rd32(b + 4) << 32); }
static void wr32(unsigned char *b, uint32_t v)
{
    b[0] = (unsigned char)v; b[1] = (unsigned char)(v >> 8);
    b[2] = (unsigned char)(v >> 16); b[3] = (unsigned char)(v >> 24);
}
static void wr64(unsigned char *b, uint64_t v)
{
    wr32(b, (uint32_t)v);
    wr32(b + 4, (uint32_t)(v >> 32));
}

/* A region of the layout a mutation aims at: integers or doubles. */
typedef struct {
    size_t a, b;        /* [a, b) */
    int kind;           /* 4: u32 fields, 8: u64 fields, 'd': float64s, 't': text */
} Region;

/* The regions of a state's bytes and the core part of the native layout
 * (*core_off, *core_len; 0 if none).  The layouts:
 *   native (epw_fmi2.c): "EPWN2ST\0", u32 version, phase, flags, n_phys,
 *     n_mount, reserved; 64 bytes fingerprint; f64 t0; n_phys + n_mount f64;
 *     n_mount u8; u64 L; the core's L bytes (epw_core.c: "EPWSTATE", 160
 *     bytes of header, float64s, its CRC-32); CRC-32 of everything before;
 *   Python (fmu_state.py): "EPWFMUST", u32 version, JSON length, number of
 *     arrays, u64 total; JSON; float64s; CRC-32 of everything before. */
static int regions_of(const unsigned char *b, size_t n, Region *reg, size_t *core_off,
                      size_t *core_len)
{
    int k = 0;
    *core_off = *core_len = 0;
    if (n >= 112 && memcmp(b, "EPWN2ST", 8) == 0) {
        uint64_t np = rd32(b + 20), nm = rd32(b + 24), off = 104 + 8 * np + 9 * nm, L;
        reg[k++] = (Region){8, 32, 4};
        reg[k++] = (Region){96, 104 + 8 * (size_t)(np + nm) < n ? 104 + 8 * (size_t)(np + nm)
                                                                 : 104, 'd'};
        if (np > 100000 || nm > 100000 || off + 12 > n) return k;
        reg[k++] = (Region){(size_t)off, (size_t)off + 8, 8};
        L = rd64(b + off);
        if (L + off + 12 != n || L < 164) return k;
        *core_off = (size_t)off + 8;
        *core_len = (size_t)L;
        reg[k++] = (Region){*core_off + 8, *core_off + 16, 4};
        reg[k++] = (Region){*core_off + 80, *core_off + 112, 4};
        reg[k++] = (Region){*core_off + 112, *core_off + 128, 8};
        reg[k++] = (Region){*core_off + 128, *core_off + 152, 'd'};
        reg[k++] = (Region){*core_off + 152, *core_off + 160, 8};
        reg[k++] = (Region){*core_off + 160, *core_off + *core_len - 4, 'd'};
    } else if (n >= 32 && memcmp(b, "EPWFMUST", 8) == 0) {
        size_t j = rd32(b + 12);
        reg[k++] = (Region){8, 20, 4};
        reg[k++] = (Region){20, 28, 8};
        if (28 + j + 4 <= n) {
            reg[k++] = (Region){28, 28 + j, 't'};
            if (28 + j + 4 < n) reg[k++] = (Region){28 + j, n - 4, 'd'};
        }
    } else if (n > 8) {
        reg[k++] = (Region){0, n - 4, 4};
    }
    return k;
}

/* the checksums recomputed after a mutation (the core's first, then the outer one) */
static void reseal(unsigned char *b, size_t n)
{
    Region reg[16];
    size_t co, cl;
    regions_of(b, n, reg, &co, &cl);
    if (cl >= 4) wr32(b + co + cl - 4, crc32_of(b + co, cl - 4));
    if (n >= 4) wr32(b + n - 4, crc32_of(b, n - 4));
}

enum { M_NONE, M_CUT, M_EXTEND, M_FLIP, M_SEALED };

/* A mutated copy of blob (*n in and out); *kind says what was done. */
static unsigned char *mutate(Seq *S, const Blob *bl, size_t *n, int *kind)
{
    Rng *r = &S->r;
    size_t m = bl->n, k;
    unsigned char *b;
    unsigned u = below(r, 10);
    if (u == 0) {                                         /* truncated */
        static const int cuts[] = {0, 1, 3, 8, 27, 100, -1, -4, -5, -8};
        int c = cuts[below(r, sizeof cuts / sizeof cuts[0])];
        size_t want = c >= 0 ? (size_t)c : (m > (size_t)-c ? m - (size_t)-c : 0);
        if (chance(r, 0.3)) want = m / 2;
        if (want >= m) want = m - 1;
        b = (unsigned char *)malloc(want ? want : 1);
        memcpy(b, bl->b, want);
        *n = want;
        *kind = M_CUT;
        return b;
    }
    if (u == 1) {                                         /* trailing bytes */
        size_t extra = 1 + below(r, 64);
        b = (unsigned char *)malloc(m + extra);
        memcpy(b, bl->b, m);
        for (k = 0; k < extra; k++) b[m + k] = chance(r, 0.5) ? 0 : (unsigned char)rnext(r);
        *n = m + extra;
        *kind = M_EXTEND;
        return b;
    }
    b = (unsigned char *)malloc(m);
    memcpy(b, bl->b, m);
    *n = m;
    if (u <= 3) {                                         /* one bit flipped */
        size_t pos = below(r, (unsigned)m);
        b[pos] ^= (unsigned char)(1u << below(r, 8));
        *kind = M_FLIP;
        return b;
    }
    {                                                     /* mutated, re-sealed */
        Region reg[16];
        size_t co, cl;
        int nr = regions_of(b, m, reg, &co, &cl), j, reps = 1 + (int)below(r, 3);
        for (j = 0; j < reps; j++) {
            Region g;
            size_t pos;
            if (nr == 0 || chance(r, 0.15)) {            /* any byte */
                b[below(r, (unsigned)(m > 4 ? m - 4 : m))] = (unsigned char)rnext(r);
                continue;
            }
            g = reg[below(r, (unsigned)nr)];
            if (g.b <= g.a) continue;
            if (g.kind == 't') {
                static const char chars[] = "{}[]\",:0123456789eE.-+ aZnN\\u";
                pos = g.a + below(r, (unsigned)(g.b - g.a));
                b[pos] = (unsigned char)chars[below(r, sizeof chars - 1)];
                continue;
            }
            if (g.kind == 'd') {
                double d = hostile_double(r, NULL);
                uint64_t u64;
                if (g.b - g.a < 8) continue;
                pos = g.a + 8 * below(r, (unsigned)((g.b - g.a) / 8));
                memcpy(&u64, &d, 8);
                wr64(b + pos, u64);
                if (verbose) printf("    mutate: the double at %lu = %g\n", (unsigned long)pos, d);
                continue;
            }
            if (g.kind == 8) {
                static const uint64_t v64[] = {0, 1, 0xFFFFFFFFFFFFFFFFull, 0x7FFFFFFFFFFFFFFFull,
                                               0x100000000ull, 1u << 20};
                if (g.b - g.a < 8) continue;
                pos = g.a + 8 * below(r, (unsigned)((g.b - g.a) / 8));
                if (chance(r, 0.5)) wr64(b + pos, rd64(b + pos) + (chance(r, 0.5) ? 1 : -1));
                else wr64(b + pos, v64[below(r, sizeof v64 / sizeof v64[0])]);
                if (verbose)
                    printf("    mutate: the u64 at %lu = %llu\n", (unsigned long)pos,
                           (unsigned long long)rd64(b + pos));
                continue;
            }
            {
                static const uint32_t v32[] = {0, 1, 2, 3, 5, 6, 0xFFFFFFFFu, 0x7FFFFFFFu,
                                               0x80000000u, 4096u, 65536u, 64u};
                if (g.b - g.a < 4) continue;
                pos = g.a + 4 * below(r, (unsigned)((g.b - g.a) / 4));
                if (chance(r, 0.5)) wr32(b + pos, rd32(b + pos) + (chance(r, 0.5) ? 1u : ~0u));
                else wr32(b + pos, v32[below(r, sizeof v32 / sizeof v32[0])]);
                if (verbose)
                    printf("    mutate: the u32 at %lu = %lu\n", (unsigned long)pos,
                           (unsigned long)rd32(b + pos));
            }
        }
        reseal(b, m);
        *kind = M_SEALED;
    }
    return b;
}

/* ------------------------------------------------------------------------ */
/* instances                                                                  */
/* ------------------------------------------------------------------------ */

static EnvTag *new_tag(Seq *S, int slot)
{
    EnvTag *t = &tags[(size_t)slot % (sizeof tags / sizeof tags[0])];
    (void)S;
    t->magic = ENV_MAGIC;
    t->id = slot;
    return t;
}

/* a good fmuResourceLocation, one of the forms hosts pass */
static void good_location(Rng *r, char *out, size_t n)
{
    size_t k, o = 0;
    switch (below(r, 8)) {
    case 0: snprintf(out, n, "file:%s", res_dir); return;
    case 1: snprintf(out, n, "file://localhost%s", res_dir); return;
    case 2: snprintf(out, n, "%s", res_dir); return;
    case 3: snprintf(out, n, "file://%s/", res_dir); return;
    case 4: snprintf(out, n, "file://%s?x=1#frag", res_dir); return;
    case 5:                                       /* every letter percent-encoded */
        o = (size_t)snprintf(out, n, "file://");
        for (k = 0; res_dir[k] && o + 4 < n; k++) {
            char ch = res_dir[k];
            if ((ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z'))
                o += (size_t)snprintf(out + o, n - o, "%%%02X", (unsigned char)ch);
            else
                out[o++] = ch;
        }
        out[o] = 0;
        return;
    default: snprintf(out, n, "file://%s", res_dir); return;
    }
}

/* the FMU's resources folder under a name that is not UTF-8 (a symbolic link
 * made at start, if the file system takes the name) */
static int have_odd_dir = 0;

/* A hostile fmuResourceLocation into out (NULL: none), which must be refused. */
static const char *bad_location(Rng *r, char *out, size_t n)
{
    size_t k;
    switch (below(r, have_odd_dir ? 16 : 14)) {
    case 14: snprintf(out, n, "file://%s/resources-%%FF", fmu_dir); return out;
    case 15: snprintf(out, n, "file://%s/resources-\xff", fmu_dir); return out;
    case 0: return NULL;
    case 1: return "";
    case 2: return "http://localhost/resources/";
    case 3: snprintf(out, n, "file://otherhost%s", res_dir); return out;
    case 4: snprintf(out, n, "file://%s/nonexistent", res_dir); return out;
    case 5: snprintf(out, n, "file://%s", md_path); return out;           /* a file */
    case 6: snprintf(out, n, "file://%s", fmu_dir); return out;           /* no resources */
    case 7: snprintf(out, n, "file://%s%%zz", res_dir); return out;
    case 8: snprintf(out, n, "file://%s%%00", res_dir); return out;
    case 9: snprintf(out, n, "file://%s%%4", res_dir); return out;
    case 10:
        k = (size_t)snprintf(out, n, "file://%s/", res_dir);
        while (k + 2 < n) out[k++] = 'a';
        out[k] = 0;
        return out;
    case 11: return "file:";
    case 12: return "file:///";
    default: return "relative/resources";
    }
}

/* fmi2Instantiate: good, or with one hostile argument (which must give
 * NULL).  The instance, or NULL. */
static fmi2Component instantiate(Seq *S, int hostile, int slot, Inst *into)
{
    Rng *r = &S->r;
    static char name_buf[6000], loc_buf[9000], guid_buf[300];
    char name[64];
    const char *nm = name, *loc = loc_buf, *guid = md.guid;
    fmi2Type type = fmi2CoSimulation;
    fmi2CallbackFunctions *cbp = (fmi2CallbackFunctions *)malloc(sizeof *cbp), cb = {
        logger, alloc_mem, free_mem, NULL, NULL};
    const fmi2CallbackFunctions *fp = cbp;
    int silent = 0, which = -1, k;
    fmi2Component c;
    snprintf(name, sizeof name, "fuzz%ld_%d", S->index, slot);
    cb.componentEnvironment = chance(r, 0.2) ? NULL : (fmi2ComponentEnvironment)new_tag(S, slot);
    if (chance(r, 0.3)) cb.allocateMemory = NULL, cb.freeMemory = NULL;
    good_location(r, loc_buf, sizeof loc_buf);
    if (!hostile && chance(r, 0.15)) {              /* odd names that are still names */
        switch (below(r, 3)) {
        case 0:
            memset(name_buf, 'n', 5000);
            name_buf[5000] = 0;
            nm = name_buf;
            break;
        case 1: nm = "%s%s%n%x%%"; break;
        default: nm = "fl\xc3\xbcgel \xe2\x9c\x88 \xf0\x9f\x9b\xa9"; break;   /* UTF-8 */
        }
    }
    if (hostile) {
        which = (int)below(r, 6);
        switch (which) {
        case 0: {
            /* none, empty, blank, not UTF-8 (stray bytes, an overlong '/', a surrogate) */
            static const char *const names[] = {NULL, "", " ", "\t \r\n\v\f",
                                                " \xff\xfe\xc3(x", "a\xc0\xaf" "b", "\xed\xa0\x80"};
            nm = names[below(r, 7)];
            break;
        }
        case 1: {
            static const int types[] = {fmi2ModelExchange, 2, -1, 12345};
            type = (fmi2Type)types[below(r, 4)];
            break;
        }
        case 2:
            switch (below(r, 5)) {
            case 0: guid = NULL; break;
            case 1: guid = ""; break;
            case 2: guid = "{00000000-0000-0000-0000-000000000000}"; break;
            case 3:
                snprintf(guid_buf, sizeof guid_buf, "%s", md.guid);
                guid_buf[strlen(guid_buf) / 2] ^= 1;
                guid = guid_buf;
                break;
            default:
                snprintf(guid_buf, sizeof guid_buf, "%sx", md.guid);
                guid = guid_buf;
                break;
            }
            break;
        case 3:
            loc = bad_location(r, loc_buf, sizeof loc_buf);
            break;
        case 4:
            fp = NULL;
            silent = 1;
            break;
        default:
            cb.logger = NULL;
            silent = 1;
            break;
        }
    }
    *cbp = cb;
    if (verbose)
        printf("    fmi2Instantiate(name %.40s%s, type %d, guid %s, location %.120s, %s)\n",
               nm ? nm : "NULL", nm && strlen(nm) > 40 ? "..." : "", (int)type,
               guid ? guid : "NULL", loc ? loc : "NULL", !fp ? "no callbacks"
               : !cb.logger ? "no logger" : "callbacks");
    before(S, F_INSTANTIATE);
    c = api.instantiate(nm, type, guid, loc, fp, (fmi2Boolean)below(r, 2),
                        (fmi2Boolean)below(r, 2));
    seconds[F_INSTANTIATE] += now() - t_call;
    counts[F_INSTANTIATE][c ? fmi2OK : fmi2Error]++;   /* an instance, or NULL */
    if (verbose)
        printf("    fmi2Instantiate(hostile %d) -> %s\n", which, c ? "instance" : "NULL");
    if (hostile) {
        if (c) fail("fmi2Instantiate accepted a hostile argument (case %d, name %s, type %d, "
                    "guid %s, location %.200s)", which, nm ? nm : "NULL", (int)type,
                    guid ? guid : "NULL", loc ? loc : "NULL");
        if (silent) {
            inst_silent++;
            if (log_count_call) fail("fmi2Instantiate without a logger logged something");
        } else {
            inst_refused++;
            if (log_worst < fmi2Error)
                fail("fmi2Instantiate refused case %d without an error message", which);
        }
        free(cbp);
        return NULL;
    }
    if (!c) fail("a good fmi2Instantiate returned NULL (location %.300s)", loc);
    inst_good++;
    memset(into, 0, sizeof *into);
    into->c = c;
    into->spec = S_INST;
    into->cb = cbp;
    for (k = 0; k < n_params; k++) {
        const Var *v = param_var[k];
        fmi2Status st;
        if (v->type == T_INT) {
            fmi2Integer x = (fmi2Integer)v->start;
            st = CALL(S, into, F_SETI, api.setInteger(c, &v->vr, 1, &x));
        } else if (v->type == T_BOOL) {
            fmi2Boolean x = v->start != 0.0;
            st = CALL(S, into, F_SETB, api.setBoolean(c, &v->vr, 1, &x));
        } else {
            st = CALL(S, into, F_SETR, api.setReal(c, &v->vr, 1, &v->start));
        }
        if (st > fmi2Warning) fail("--param %s: the FMU refused it", v->name);
    }
    return c;
}

static void free_inst(Seq *S, int k)
{
    Inst *in = &S->in[k];
    before(S, F_FREE);
    api.freeInstance(in->c);
    seconds[F_FREE] += now() - t_call;
    free(in->cb);
    counts[F_FREE][0]++;
    if (stale_ok && S->nfreed < MAX_STALE) S->freed[S->nfreed++] = in->c;
    S->in[k] = S->in[--S->nin];
}

/* a pointer to host memory that is no instance (random bytes) */
static unsigned char junk_mem[512];
static fmi2Component junk(Seq *S)
{
    size_t k;
    for (k = 0; k < sizeof junk_mem; k++) junk_mem[k] = (unsigned char)rnext(&S->r);
    return (fmi2Component)(void *)(junk_mem + 8 * below(&S->r, 16));
}

/* ------------------------------------------------------------------------ */
/* the actions                                                                */
/* ------------------------------------------------------------------------ */

static void record_state(Inst *in, fmi2FMUstate h)
{
    int k;
    for (k = 0; k < in->nst; k++)
        if (in->st[k].h == h) break;
    if (k == in->nst) {
        if (in->nst == MAX_STATES) {             /* a refused free left no room */
            api.freeFMUstate(in->c, &h);
            return;
        }
        in->nst++;
    }
    in->st[k].h = h;
    in->st[k].spec = in->spec;
    in->st[k].setup_done = in->setup_done;
    in->st[k].tainted = in->tainted;
    in->st[k].erred = in->erred;
    in->st[k].t = in->t;
}

static int live_state(const Seq *S, fmi2FMUstate h)
{
    int i, k;
    for (i = 0; i < S->nin; i++)
        for (k = 0; k < S->in[i].nst; k++)
            if (S->in[i].st[k].h == h) return 1;
    return 0;
}

static void act_free_state(Seq *S, Inst *in, int k)
{
    fmi2FMUstate h = in->st[k].h;
    fmi2Status st = CALL(S, in, F_FREESTATE, api.freeFMUstate(in->c, &in->st[k].h));
    expect_at_most(S, st, fmi2Warning, "fmi2FreeFMUstate of a state of this instance");
    if (st <= fmi2Warning) {
        if (in->st[k].h != NULL) fail("fmi2FreeFMUstate returned %s but left *FMUstate set",
                                      ST_NAME[st]);
        if (in->nstale < MAX_STALE) in->stale[in->nstale++] = h;
        in->st[k] = in->st[--in->nst];
    } else {
        in->st[k].h = h;
    }
}

static void act_get_state(Seq *S, Inst *in, Inst *other)
{
    fmi2FMUstate h = NULL;
    fmi2Status st;
    int reuse = in->nst > 0 && chance(&S->r, 0.3), k_reuse = 0;
    if (!S->legal && other && other->nst > 0 && chance(&S->r, 0.1)) {
        h = other->st[below(&S->r, (unsigned)other->nst)].h;
        if (!live_state(S, h) || other == in) return;
        {
            int k, mine = 0;
            for (k = 0; k < in->nst; k++) mine |= in->st[k].h == h;
            if (mine) return;
        }
        st = CALL(S, in, F_GETSTATE, api.getFMUstate(in->c, &h));
        expect_refused(st, "fmi2GetFMUstate with *FMUstate another instance's state");
        return;
    }
    if (in->nst == MAX_STATES && !reuse) act_free_state(S, in, (int)below(&S->r, MAX_STATES));
    if (in->nst == MAX_STATES) reuse = 1;
    if (reuse) {
        k_reuse = (int)below(&S->r, (unsigned)in->nst);
        h = in->st[k_reuse].h;
    }
    st = CALL(S, in, F_GETSTATE, api.getFMUstate(in->c, &h));
    expect_at_most(S, st, fmi2Warning, "fmi2GetFMUstate");
    if (reuse) {
        /* the old state was overwritten, or freed and replaced (the FMU may
           give another pointer back); after a refusal it may be gone: the
           host forgets it */
        fmi2FMUstate old = in->st[k_reuse].h;
        in->st[k_reuse] = in->st[--in->nst];
        if (st <= fmi2Warning && h != old && in->nstale < MAX_STALE)
            in->stale[in->nstale++] = old;
    }
    if (st <= fmi2Warning) {
        if (!h) fail("fmi2GetFMUstate returned %s and no state", ST_NAME[st]);
        record_state(in, h);
    }
}

static void act_serialize(Seq *S, Inst *in)
{
    Saved *sv;
    size_t size = 0;
    fmi2Status st;
    unsigned char *buf;
    Blob *bl;
    if (in->nst == 0) return;
    sv = &in->st[below(&S->r, (unsigned)in->nst)];
    st = CALL(S, in, F_SIZE, api.serializedFMUstateSize(in->c, sv->h, &size));
    expect_at_most(S, st, fmi2Warning, "fmi2SerializedFMUstateSize");
    if (st > fmi2Warning) return;
    if (size == 0 || size > ((size_t)1 << 30)) fail("fmi2SerializedFMUstateSize gave %lu bytes",
                                                   (unsigned long)size);
    buf = (unsigned char *)malloc(size);
    if (!S->legal && chance(&S->r, 0.2)) {
        st = CALL(S, in, F_SER, api.serializeFMUstate(in->c, sv->h, (fmi2Byte *)buf, size - 1));
        expect_refused(st, "fmi2SerializeFMUstate with a buffer one byte short");
    }
    if (!S->legal && chance(&S->r, 0.1)) {
        st = CALL(S, in, F_SER, api.serializeFMUstate(in->c, sv->h, NULL, size));
        expect_refused(st, "fmi2SerializeFMUstate with bytes NULL");
    }
    st = CALL(S, in, F_SER, api.serializeFMUstate(in->c, sv->h, (fmi2Byte *)buf, size));
    expect_at_most(S, st, fmi2Warning, "fmi2SerializeFMUstate");
    if (st > fmi2Warning) {
        free(buf);
        return;
    }
    if (S->nblob == MAX_BLOBS) {
        int k = (int)below(&S->r, MAX_BLOBS);
        free(S->blob[k].b);
        S->blob[k] = S->blob[--S->nblob];
    }
    bl = &S->blob[S->nblob++];
    bl->b = buf;
    bl->n = size;
    bl->spec = sv->spec;
    bl->setup_done = sv->setup_done;
    bl->tainted = sv->tainted;
    bl->erred = sv->erred;
    bl->t = sv->t;
}

static void act_deserialize(Seq *S, Inst *in)
{
    Rng *r = &S->r;
    fmi2FMUstate h = NULL;
    fmi2Status st;
    Blob *bl;
    unsigned char *b;
    size_t n;
    int kind = M_NONE;
    if (!S->legal && chance(r, 0.1)) {               /* no bytes, too many bytes */
        static unsigned char tiny[16];
        switch (below(r, 3)) {
        case 0:
            st = CALL(S, in, F_DESER, api.deSerializeFMUstate(in->c, NULL, 0, &h));
            expect_refused(st, "fmi2DeSerializeFMUstate of no bytes");
            break;
        case 1:
            st = CALL(S, in, F_DESER, api.deSerializeFMUstate(in->c, NULL, 100, &h));
            expect_refused(st, "fmi2DeSerializeFMUstate of NULL");
            break;
        default:      /* a size over both FMUs' limits: refused before anything is read */
            st = CALL(S, in, F_DESER, api.deSerializeFMUstate(in->c, (const fmi2Byte *)tiny,
                                                               (size_t)1 << 40, &h));
            expect_refused(st, "fmi2DeSerializeFMUstate of 2^40 bytes");
            break;
        }
        if (h) fail("a refused fmi2DeSerializeFMUstate gave a state");
        return;
    }
    if (S->nblob == 0 && !S->legal) {             /* bytes to start from */
        if (in->nst == 0) act_get_state(S, in, NULL);
        act_serialize(S, in);
    }
    if (S->nblob == 0) return;
    bl = &S->blob[below(r, (unsigned)S->nblob)];
    if (!S->legal && chance(r, 0.6)) {
        b = mutate(S, bl, &n, &kind);
    } else {
        n = bl->n;
        b = (unsigned char *)malloc(n);
        memcpy(b, bl->b, n);
    }
    if (in->nst == MAX_STATES) act_free_state(S, in, (int)below(r, MAX_STATES));
    if (verbose)
        printf("    deserialize %lu bytes (%s)\n", (unsigned long)n,
               kind == M_NONE ? "as serialised" : kind == M_CUT ? "truncated"
               : kind == M_EXTEND ? "extended" : kind == M_FLIP ? "a bit flipped"
               : "mutated, re-sealed");
    st = CALL(S, in, F_DESER, api.deSerializeFMUstate(in->c, (const fmi2Byte *)b, n, &h));
    free(b);
    if (kind == M_NONE) {
        /* an instance in any phase takes the bytes of a state of its FMU */
        if (st > fmi2Warning && !in->fatal)
            fail("fmi2DeSerializeFMUstate refused bytes the FMU serialised");
    } else if (kind == M_CUT || kind == M_EXTEND || kind == M_FLIP) {
        expect_refused(st, kind == M_CUT ? "truncated state bytes"
                           : kind == M_EXTEND ? "state bytes with bytes appended"
                                              : "state bytes with one bit flipped");
        if (kind == M_FLIP) de_flip_refused++;
        else de_cut_refused++;
    }
    if (st <= fmi2Warning) {
        if (!h) fail("fmi2DeSerializeFMUstate returned %s and no state", ST_NAME[st]);
        if (kind == M_SEALED) de_sealed_ok++;
        else de_ok++;
        if (in->nst == MAX_STATES) {                 /* its free above was refused */
            st = CALL(S, in, F_FREESTATE, api.freeFMUstate(in->c, &h));
            return;
        }
        {   /* the state it restores is the one that was saved */
            Saved *sv = &in->st[in->nst++];
            sv->h = h;
            sv->spec = bl->spec;
            sv->setup_done = bl->setup_done;
            sv->tainted = bl->tainted || kind == M_SEALED;
            sv->erred = bl->erred;
            sv->t = bl->t;
        }
    } else {
        if (h) fail("a refused fmi2DeSerializeFMUstate gave a state");
        if (kind == M_SEALED) de_sealed_refused++;
        else de_refused++;
    }
}

static void act_set_state(Seq *S, Inst *in, Inst *other)
{
    Rng *r = &S->r;
    fmi2Status st;
    Saved *sv;
    if (!S->legal) {
        unsigned u = below(r, 6);
        if (u == 0) {
            st = CALL(S, in, F_SETSTATE, api.setFMUstate(in->c, NULL));
            expect_refused(st, "fmi2SetFMUstate(NULL)");
            return;
        }
        if (u == 1 && other && other != in && other->nst) {
            fmi2FMUstate h = other->st[below(r, (unsigned)other->nst)].h;
            int k, mine = 0;
            for (k = 0; k < in->nst; k++) mine |= in->st[k].h == h;
            if (mine) return;
            st = CALL(S, in, F_SETSTATE, api.setFMUstate(in->c, h));
            expect_refused(st, "fmi2SetFMUstate of another instance's state");
            return;
        }
        if (u == 2 && in->nstale) {
            fmi2FMUstate h = in->stale[below(r, (unsigned)in->nstale)];
            if (live_state(S, h)) return;            /* the address was given out again */
            switch (below(r, 3)) {
            case 0:
                st = CALL(S, in, F_SETSTATE, api.setFMUstate(in->c, h));
                expect_refused(st, "fmi2SetFMUstate of a freed state");
                break;
            case 1:
                st = CALL(S, in, F_FREESTATE, api.freeFMUstate(in->c, &h));
                expect_refused(st, "fmi2FreeFMUstate of a freed state");
                break;
            default: {
                size_t n = 0;
                st = CALL(S, in, F_SIZE, api.serializedFMUstateSize(in->c, h, &n));
                expect_refused(st, "fmi2SerializedFMUstateSize of a freed state");
                break;
            }
            }
            return;
        }
    }
    if (in->nst == 0) return;
    sv = &in->st[below(r, (unsigned)in->nst)];
    st = CALL(S, in, F_SETSTATE, api.setFMUstate(in->c, sv->h));
    expect_at_most(S, st, fmi2Warning, "fmi2SetFMUstate of a state of this instance");
    if (st <= fmi2Warning) {
        if (S->legal) {
            in->spec = sv->spec;
            in->setup_done = sv->setup_done;
            in->tainted = sv->tainted;
            in->erred = sv->erred;
        }
        in->t = sv->t;
    }
}

static void act_get(Seq *S, Inst *in, int type)
{
    size_t nvr = pick_nvr(S, S->legal), k;
    int valid, null_arr = !S->legal && nvr > 0 && chance(&S->r, 0.04);
    unsigned *vr = make_vrs(S, type, nvr, S->legal, 0, &valid);
    fmi2Status st;
    void *vals = malloc((nvr ? nvr : 1) * 8);
    switch (type) {
    case T_REAL: {
        fmi2Real *v = (fmi2Real *)vals;
        st = CALL(S, in, F_GETR, api.getReal(in->c, null_arr ? NULL : vr, nvr, v));
        if (st == fmi2OK && !null_arr)
            for (k = 0; k < nvr; k++) {
                const Var *var = find_var(T_REAL, vr[k]);
                if (var && var->caus != C_INPUT && !isfinite(v[k]))
                    fail("fmi2GetReal returned fmi2OK and %g for value reference %u", v[k],
                         vr[k]);
            }
        break;
    }
    case T_INT:
        st = CALL(S, in, F_GETI, api.getInteger(in->c, vr, nvr, null_arr ? NULL
                                                 : (fmi2Integer *)vals));
        break;
    case T_BOOL: {
        fmi2Boolean *v = (fmi2Boolean *)vals;
        st = CALL(S, in, F_GETB, api.getBoolean(in->c, vr, nvr, null_arr ? NULL : v));
        if (st <= fmi2Warning && !null_arr)
            for (k = 0; k < nvr; k++)
                if (v[k] != fmi2True && v[k] != fmi2False)
                    fail("fmi2GetBoolean returned %d for value reference %u", (int)v[k], vr[k]);
        break;
    }
    default: {
        fmi2String *v = (fmi2String *)vals;
        st = CALL(S, in, F_GETS, api.getString(in->c, null_arr ? NULL : vr, nvr, v));
        if (st <= fmi2Warning && !null_arr)
            for (k = 0; k < nvr; k++) {
                if (!v[k]) fail("fmi2GetString returned NULL for value reference %u", vr[k]);
                if (strlen(v[k]) > ((size_t)1 << 24)) fail("fmi2GetString: a huge string");
            }
        break;
    }
    }
    if (null_arr) expect_refused(st, "a get with a NULL array");
    else if (!valid && !in->fatal) expect_refused(st, "a get with an unknown value reference");
    /* (after an error the FMU may not have what a get asks for: the values of a
       failed initialisation) */
    if (!in->erred) expect_at_most(S, st, fmi2Warning, "a get of valid value references");
    free(vr);
    free(vals);
}

static char long_string[20000];

static void act_set(Seq *S, Inst *in, int type)
{
    Rng *r = &S->r;
    int params = S->legal && (in->spec & (S_INST | S_INIT)) && chance(r, 0.3);
    size_t nvr = pick_nvr(S, S->legal), k;
    int valid, null_arr = !S->legal && nvr > 0 && chance(r, 0.04), clean = 1;
    unsigned *vr;
    fmi2Status st;
    void *vals;
    if (S->legal && type != T_REAL && !params) return;   /* the inputs are all Real */
    if (S->legal && !(in->spec & (S_INST | S_INIT | S_STEP))) return;
    vr = make_vrs(S, type, nvr, S->legal, S->legal && !params, &valid);
    if (params) {                /* legal: parameters, at their start values */
        for (k = 0; k < nvr; k++) {
            const Var *v = pick_var(r, type, C_PARAMETER);
            if (!v) {
                free(vr);
                return;
            }
            vr[k] = v->vr;
        }
    }
    vals = malloc((nvr ? nvr : 1) * 8);
    switch (type) {
    case T_REAL: {
        fmi2Real *v = (fmi2Real *)vals;
        int dirty = !S->legal || (!S->clean && chance(r, 0.3));
        for (k = 0; k < nvr; k++) {
            const Var *var = find_var(T_REAL, vr[k]);
            if (params) v[k] = var->start;
            else if (dirty && chance(r, 0.5)) {
                v[k] = hostile_double(r, var);
                if (!var || !(v[k] >= var->lo && v[k] <= var->hi) || !isfinite(v[k])) clean = 0;
            } else v[k] = var ? clean_double(r, var) : 1.0;
        }
        if (verbose)
            for (k = 0; k < nvr; k++) printf("    setReal vr %u = %.17g\n", vr[k], v[k]);
        st = CALL(S, in, F_SETR, api.setReal(in->c, vr, nvr, null_arr ? NULL : v));
        break;
    }
    case T_INT: {
        fmi2Integer *v = (fmi2Integer *)vals;
        static const int odd[] = {INT_MIN, INT_MAX, -1, 0, 1, 2, 499, 500, 501};
        for (k = 0; k < nvr; k++) {
            const Var *var = find_var(T_INT, vr[k]);
            v[k] = (params || (var && chance(r, 0.5))) && var ? (fmi2Integer)var->start
                   : odd[below(r, sizeof odd / sizeof odd[0])];
        }
        st = CALL(S, in, F_SETI, api.setInteger(in->c, null_arr ? NULL : vr, nvr, v));
        break;
    }
    case T_BOOL: {
        fmi2Boolean *v = (fmi2Boolean *)vals;
        static const int odd[] = {0, 1, 2, -1, INT_MIN};
        for (k = 0; k < nvr; k++) {
            const Var *var = find_var(T_BOOL, vr[k]);
            v[k] = (params || (var && chance(r, 0.5))) && var ? (var->start != 0.0)
                   : (fmi2Boolean)odd[below(r, 5)];
        }
        st = CALL(S, in, F_SETB, api.setBoolean(in->c, vr, nvr, null_arr ? NULL : v));
        break;
    }
    default: {
        fmi2String *v = (fmi2String *)vals;
        int null_elem = 0;
        if (!long_string[0]) memset(long_string, 's', sizeof long_string - 1);
        for (k = 0; k < nvr; k++) {
            const Var *var = find_var(T_STRING, vr[k]);
            switch (params ? 0 : below(r, 7)) {
            case 0: v[k] = var && var->sstart ? var->sstart : ""; break;
            case 1: v[k] = ""; break;
            case 2: v[k] = "%s%n%x%s"; break;
            case 3: v[k] = long_string; break;
            case 4: v[k] = "\xff\xfe\xc3("; break;
            case 5: v[k] = "/nonexistent/aircraft.toml"; break;
            default:
                v[k] = NULL;
                null_elem = 1;
                break;
            }
        }
        st = CALL(S, in, F_SETS, api.setString(in->c, vr, nvr, null_arr ? NULL : v));
        if (null_elem) expect_refused(st, "fmi2SetString with a NULL string");
        break;
    }
    }
    if (null_arr) expect_refused(st, "a set with a NULL array");
    else if (!valid && !in->fatal) expect_refused(st, "a set with an unknown value reference");
    if (S->legal) {
        if (!clean) in->tainted = 1;
        if (clean) expect_at_most(S, st, fmi2Warning, "a set of clean values");
    }
    free(vr);
    free(vals);
}

/* Step sizes: most steps take one size (each new size costs the native FMU
 * a discretisation per instance: ~0.1 s for the flight model under ASan) */
static double hostile_h(Rng *r)
{
    static const double bad[] = {0.0, -0.0, -0.01, -1e300, NAN, INFINITY, -INFINITY};
    static const double odd[] = {1e-300, 4.9406564584124654e-324, 1e300, 1e6, 3600.0, 1e-9,
                                 DBL_MAX};
    unsigned u = below(r, 100);
    if (u < 30) return bad[below(r, sizeof bad / sizeof bad[0])];
    if (u < 38) return odd[below(r, sizeof odd / sizeof odd[0])];
    if (u < 41) return 1e-4 + 0.05 * unif(r);
    return 0.01;
}

static void act_step(Seq *S, Inst *in)
{
    Rng *r = &S->r;
    double h, t = in->t;
    fmi2Status st;
    if (S->legal) {
        unsigned u = below(r, 100);
        h = u < 75 ? 0.01 : u < 88 ? 0.005 : u < 98 ? 0.02 : 1e-4 + 0.03 * unif(r);
        if (!S->clean && chance(r, 0.02)) h = chance(r, 0.5) ? 1e-300 : 50.0;
    } else {
        h = hostile_h(r);
        if (chance(r, 0.15)) {
            static const double ts[] = {NAN, INFINITY, -INFINITY, -1e300, 1e300, -1.0};
            t = chance(r, 0.5) ? ts[below(r, 6)] : t + 1e-6;
        }
    }
    if (verbose) printf("    doStep(t = %.17g, h = %.17g)\n", t, h);
    st = CALL(S, in, F_DOSTEP, api.doStep(in->c, t, h, (fmi2Boolean)below(r, 2)));
    if (S->legal) {
        if (!in->tainted) expect_at_most(S, st, fmi2Discard, "fmi2DoStep with clean inputs");
        if (st <= fmi2Warning) in->t = t + h;
        else if (st == fmi2Discard) in->spec = S_FAILED;
    } else if (st <= fmi2Warning) {
        in->t = t + h;
    }
}

static void act_phase(Seq *S, Inst *in, int which)
{
    Rng *r = &S->r;
    fmi2Status st;
    switch (which) {
    case F_SETUP: {
        double t0 = chance(r, 0.5) ? 0.0 : 10.0 * (unif(r) - 0.5), t1 = 0.0;
        fmi2Boolean stop = (fmi2Boolean)below(r, 2);
        int dirty = !S->legal || (!S->clean && chance(r, 0.2));
        if (stop) t1 = t0 + 1.0 + 100.0 * unif(r);
        if (dirty && chance(r, 0.5)) t0 = hostile_double(r, NULL);
        if (dirty && chance(r, 0.3)) t1 = hostile_double(r, NULL);
        st = CALL(S, in, F_SETUP, api.setupExperiment(in->c, (fmi2Boolean)below(r, 2),
                                                      chance(r, 0.5) ? 1e-6 : hostile_double(r,
                                                      NULL), t0, stop, t1));
        if (S->legal && !dirty) expect_at_most(S, st, fmi2Warning, "fmi2SetupExperiment");
        if (st <= fmi2Warning) {
            in->t = t0;
            in->setup_done = 1;
        }
        break;
    }
    case F_ENTER:
        st = CALL(S, in, F_ENTER, api.enterInitializationMode(in->c));
        expect_at_most(S, st, fmi2Warning, "fmi2EnterInitializationMode");
        if (S->legal && st <= fmi2Warning) in->spec = S_INIT;
        break;
    case F_EXIT:
        st = CALL(S, in, F_EXIT, api.exitInitializationMode(in->c));
        if (!in->tainted) expect_at_most(S, st, fmi2Warning, "fmi2ExitInitializationMode");
        if (S->legal && st <= fmi2Warning) in->spec = S_STEP;
        break;
    case F_TERMINATE:
        st = CALL(S, in, F_TERMINATE, api.terminate(in->c));
        expect_at_most(S, st, fmi2Warning, "fmi2Terminate");
        if (S->legal && st <= fmi2Warning) in->spec = S_TERM;
        break;
    default:
        st = CALL(S, in, F_RESET, api.reset(in->c));
        expect_at_most(S, st, fmi2Warning, "fmi2Reset");
        if (st <= fmi2Warning) {
            if (S->legal) in->spec = S_INST;
            in->setup_done = 0;
            in->tainted = 0;
            in->erred = 0;
            in->t = 0.0;
        }
        break;
    }
}

static void act_misc(Seq *S, Inst *in)
{
    Rng *r = &S->r;
    fmi2Status st, sv = fmi2OK;
    fmi2Real x = 0.0;
    fmi2Integer i = 0;
    fmi2Boolean b = 0;
    fmi2String s = NULL;
    fmi2StatusKind kind = (fmi2StatusKind)(chance(r, 0.8) ? below(r, 4) : 99);
    switch (below(r, 9)) {
    case 0: {
        static const char *const cats[] = {"logStatusWarning", "logAll", "logStatusError",
                                           "noSuchCategory", NULL, ""};
        fmi2String list[4];
        size_t n = below(r, 4), k;
        for (k = 0; k < n; k++) list[k] = cats[below(r, S->legal ? 3 : 6)];
        st = CALL(S, in, F_SETDEBUG, api.setDebugLogging(in->c, (fmi2Boolean)below(r, 2), n,
                                                         (!S->legal && n && chance(r, 0.2))
                                                             ? NULL : list));
        if (S->legal) expect_at_most(S, st, fmi2Warning, "fmi2SetDebugLogging");
        break;
    }
    case 1:
        st = CALL(S, in, F_STATUS, api.getStatus(in->c, kind, S->legal ? &sv : NULL));
        break;
    case 2:
        st = CALL(S, in, F_RSTATUS, api.getRealStatus(in->c, kind, &x));
        if (st == fmi2OK && kind == fmi2LastSuccessfulTime && !isfinite(x))
            fail("fmi2GetRealStatus(fmi2LastSuccessfulTime) returned fmi2OK and %g", x);
        break;
    case 3: st = CALL(S, in, F_ISTATUS, api.getIntegerStatus(in->c, kind, &i)); break;
    case 4:
        st = CALL(S, in, F_BSTATUS, api.getBooleanStatus(in->c, kind, &b));
        if (st <= fmi2Warning && b != fmi2True && b != fmi2False)
            fail("fmi2GetBooleanStatus returned %d", (int)b);
        break;
    case 5: st = CALL(S, in, F_SSTATUS, api.getStringStatus(in->c, kind, &s)); break;
    case 6: {
        fmi2ValueReference vu = 0, vk = 0;
        fmi2Real dk = 1.0, du = 0.0;
        st = CALL(S, in, F_DIRDER, api.getDirectionalDerivative(in->c, &vu, 1, &vk, 1, &dk, &du));
        break;
    }
    case 7: {
        fmi2ValueReference v = 0;
        fmi2Integer order = 1;
        fmi2Real val = 0.0;
        if (chance(r, 0.5))
            st = CALL(S, in, F_SETDER, api.setRealInputDerivatives(in->c, &v, 1, &order, &val));
        else
            st = CALL(S, in, F_GETDER, api.getRealOutputDerivatives(in->c, &v, 1, &order, &val));
        break;
    }
    default:
        st = CALL(S, in, F_CANCEL, api.cancelStep(in->c));
        break;
    }
    (void)st;
}

/* legal: setDebugLogging with the FMU's categories; after a discarded step
 * the statuses that say how far it got (the functions the FMU does not
 * provide are not called: the capability flags say so) */
static void act_misc_legal(Seq *S, Inst *in)
{
    Rng *r = &S->r;
    fmi2Status st;
    if ((in->spec & S_FAILED) && chance(r, 0.7)) {
        fmi2Real x = 0.0;
        fmi2Boolean b = fmi2False;
        if (chance(r, 0.5)) {
            st = CALL(S, in, F_RSTATUS, api.getRealStatus(in->c, fmi2LastSuccessfulTime, &x));
            if (st == fmi2OK && !isfinite(x))
                fail("fmi2GetRealStatus(fmi2LastSuccessfulTime) returned fmi2OK and %g", x);
        } else {
            st = CALL(S, in, F_BSTATUS, api.getBooleanStatus(in->c, fmi2Terminated, &b));
            if (st <= fmi2Warning && b != fmi2True && b != fmi2False)
                fail("fmi2GetBooleanStatus returned %d", (int)b);
        }
        return;
    }
    {
        static const char *const cats[] = {"logStatusWarning", "logStatusDiscard",
                                           "logStatusError", "logStatusFatal", "logAll"};
        fmi2String list[3];
        size_t n = below(r, 3), k;
        for (k = 0; k < n; k++) list[k] = cats[below(r, 5)];
        st = CALL(S, in, F_SETDEBUG, api.setDebugLogging(in->c, (fmi2Boolean)below(r, 2), n,
                                                         list));
        expect_at_most(S, st, fmi2Warning, "fmi2SetDebugLogging with the FMU's categories");
    }
}

/* calls with a NULL instance, host memory that is no instance, or (--stale)
 * a freed one: each must be refused, and free must do nothing */
static void act_not_an_instance(Seq *S)
{
    Rng *r = &S->r;
    fmi2Component c;
    fmi2Status st;
    double x = 0.0;
    fmi2ValueReference vr = 0;
    fmi2FMUstate h = NULL;
    unsigned u = below(r, 3);
    int k;
    if (u == 2 && stale_ok && S->nfreed) {
        c = S->freed[below(r, (unsigned)S->nfreed)];
        for (k = 0; k < S->nin; k++)
            if (S->in[k].c == c) return;              /* the address was given out again */
    } else if (u == 1) {
        c = junk(S);
    } else {
        c = NULL;
    }
    switch (below(r, 6)) {
    case 0:
        st = CALL(S, NULL, F_DOSTEP, api.doStep(c, 0.0, 0.01, fmi2True));
        expect_refused(st, "fmi2DoStep on something that is not an instance");
        break;
    case 1:
        st = CALL(S, NULL, F_GETR, api.getReal(c, &vr, 1, &x));
        expect_refused(st, "fmi2GetReal on something that is not an instance");
        break;
    case 2:
        st = CALL(S, NULL, F_GETSTATE, api.getFMUstate(c, &h));
        expect_refused(st, "fmi2GetFMUstate on something that is not an instance");
        break;
    case 3:
        st = CALL(S, NULL, F_RESET, api.reset(c));
        expect_refused(st, "fmi2Reset on something that is not an instance");
        break;
    case 4:
        st = CALL(S, NULL, F_SETUP, api.setupExperiment(c, 0, 0.0, 0.0, 0, 0.0));
        expect_refused(st, "fmi2SetupExperiment on something that is not an instance");
        break;
    default:
        before(S, F_FREE);
        api.freeInstance(c);
        break;
    }
}

/* one call of a legal sequence: one the state machine allows in in->spec */
static void legal_call(Seq *S, Inst *in, Inst *other)
{
    Rng *r = &S->r;
    int s = in->spec;
    unsigned u = below(r, 100);
    (void)other;
    if (s == S_FATAL) return;
    if (u < 12) {                                           /* the FMU state */
        unsigned v = below(r, 5);
        if (v == 0) act_get_state(S, in, NULL);
        else if (v == 1) act_set_state(S, in, NULL);
        else if (v == 2) act_serialize(S, in);
        else if (v == 3) act_deserialize(S, in);
        else if (in->nst) act_free_state(S, in, (int)below(r, (unsigned)in->nst));
        return;
    }
    if (u < 14) {
        act_phase(S, in, F_RESET);
        return;
    }
    if (u < 16) {
        act_misc_legal(S, in);
        return;
    }
    switch (s) {
    case S_INST:
        if (!in->setup_done || u < 30) act_phase(S, in, F_SETUP);
        else if (u < 60) act_set(S, in, (int)below(r, 4));
        else act_phase(S, in, F_ENTER);
        return;
    case S_INIT:
        if (u < 40) act_set(S, in, (int)below(r, 4));
        else if (u < 60) act_get(S, in, (int)below(r, 4));
        else act_phase(S, in, F_EXIT);
        return;
    case S_STEP:
        if (u < 65) act_step(S, in);
        else if (u < 78) act_set(S, in, T_REAL);
        else if (u < 96) act_get(S, in, (int)below(r, 4));
        else act_phase(S, in, F_TERMINATE);
        return;
    case S_FAILED:
        if (u < 60) act_get(S, in, (int)below(r, 4));
        else if (u < 70) act_phase(S, in, F_TERMINATE);
        else act_phase(S, in, F_RESET);
        return;
    default:                                                /* terminated, error */
        if (u < 70) act_get(S, in, (int)below(r, 4));
        else act_phase(S, in, F_RESET);
        return;
    }
}

static void hostile_call(Seq *S, Inst *in, Inst *other)
{
    Rng *r = &S->r;
    unsigned u = below(r, 100);
    if (u < 22) act_step(S, in);
    else if (u < 34) act_set(S, in, chance(r, 0.6) ? T_REAL : (int)below(r, 4));
    else if (u < 46) act_get(S, in, chance(r, 0.6) ? T_REAL : (int)below(r, 4));
    else if (u < 56) act_phase(S, in, F_SETUP + (int)below(r, 5));
    else if (u < 60) act_get_state(S, in, other);
    else if (u < 65) act_set_state(S, in, other);
    else if (u < 68) {
        if (in->nst) act_free_state(S, in, (int)below(r, (unsigned)in->nst));
    } else if (u < 73) act_serialize(S, in);
    else if (u < 83) act_deserialize(S, in);
    else if (u < 90) act_misc(S, in);
    else if (u < 95) act_not_an_instance(S);
    else {
        const char *v = api.getVersion(), *p = api.getTypesPlatform();
        if (!v || strcmp(v, "2.0") != 0) fail("fmi2GetVersion returned %s", v ? v : "NULL");
        if (!p || strcmp(p, "default") != 0)
            fail("fmi2GetTypesPlatform returned %s", p ? p : "NULL");
    }
}

static void run_sequence(long idx)
{
    Seq *S = (Seq *)calloc(1, sizeof *S);
    int k, n_inst, calls;
    long c;
    S->index = idx;
    S->r.s = seed * 0x100000001B3ull + 0x1234567u;
    S->r.s = rnext(&S->r) ^ ((uint64_t)(idx + 1) * 0xD1B54A32D192ED03ull);
    rnext(&S->r);
    S->legal = chance(&S->r, 1.0 / 3.0);
    S->clean = S->legal && chance(&S->r, 0.5);
    cur_seq = idx;
    cur_call = 0;
    if (S->legal) n_legal++;
    else n_hostile++;
    n_inst = 1 + (int)below(&S->r, (unsigned)max_inst);
    calls = (int)(max_calls / 3 + below(&S->r, (unsigned)(max_calls - max_calls / 3 + 1)));
    printf("SEQ %ld %s%s instances=%d calls=%d\n", idx, S->legal ? "legal" : "hostile",
           S->legal ? (S->clean ? " clean" : " dirty") : "", n_inst, calls);
    fflush(stdout);
    for (k = 0; k < 1 + (int)below(&S->r, 3); k++)
        if (chance(&S->r, 0.7)) instantiate(S, 1, k, NULL);
    for (k = 0; k < n_inst; k++)
        if (instantiate(S, 0, k, &S->in[S->nin])) S->nin++;
    if (!S->legal)                     /* most hostile calls then meet a stepping instance */
        for (k = 0; k < S->nin; k++)
            if (chance(&S->r, 0.7)) {
                Inst *in = &S->in[k];
                CALL(S, in, F_SETUP, api.setupExperiment(in->c, fmi2False, 0.0, 0.0, fmi2False,
                                                         0.0));
                CALL(S, in, F_ENTER, api.enterInitializationMode(in->c));
                CALL(S, in, F_EXIT, api.exitInitializationMode(in->c));
            }
    for (c = 0; c < calls && S->nin > 0; c++) {
        int i = (int)below(&S->r, (unsigned)S->nin);
        Inst *in = &S->in[i], *other = &S->in[below(&S->r, (unsigned)S->nin)];
        if (chance(&S->r, 0.02)) {                     /* an instance goes, another comes */
            if (!S->legal || (in->spec & (S_TERM | S_ERROR | S_FATAL | S_INST)))
                free_inst(S, i);
            if (S->nin < max_inst && chance(&S->r, 0.8) &&
                instantiate(S, 0, S->nin + 4, &S->in[S->nin]))
                S->nin++;
            continue;
        }
        if (chance(&S->r, 0.02)) {
            instantiate(S, 1, 9, NULL);
            continue;
        }
        if (S->legal) legal_call(S, in, other);
        else hostile_call(S, in, other);
    }
    /* the end: a legal host terminates what runs, then frees */
    while (S->nin > 0) {
        Inst *in = &S->in[S->nin - 1];
        if (S->legal && (in->spec & (S_STEP | S_FAILED)) && chance(&S->r, 0.7))
            act_phase(S, in, F_TERMINATE);
        if (chance(&S->r, 0.5))
            while (in->nst) act_free_state(S, in, in->nst - 1);
        free_inst(S, S->nin - 1);
    }
    for (k = 0; k < S->nblob; k++) free(S->blob[k].b);
    free(S);
}

/* ------------------------------------------------------------------------ */

static void usage(void)
{
    fprintf(stderr, "usage: fuzz_host FMU_DIR [--lib PATH] [--seed S] [--first I] "
            "[--sequences N] [--calls K] [--instances M] [--preload LIB] [--stale] "
            "[--param NAME=VALUE] [--verbose] [--no-unload]\n");
    exit(2);
}

static void load(void)
{
    if (preload[0] && !dlopen(preload, RTLD_NOW | RTLD_GLOBAL)) {
        fprintf(stderr, "fuzz_host: dlopen %s: %s\n", preload, dlerror());
        exit(2);
    }
    lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fuzz_host: dlopen %s: %s\n", lib_path, dlerror());
        exit(2);
    }
#define SYM(field, name)                                                       \
    do {                                                                       \
        *(void **)(&api.field) = dlsym(lib, name);                             \
        if (!api.field) {                                                      \
            fprintf(stderr, "fuzz_host: %s has no %s\n", lib_path, name);      \
            exit(2);                                                           \
        }                                                                      \
    } while (0)
    SYM(getTypesPlatform, "fmi2GetTypesPlatform");
    SYM(getVersion, "fmi2GetVersion");
    SYM(setDebugLogging, "fmi2SetDebugLogging");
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
    SYM(getDirectionalDerivative, "fmi2GetDirectionalDerivative");
    SYM(setRealInputDerivatives, "fmi2SetRealInputDerivatives");
    SYM(getRealOutputDerivatives, "fmi2GetRealOutputDerivatives");
    SYM(doStep, "fmi2DoStep");
    SYM(cancelStep, "fmi2CancelStep");
    SYM(getStatus, "fmi2GetStatus");
    SYM(getRealStatus, "fmi2GetRealStatus");
    SYM(getIntegerStatus, "fmi2GetIntegerStatus");
    SYM(getBooleanStatus, "fmi2GetBooleanStatus");
    SYM(getStringStatus, "fmi2GetStringStatus");
#undef SYM
}

int main(int argc, char **argv)
{
    int k, f, s;
    long total[5] = {0, 0, 0, 0, 0};
    const char *params[MAX_PARAMS];
    g_argc = argc;
    g_argv = argv;
    setvbuf(stdout, NULL, _IOLBF, 0);     /* what was printed is there when a report ends it */
    if (argc < 2) usage();
    if (!realpath(argv[1], fmu_dir)) {
        fprintf(stderr, "fuzz_host: no folder %s\n", argv[1]);
        return 2;
    }
    for (k = 2; k < argc; k++) {
        const char *a = argv[k];
        const char *v = k + 1 < argc ? argv[k + 1] : NULL;
        if (!strcmp(a, "--stale")) stale_ok = 1;
        else if (!strcmp(a, "--verbose")) verbose = 1;
        else if (!strcmp(a, "--no-unload")) unload = 0;
        else if (!v) usage();
        else if (!strcmp(a, "--lib")) snprintf(lib_path, sizeof lib_path, "%s", v), k++;
        else if (!strcmp(a, "--preload")) snprintf(preload, sizeof preload, "%s", v), k++;
        else if (!strcmp(a, "--seed")) seed = strtoull(v, NULL, 10), k++;
        else if (!strcmp(a, "--first")) first = strtol(v, NULL, 10), k++;
        else if (!strcmp(a, "--sequences")) n_seq = strtol(v, NULL, 10), k++;
        else if (!strcmp(a, "--calls")) max_calls = strtol(v, NULL, 10), k++;
        else if (!strcmp(a, "--instances")) max_inst = (int)strtol(v, NULL, 10), k++;
        else if (!strcmp(a, "--param") && n_params < MAX_PARAMS) params[n_params++] = v, k++;
        else usage();
    }
    if (max_calls < 3) max_calls = 3;
    if (max_inst < 1) max_inst = 1;
    if (max_inst > MAX_INST) max_inst = MAX_INST;
    snprintf(md_path, sizeof md_path, "%s/modelDescription.xml", fmu_dir);
    snprintf(res_dir, sizeof res_dir, "%s/resources", fmu_dir);
    read_md();
    {
        char odd[4300];
        snprintf(odd, sizeof odd, "%s/resources-\xff", fmu_dir);
        have_odd_dir = symlink(res_dir, odd) == 0 || access(odd, F_OK) == 0;
    }
    for (k = 0; k < n_params; k++) {          /* --param NAME=VALUE */
        const char *eq = strchr(params[k], '=');
        int j;
        for (j = 0; eq && j < md.nv; j++)
            if (strlen(md.v[j].name) == (size_t)(eq - params[k]) &&
                !strncmp(md.v[j].name, params[k], (size_t)(eq - params[k])) &&
                md.v[j].caus == C_PARAMETER && md.v[j].type != T_STRING)
                break;
        if (!eq || j == md.nv) {
            fprintf(stderr, "fuzz_host: --param %s: no such Real/Integer/Boolean parameter\n",
                    params[k]);
            return 2;
        }
        md.v[j].start = !strcmp(eq + 1, "true") ? 1.0 : !strcmp(eq + 1, "false") ? 0.0
                        : strtod(eq + 1, NULL);
        param_var[k] = &md.v[j];
    }
    if (!lib_path[0])
        snprintf(lib_path, sizeof lib_path, "%s/binaries/linux64/%s.so", fmu_dir, md.ident);
#ifdef FUZZ_ASAN
    /* ASan's own handlers report a signal with its stack; then this says where */
    __sanitizer_set_death_callback(on_sanitizer_death);
#else
    signal(SIGSEGV, on_signal);
    signal(SIGBUS, on_signal);
    signal(SIGFPE, on_signal);
    signal(SIGILL, on_signal);
    signal(SIGABRT, on_signal);
#endif
    load();
    printf("FUZZ %s seed=%llu first=%ld sequences=%ld variables=%d\n", md.ident, seed, first,
           n_seq, md.nv);
    fflush(stdout);
    for (k = 0; k < n_seq; k++) run_sequence(first + k);
    cur_seq = -1;
    cur_fn = "(unload)";
    if (unload && dlclose(lib) != 0) {
        fprintf(stderr, "fuzz_host: dlclose: %s\n", dlerror());
        return 1;
    }
    for (f = 0; f < F_N; f++)
        for (s = 0; s < 5; s++) total[s] += counts[f][s];
    printf("STATUS ok=%ld warning=%ld discard=%ld error=%ld fatal=%ld\n", total[0], total[1],
           total[2], total[3], total[4]);
    printf("INSTANTIATE good=%ld refused=%ld silent=%ld\n", inst_good, inst_refused,
           inst_silent);
    printf("STATE deserialized=%ld refused=%ld cut_refused=%ld flip_refused=%ld "
           "sealed_accepted=%ld sealed_refused=%ld\n", de_ok, de_refused, de_cut_refused,
           de_flip_refused, de_sealed_ok, de_sealed_refused);
    printf("AFTER_FATAL refused=%ld\n", fatal_refusals);
    for (f = 0; f < F_N; f++)
        printf("CALL %s %ld %ld %ld %ld %ld %.3f s\n", FN_NAME[f], counts[f][0], counts[f][1],
               counts[f][2], counts[f][3], counts[f][4], seconds[f]);
    printf("FUZZ DONE sequences=%ld legal=%ld hostile=%ld calls=%ld messages=%ld\n",
           n_legal + n_hostile, n_legal, n_hostile, n_calls, n_log);
    return 0;
}

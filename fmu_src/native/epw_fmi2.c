/*
 * EnginePylonWing native FMU: the FMI 2.0 co-simulation interface over the
 * numerical core (epw_core.h), and the model part of the FMI 3.0 layer:
 * epw_fmi3.c includes this file with its fmi2* functions renamed (not
 * exported there) and EPW_FMI3 defined (EPW_NAME: the messages name the FMI
 * 3.0 functions and types), and maps each fmi3 function onto them.
 *
 * What this file does, and why it is written this way
 * ---------------------------------------------------
 * - The model is data, not code: fmi2Instantiate reads resources/model.bin
 *   (written at export by epw_mmae.native_blob.model_blob) from the
 *   fmuResourceLocation URI, and the core checks its layout.  The same two C
 *   files therefore serve every export, and sources/ compiles alone.
 * - The GUID is derived from the model's fingerprint (the SHA-256 the
 *   exporter puts in the blob): a modelDescription.xml and a model.bin of
 *   different exports are refused at instantiation, without a GUID compiled
 *   into the binary.
 * - No global mutable state: every instance owns its parsed model, its core
 *   and its buffers, so any number of instances live in one process and
 *   nothing needs a lock.  (A consequence: an instance pointer is checked by
 *   a magic number only; a host that uses a freed instance is not caught.)
 * - Nothing is allocated per step: doStep and getReal use buffers made at
 *   instantiation (the core allocates only for a step size it has not seen).
 * - Inputs are stored when set and checked when they are used (doStep), as
 *   in the Python FMU: an input that is not finite or out of its range gives
 *   fmi2Discard from doStep naming it, its value and its range, and the
 *   instance steps on once the input is good.
 * - The configuration was fixed at export: the parameters exist (their start
 *   values are the export's) so that hosts and users can see it, but setting
 *   another value is an error that says how to export another FMU.
 * - Messages go to the host's logger as "%s" with the text as the argument
 *   (a message that contains '%' cannot be misread as a format).  Errors and
 *   discarded steps always reach the logger; other messages only when the
 *   host turned logging on (and asked for their category).
 *
 * C99, libc and libm only (plus kernel32's UTF-8 conversion on Windows).
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#endif

#include "fmi2Functions.h"
#include "epw_core.h"
#include "epw_fmi_args.h"          /* the rules for fmi2Instantiate's arguments, shared */

/* The names in the messages: this file is also the model part of the FMI 3.0
 * layer (epw_fmi3.c includes it with EPW_FMI3 defined), whose functions and
 * types have other names. */
#ifdef EPW_FMI3
#define EPW_NAME(fmi2name, fmi3name) fmi3name
#else
#define EPW_NAME(fmi2name, fmi3name) fmi2name
#endif

#define INSTANCE_MAGIC 0x45504e49u     /* "EPNI" */
#define SNAP_MAGIC 0x45504e53u         /* "EPNS" */
#define MODEL_FILE "model.bin"
#define UNITS_FILE "units.txt"          /* "vr unit" per Real variable, for the messages */
#define UNITS_MAX_BYTES ((size_t)1 << 20)
#define MODEL_MAX_BYTES ((size_t)256 << 20)
#define STATE_MAX_BYTES ((size_t)256 << 20)
#define VR_TABLE_MAX 1000000u          /* value references above this are refused at export */
#define MSG_LEN 2048
#define OUT_CHUNK 64                   /* output rows per core call in getReal */
/* [s] the DefaultExperiment's stepSize (epw_mmae.interface.DEFAULT_EXPERIMENT, keep in step):
   discretised in fmi2ExitInitializationMode, so that a host stepping at it has no costly
   first step */
#define DEFAULT_STEP 0.01
/* Mach number above which exitInitializationMode warns (epw_mmae.limits.MACH_WARN;
   tests/test_native_fmu.py checks that the two agree).  The exporter refuses
   M >= MACH_MAX, so a native FMU never has one. */
#define MACH_WARN 0.8

/* the FMU state layout of this layer (the core's bytes are inside), version 1 */
static const unsigned char STATE_MAGIC[8] = {'E', 'P', 'W', 'N', '2', 'S', 'T', 0};
#define STATE_VERSION 1u
#define STATE_FP_LEN 64                /* hex SHA-256 of the model */
#define STATE_HEAD (8 + 4 * 6 + STATE_FP_LEN + 8)

enum { PH_INSTANTIATED = 1, PH_INITIALIZATION = 2, PH_STEPPING = 3, PH_TERMINATED = 4,
       PH_ERROR = 5 };

/* log categories (the modelDescription's LogCategories, in this order) */
static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};
#define N_CATEGORIES 5
#define CAT_ALL_BITS 0x1fu

typedef struct Snap {
    unsigned magic;
    struct Snap *next;
    size_t size, cap;
    unsigned char *bytes;            /* this layer's state layout */
} Snap;

typedef struct {
    unsigned magic;
    fmi2CallbackFunctions cb;
    char *name;
    int logging;
    unsigned cats;                   /* categories the host asked for (bits of CATEGORIES) */
    epw_model *model;
    epw_core *core;
    size_t n_phys, n_mount, n_vars;
    int phase;
    double t0;
    double *u;                       /* physical inputs as set */
    double *p;                       /* mount inputs as set */
    double *p_start;                 /* the export (reference) mount */
    unsigned char *p_dirty;          /* set since the last step took them */
    int any_dirty;
    int time_warned;
    int slow_said;                   /* EPW_WORK_* causes of a slow step said (once each) */
    int modal_at_start;              /* modal after initialisation, and its leaving not said yet */
    const epw_var **by_vr[4];        /* per FMI type: value reference -> variable */
    unsigned n_by_vr[4];
    const epw_var **phys_var, **mount_var;   /* the variable of physical / mount input k */
    char *units_text;                /* resources/units.txt, split in place */
    const char **unit_of;            /* Real value reference -> unit ("" if none) */
    int rows[OUT_CHUNK];
    size_t pos[OUT_CHUNK];
    double ybuf[OUT_CHUNK];
    char why[MSG_LEN];               /* why the instance is in the error phase */
    char msg[MSG_LEN];
    Snap *snaps;                     /* the FMU states this instance made */
} Instance;

/* ------------------------------------------------------------------------ */
/* small helpers                                                             */
/* ------------------------------------------------------------------------ */

static const char *phase_name(int ph)
{
    switch (ph) {
    case PH_INSTANTIATED: return "instantiated";
    case PH_INITIALIZATION: return "in initialization mode";
    case PH_STEPPING: return "stepping";
    case PH_TERMINATED: return "terminated";
    case PH_ERROR: return "in the error state";
    default: return "in an unknown state";
    }
}

static const char *type_name(int type)
{
    switch (type) {
    case EPW_TYPE_REAL: return EPW_NAME("Real", "Float64");
    case EPW_TYPE_INTEGER: return EPW_NAME("Integer", "Int32");
    case EPW_TYPE_BOOLEAN: return "Boolean";
    case EPW_TYPE_STRING: return "String";
    default: return "?";
    }
}

/* The shortest decimal text that reads back as v (as Python's repr), so
 * messages show the value the host set. */
static void fmt_num(char *buf, size_t len, double v)
{
    int prec;
    if (isnan(v)) { snprintf(buf, len, "nan"); return; }
    if (isinf(v)) { snprintf(buf, len, v > 0 ? "inf" : "-inf"); return; }
    for (prec = 1; prec <= 17; prec++) {
        snprintf(buf, len, "%.*g", prec, v);
        if (strtod(buf, NULL) == v) break;
    }
    /* %g writes 120 as 1.2e+02 at 2 digits: plain notation for moderate
       magnitudes, with the same digits */
    if (strchr(buf, 'e') && v != 0.0 && fabs(v) >= 1e-4 && fabs(v) < 1e7) {
        int e10 = (int)floor(log10(fabs(v)));
        int dec = prec - 1 - e10;
        snprintf(buf, len, "%.*f", dec > 0 ? dec : 0, v);
    }
}

/* text appended to a fixed buffer, truncated at its end */
static void appendf(char *buf, size_t len, const char *fmt, ...)
{
    size_t n = strlen(buf);
    va_list ap;
    if (n + 1 >= len) return;
    va_start(ap, fmt);
    vsnprintf(buf + n, len - n, fmt, ap);
    va_end(ap);
}

/* "lo .. hi unit" of an input (the unit from resources/units.txt, if any) */
static void range_text(char *buf, size_t len, const epw_var *v, const char *unit)
{
    char a[40], b[40];
    const char *sp = (unit && unit[0] && strcmp(unit, "1") != 0) ? " " : "";
    if (!sp[0]) unit = "";
    fmt_num(a, sizeof a, v->lo);
    fmt_num(b, sizeof b, v->hi);
    if (isinf(v->lo) && isinf(v->hi)) snprintf(buf, len, "any finite value");
    else if (isinf(v->hi)) snprintf(buf, len, ">= %s%s%s", a, sp, unit);
    else if (isinf(v->lo)) snprintf(buf, len, "<= %s%s%s", b, sp, unit);
    else snprintf(buf, len, "%s .. %s%s%s", a, b, sp, unit);
}

static char *dup_str(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

/* little-endian encoding of the state layout (independent of the host) */
static void put_u32(unsigned char *b, unsigned long v)
{
    b[0] = (unsigned char)(v & 0xff); b[1] = (unsigned char)((v >> 8) & 0xff);
    b[2] = (unsigned char)((v >> 16) & 0xff); b[3] = (unsigned char)((v >> 24) & 0xff);
}
static unsigned long get_u32(const unsigned char *b)
{
    return (unsigned long)b[0] | ((unsigned long)b[1] << 8) | ((unsigned long)b[2] << 16) |
           ((unsigned long)b[3] << 24);
}
static void put_u64(unsigned char *b, unsigned long long v)
{
    int k;
    for (k = 0; k < 8; k++) b[k] = (unsigned char)((v >> (8 * k)) & 0xff);
}
static unsigned long long get_u64(const unsigned char *b)
{
    unsigned long long v = 0;
    int k;
    for (k = 7; k >= 0; k--) v = (v << 8) | b[k];
    return v;
}
static void put_f64(unsigned char *b, double d)
{
    unsigned long long v;
    memcpy(&v, &d, sizeof v);
    put_u64(b, v);
}
static double get_f64(const unsigned char *b)
{
    unsigned long long v = get_u64(b);
    double d;
    memcpy(&d, &v, sizeof d);
    return d;
}

/* CRC-32 (IEEE 802.3, as zlib.crc32); the table lives on the stack so that
 * there is no static mutable data. */
static unsigned long crc32_of(const unsigned char *p, size_t n)
{
    unsigned long table[256], c;
    size_t i;
    int k;
    for (i = 0; i < 256; i++) {
        c = (unsigned long)i;
        for (k = 0; k < 8; k++) c = (c & 1) ? 0xEDB88320ul ^ (c >> 1) : c >> 1;
        table[i] = c;
    }
    c = 0xFFFFFFFFul;
    for (i = 0; i < n; i++) c = table[(c ^ p[i]) & 0xff] ^ (c >> 8);
    return (c ^ 0xFFFFFFFFul) & 0xFFFFFFFFul;
}

/* ------------------------------------------------------------------------ */
/* logging                                                                   */
/* ------------------------------------------------------------------------ */

static int status_cat(fmi2Status s)
{
    switch (s) {
    case fmi2Warning: return 0;
    case fmi2Discard: return 1;
    case fmi2Error: return 2;
    case fmi2Fatal: return 3;
    default: return 4;
    }
}

/* A message to the host.  Errors and discarded steps always go out (a host
 * that gets fmi2Error must be able to say why); the rest only with logging
 * on and its category asked for. */
static void say_to(const fmi2CallbackFunctions *cb, const char *name, int logging, unsigned cats,
                   fmi2Status st, const char *fmt, va_list ap)
{
    char buf[MSG_LEN];
    int cat = status_cat(st);
    int always = (st == fmi2Discard || st == fmi2Error || st == fmi2Fatal);
    if (!cb || !cb->logger) return;
    if (!always && !(logging && (cats & ((1u << cat) | (1u << 4))))) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    cb->logger(cb->componentEnvironment, name ? name : "", st, CATEGORIES[cat], "%s", buf);
}

static void say(Instance *in, fmi2Status st, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    say_to(&in->cb, in->name, in->logging, in->cats, st, fmt, ap);
    va_end(ap);
}

static void say_cb(const fmi2CallbackFunctions *cb, const char *name, fmi2Status st,
                   const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    say_to(cb, name, 1, CAT_ALL_BITS, st, fmt, ap);
    va_end(ap);
}

static Instance *as_instance(fmi2Component c)
{
    Instance *in = (Instance *)c;
    return (in && in->magic == INSTANCE_MAGIC) ? in : NULL;
}

#define BEGIN(fname)                                                                         \
    Instance *in = as_instance(c);                                                           \
    const char *const FN = fname;                                                            \
    if (!in) return fmi2Error;                                                               \
    (void)FN

#define NEED(cond, ...)                                                                      \
    do {                                                                                     \
        if (!(cond)) {                                                                       \
            say(in, fmi2Error, __VA_ARGS__);                                                 \
            return fmi2Error;                                                                \
        }                                                                                    \
    } while (0)

/* ------------------------------------------------------------------------ */
/* the model file                                                            */
/* ------------------------------------------------------------------------ */

static FILE *open_read(const char *path)
{
#ifdef _WIN32
    /* the path is UTF-8 (a URI); fopen would read it in the ANSI code page */
    wchar_t wpath[4096];
    if (MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, path, -1, wpath, 4096) <= 0)
        return NULL;
    return _wfopen(wpath, L"rb");
#else
    return fopen(path, "rb");
#endif
}

/* The whole file in a new buffer (NULL and a message on failure). */
static unsigned char *read_file(const char *path, size_t limit, size_t *len, char *msg,
                                size_t msglen)
{
    FILE *f = open_read(path);
    unsigned char *buf = NULL, *nb;
    size_t cap = 0, n = 0, got;
    if (!f) {
        snprintf(msg, msglen, "cannot open %s (is %s the FMU's resources folder?)", path,
                 EPW_NAME("fmuResourceLocation", "resourcePath"));
        return NULL;
    }
    for (;;) {
        if (n == cap) {
            size_t ncap = cap ? 2 * cap : (size_t)1 << 16;
            if (cap >= limit) {
                snprintf(msg, msglen, "the file %s is larger than %lu bytes", path,
                         (unsigned long)limit);
                free(buf);
                fclose(f);
                return NULL;
            }
            nb = (unsigned char *)realloc(buf, ncap);
            if (!nb) {
                snprintf(msg, msglen, "out of memory reading %s", path);
                free(buf);
                fclose(f);
                return NULL;
            }
            buf = nb;
            cap = ncap;
        }
        got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (got == 0) break;
    }
    if (ferror(f)) {
        snprintf(msg, msglen, "cannot read %s", path);
        free(buf);
        fclose(f);
        return NULL;
    }
    fclose(f);
    *len = n;
    return buf;
}

/* "{xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx}" from the first 32 hex digits of
 * the fingerprint; native_fmu.py writes the same into the modelDescription. */
static int guid_of(const char *fp, char *out, size_t len)
{
    static const int groups[5] = {8, 4, 4, 4, 12};
    size_t k = 0, o = 0;
    int g, j;
    if (len < 39 || !fp) return 0;
    out[o++] = '{';
    for (g = 0; g < 5; g++) {
        if (g) out[o++] = '-';
        for (j = 0; j < groups[g]; j++, k++) {
            int ch = (unsigned char)fp[k];
            if (epw_hexval(ch) < 0) return 0;
            out[o++] = (char)((ch >= 'A' && ch <= 'F') ? ch - 'A' + 'a' : ch);
        }
    }
    out[o++] = '}';
    out[o] = 0;
    return 1;
}

static int guid_equal(const char *a, const char *b)
{
    for (; *a && *b; a++, b++) {
        int x = (unsigned char)*a, y = (unsigned char)*b;
        if (x >= 'A' && x <= 'F') x += 'a' - 'A';
        if (y >= 'A' && y <= 'F') y += 'a' - 'A';
        if (x != y) return 0;
    }
    return *a == *b;
}

/* ------------------------------------------------------------------------ */
/* instances                                                                 */
/* ------------------------------------------------------------------------ */

static const epw_var *find_var(const Instance *in, int type, fmi2ValueReference vr)
{
    if (type < 0 || type > 3 || vr >= in->n_by_vr[type]) return NULL;
    return in->by_vr[type][vr];
}

/* any variable with this value reference (for the message on a wrong type) */
static const epw_var *find_any(const Instance *in, fmi2ValueReference vr, int *type)
{
    int t;
    for (t = 0; t < 4; t++) {
        const epw_var *v = find_var(in, t, vr);
        if (v) {
            *type = t;
            return v;
        }
    }
    return NULL;
}

static const char *unit_of(const Instance *in, const epw_var *v)
{
    if (!in->unit_of || v->type != EPW_TYPE_REAL || v->vr >= in->n_by_vr[EPW_TYPE_REAL])
        return "";
    return in->unit_of[v->vr] ? in->unit_of[v->vr] : "";
}

/* resources/units.txt: "vr unit" lines (Real variables), for the messages
 * only.  Anything unexpected leaves the units out; it never fails the
 * instantiation. */
static void load_units(Instance *in, const char *dir)
{
    char path[EPW_ARGS_PATH_MAX], msg[256];
    size_t len = 0, i = 0;
    char *t;
    if (!epw_join(dir, UNITS_FILE, path, sizeof path)) return;
    t = (char *)read_file(path, UNITS_MAX_BYTES, &len, msg, sizeof msg);
    if (!t) return;
    in->unit_of = (const char **)calloc(in->n_by_vr[EPW_TYPE_REAL] ? in->n_by_vr[EPW_TYPE_REAL]
                                        : 1, sizeof(char *));
    if (!in->unit_of) {
        free(t);
        return;
    }
    in->units_text = t;
    while (i < len) {
        unsigned long vr = 0;
        size_t u0, u1;
        int digits = 0;
        while (i < len && t[i] >= '0' && t[i] <= '9') {
            vr = vr * 10 + (unsigned long)(t[i++] - '0');
            if (++digits > 9) break;
        }
        if (i < len && t[i] == ' ' && digits > 0 && digits <= 9) {
            u0 = ++i;
            while (i < len && t[i] != '\n' && (size_t)(i - u0) < 32 &&
                   ((t[i] >= 'a' && t[i] <= 'z') || (t[i] >= 'A' && t[i] <= 'Z') ||
                    (t[i] >= '0' && t[i] <= '9') || t[i] == '.' || t[i] == '/'))
                i++;
            u1 = i;
            if ((i == len || t[i] == '\n') && u1 > u0 && vr < in->n_by_vr[EPW_TYPE_REAL]) {
                t[u1] = 0;          /* the newline (or the end: the buffer has room) */
                in->unit_of[vr] = t + u0;
                i = u1 + 1;
                continue;
            }
        }
        while (i < len && t[i] != '\n') i++;
        i++;
    }
}

static void free_instance(Instance *in)
{
    int t;
    Snap *s, *next;
    if (!in) return;
    for (s = in->snaps; s; s = next) {
        next = s->next;
        s->magic = 0;
        free(s->bytes);
        free(s);
    }
    if (in->core) epw_core_free(in->core);
    if (in->model) epw_model_free(in->model);
    for (t = 0; t < 4; t++) free((void *)in->by_vr[t]);
    free(in->units_text);
    free((void *)in->unit_of);
    free((void *)in->phys_var);
    free((void *)in->mount_var);
    free(in->u);
    free(in->p);
    free(in->p_start);
    free(in->p_dirty);
    free(in->name);
    in->magic = 0;
    free(in);
}

/* the inputs and flags at their start values (instantiation and reset) */
static void to_start(Instance *in)
{
    size_t k;
    for (k = 0; k < in->n_phys; k++) in->u[k] = in->phys_var[k]->start;
    for (k = 0; k < in->n_mount; k++) {
        in->p[k] = in->p_start[k];
        in->p_dirty[k] = 0;
    }
    in->any_dirty = 0;
    in->time_warned = 0;
    in->slow_said = 0;
    in->modal_at_start = 0;
    in->t0 = 0.0;
    in->why[0] = 0;
    in->phase = PH_INSTANTIATED;
}

/* The variable table, checked against the model's dimensions, into the
 * lookup tables.  0 and a message when the table is not usable. */
static int index_variables(Instance *in, char *msg, size_t msglen)
{
    size_t i, n = in->n_vars;
    unsigned maxvr[4] = {0, 0, 0, 0};
    int seen[4] = {0, 0, 0, 0};
    int t;
    for (i = 0; i < n; i++) {
        const epw_var *v = epw_model_var(in->model, i);
        if (!v || v->type < 0 || v->type > 3 || !v->name) {
            snprintf(msg, msglen, "the model's variable %lu is malformed", (unsigned long)i);
            return 0;
        }
        if (v->vr > VR_TABLE_MAX) {
            snprintf(msg, msglen, "the model's variable %s has value reference %u (at most %u)",
                     v->name, v->vr, VR_TABLE_MAX);
            return 0;
        }
        if (!seen[v->type] || v->vr > maxvr[v->type]) maxvr[v->type] = v->vr;
        seen[v->type] = 1;
    }
    for (t = 0; t < 4; t++) {
        in->n_by_vr[t] = seen[t] ? maxvr[t] + 1 : 0;
        in->by_vr[t] = (const epw_var **)calloc(in->n_by_vr[t] ? in->n_by_vr[t] : 1,
                                                sizeof(epw_var *));
        if (!in->by_vr[t]) {
            snprintf(msg, msglen, "out of memory");
            return 0;
        }
    }
    in->phys_var = (const epw_var **)calloc(in->n_phys ? in->n_phys : 1, sizeof(epw_var *));
    in->mount_var = (const epw_var **)calloc(in->n_mount ? in->n_mount : 1, sizeof(epw_var *));
    if (!in->phys_var || !in->mount_var) {
        snprintf(msg, msglen, "out of memory");
        return 0;
    }
    for (i = 0; i < n; i++) {
        const epw_var *v = epw_model_var(in->model, i);
        if (in->by_vr[v->type][v->vr]) {
            snprintf(msg, msglen, "the model's variables %s and %s share the %s value reference "
                     "%u", in->by_vr[v->type][v->vr]->name, v->name, type_name(v->type), v->vr);
            return 0;
        }
        in->by_vr[v->type][v->vr] = v;
        switch (v->kind) {
        case EPW_VAR_INPUT_PHYS:
            if (v->type != EPW_TYPE_REAL || v->index < 0 || (size_t)v->index >= in->n_phys ||
                in->phys_var[v->index]) {
                snprintf(msg, msglen, "the model's input %s has a bad index %d", v->name, v->index);
                return 0;
            }
            in->phys_var[v->index] = v;
            break;
        case EPW_VAR_INPUT_MOUNT:
            if (v->type != EPW_TYPE_REAL || v->index < 0 || (size_t)v->index >= in->n_mount ||
                in->mount_var[v->index]) {
                snprintf(msg, msglen, "the model's mount input %s has a bad index %d", v->name,
                         v->index);
                return 0;
            }
            in->mount_var[v->index] = v;
            break;
        case EPW_VAR_OUTPUT:
            if (v->type != EPW_TYPE_REAL || v->index < 0 ||
                (size_t)v->index >= epw_model_n_outputs(in->model)) {
                snprintf(msg, msglen, "the model's output %s has a bad row %d", v->name, v->index);
                return 0;
            }
            break;
        case EPW_VAR_FIXED:
        case EPW_VAR_CALCULATED:
            break;
        default:
            snprintf(msg, msglen, "the model's variable %s has an unknown kind %d", v->name,
                     v->kind);
            return 0;
        }
    }
    for (i = 0; i < in->n_phys; i++)
        if (!in->phys_var[i]) {
            snprintf(msg, msglen, "the model has no variable for physical input %lu",
                     (unsigned long)i);
            return 0;
        }
    for (i = 0; i < in->n_mount; i++) {
        if (!in->mount_var[i]) {
            snprintf(msg, msglen, "the model has no variable for mount parameter %lu",
                     (unsigned long)i);
            return 0;
        }
        in->p_start[i] = in->mount_var[i]->start;
    }
    return 1;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

/* fmi2Instantiate, and fmi3InstantiateCoSimulation with the FMI 3.0 fields of
 * opt set (the function's name, the standard, the argument names, a plain
 * resource path) */
static Instance *new_instance(const epw_instantiate_args *opt, fmi2String instanceName,
                              fmi2Type fmuType, fmi2String fmuGUID, fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean loggingOn)
{
    static const epw_resource need[] = {{MODEL_FILE, 0}};
    epw_instantiate_args args;
    char msg[MSG_LEN], path[EPW_ARGS_PATH_MAX], guid[40];
    const char *name = epw_log_name(instanceName);
    unsigned char *blob;
    size_t len = 0;
    Instance *in;
    const char *fn = EPW_A_FN(opt);
    const char *tok = opt->fn ? "instantiationToken" : "GUID";
    memset(&args, 0, sizeof args);
    args.fn = opt->fn;
    args.std = opt->std;
    args.loc_name = opt->loc_name;
    args.plain_path = opt->plain_path;
    args.name = instanceName;
    args.type = fmuType;
    args.location = fmuResourceLocation;
    args.functions = functions;
    args.need = need;
    args.n_need = sizeof need / sizeof need[0];
    switch (epw_check_instantiate(&args)) {
    case EPW_ARGS_OK: break;
    case EPW_ARGS_SILENT: return NULL;       /* not even a logger to say why */
    default:
        say_cb(functions, name, fmi2Error, "%s", args.msg);
        return NULL;
    }
    if (!epw_join(args.dir, MODEL_FILE, path, sizeof path)) {
        say_cb(functions, name, fmi2Error, "%s: %s is too long", fn,
               EPW_A_LOC(opt));
        return NULL;
    }
    blob = read_file(path, MODEL_MAX_BYTES, &len, msg, sizeof msg);
    if (!blob) {
        say_cb(functions, name, fmi2Error, "%s: %s", fn, msg);
        return NULL;
    }
    in = (Instance *)calloc(1, sizeof *in);
    if (!in) {
        free(blob);
        say_cb(functions, name, fmi2Error, "%s: out of memory", fn);
        return NULL;
    }
    in->magic = INSTANCE_MAGIC;
    in->cb = *functions;
    in->logging = loggingOn ? 1 : 0;
    in->cats = CAT_ALL_BITS;
    in->name = dup_str(name);
    msg[0] = 0;
    if (epw_model_parse(blob, len, &in->model, msg, sizeof msg) != EPW_OK || !in->model) {
        free(blob);
        say_cb(functions, name, fmi2Error, "%s: the model file %s is refused: %s",
               fn, path, msg[0] ? msg : "(no reason given)");
        in->model = NULL;
        free_instance(in);
        return NULL;
    }
    free(blob);
    if (!guid_of(epw_model_fingerprint(in->model), guid, sizeof guid)) {
        say_cb(functions, name, fmi2Error, "%s: the model file %s has no valid "
               "fingerprint", fn, path);
        free_instance(in);
        return NULL;
    }
    if (!fmuGUID || !guid_equal(fmuGUID, guid)) {
        say_cb(functions, name, fmi2Error, "%s: %s %s is not the %s %s of the "
               "model in %s (the modelDescription.xml and resources/ of different exports?)",
               fn, tok, fmuGUID ? fmuGUID : "(null)", tok, guid, path);
        free_instance(in);
        return NULL;
    }
    in->n_phys = epw_model_n_phys(in->model);
    in->n_mount = epw_model_n_mount(in->model);
    in->n_vars = epw_model_n_vars(in->model);
    in->u = (double *)calloc(in->n_phys ? in->n_phys : 1, sizeof(double));
    in->p = (double *)calloc(in->n_mount ? in->n_mount : 1, sizeof(double));
    in->p_start = (double *)calloc(in->n_mount ? in->n_mount : 1, sizeof(double));
    in->p_dirty = (unsigned char *)calloc(in->n_mount ? in->n_mount : 1, 1);
    if (!in->name || !in->u || !in->p || !in->p_start || !in->p_dirty) {
        say_cb(functions, name, fmi2Error, "%s: out of memory", fn);
        free_instance(in);
        return NULL;
    }
    if (!index_variables(in, msg, sizeof msg)) {
        say_cb(functions, name, fmi2Error, "%s: the model file %s is refused: %s",
               fn, path, msg);
        free_instance(in);
        return NULL;
    }
    load_units(in, args.dir);
    in->core = epw_core_new(in->model, 0.0);
    if (!in->core) {
        say_cb(functions, name, fmi2Error, "%s: out of memory for the model's "
               "stepper", fn);
        free_instance(in);
        return NULL;
    }
    to_start(in);
    say(in, fmi2OK, "%s: %s (%lu states, %lu physical inputs, %lu mount inputs, "
        "%lu outputs)", fn, epw_model_description(in->model),
        (unsigned long)epw_model_n_states(in->model), (unsigned long)in->n_phys,
        (unsigned long)in->n_mount, (unsigned long)epw_model_n_outputs(in->model));
    return in;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    epw_instantiate_args opt;        /* only the FMI 3.0 fields, all zero: FMI 2.0 */
    (void)visible;
    memset(&opt, 0, sizeof opt);
    return (fmi2Component)new_instance(&opt, instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                       functions, loggingOn);
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *in = as_instance(c);
    if (in) free_instance(in);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    size_t k;
    unsigned cats = 0;
    int j;
    BEGIN(EPW_NAME("fmi2SetDebugLogging", "fmi3SetDebugLogging"));
    NEED(nCategories == 0 || categories, "%s: categories is NULL", FN);
    for (k = 0; k < nCategories; k++) {
        for (j = 0; j < N_CATEGORIES; j++)
            if (categories[k] && strcmp(categories[k], CATEGORIES[j]) == 0) break;
        NEED(j < N_CATEGORIES, "%s: unknown log category \"%s\" (this FMU's: logStatusWarning, "
             "logStatusDiscard, logStatusError, logStatusFatal, logAll); nothing changed", FN,
             categories[k] ? categories[k] : "(null)");
        cats |= 1u << j;
    }
    in->logging = loggingOn ? 1 : 0;
    in->cats = nCategories ? cats : CAT_ALL_BITS;
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* the phases                                                                */
/* ------------------------------------------------------------------------ */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    char a[40], b[40];
    BEGIN(EPW_NAME("fmi2SetupExperiment", "fmi3EnterInitializationMode"));
    (void)toleranceDefined; (void)tolerance;     /* the stepping is exact: no tolerance */
    NEED(in->phase == PH_INSTANTIATED, "%s: not allowed now (the instance is %s; "
         EPW_NAME("FMI 2.0", "FMI 3.0") " allows it only after instantiation or reset)", FN,
         phase_name(in->phase));
    fmt_num(a, sizeof a, startTime);
    NEED(isfinite(startTime), "%s: startTime = %s s is not allowed (allowed: finite)", FN, a);
    fmt_num(b, sizeof b, stopTime);
    NEED(!stopTimeDefined || (isfinite(stopTime) && stopTime >= startTime), "%s: stopTime = %s s "
         "is not allowed (allowed: finite, >= startTime = %s s)", FN, b, a);
    in->t0 = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN(EPW_NAME("fmi2EnterInitializationMode", "fmi3EnterInitializationMode"));
    NEED(in->phase == PH_INSTANTIATED, "%s: not allowed now (the instance is %s)", FN,
         phase_name(in->phase));
    in->phase = PH_INITIALIZATION;
    return fmi2OK;
}

/* mount inputs that are not finite or out of range, as text; 0 if none */
static int bad_mount(Instance *in, char *buf, size_t len, int only_dirty)
{
    size_t k;
    int nbad = 0;
    char val[40], rng[96];
    buf[0] = 0;
    for (k = 0; k < in->n_mount; k++) {
        const epw_var *v = in->mount_var[k];
        double x = in->p[k];
        if (only_dirty && !in->p_dirty[k]) continue;
        if (x >= v->lo && x <= v->hi && isfinite(x)) continue;
        fmt_num(val, sizeof val, x);
        range_text(rng, sizeof rng, v, unit_of(in, v));
        appendf(buf, len, "%s%s = %s (allowed: %s)", nbad ? ", " : "", v->name, val, rng);
        nbad++;
    }
    return nbad;
}

/* the export's value of the fixed parameter `name` (1), or 0 when the FMU has none */
static int fixed_value(const Instance *in, const char *name, double *out)
{
    size_t i;
    for (i = 0; i < in->n_vars; i++) {
        const epw_var *v = epw_model_var(in->model, i);
        if (v->kind == EPW_VAR_FIXED && strcmp(v->name, name) == 0) {
            *out = v->start;
            return 1;
        }
    }
    return 0;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    char bad[MSG_LEN];
    size_t k;
    int differs = 0;
    fmi2Status st = fmi2OK;
    BEGIN(EPW_NAME("fmi2ExitInitializationMode", "fmi3ExitInitializationMode"));
    NEED(in->phase == PH_INITIALIZATION, "%s: not allowed now (the instance is %s; call "
         EPW_NAME("fmi2EnterInitializationMode", "fmi3EnterInitializationMode") " first)", FN,
         phase_name(in->phase));
    epw_core_reset(in->core, in->t0);
    if (bad_mount(in, bad, sizeof bad, 0)) {
        /* as the Python FMU: the model cannot be set up with these mount inputs */
        in->why[0] = 0;
        appendf(in->why, sizeof in->why, "mount input %s is out of range", bad);
        in->phase = PH_ERROR;
        say(in, fmi2Error, "%s: %s", FN, in->why);
        return fmi2Error;
    }
    for (k = 0; k < in->n_mount; k++) {
        if (in->p[k] != in->p_start[k]) differs = 1;
        in->p_dirty[k] = 0;
    }
    in->any_dirty = 0;
    /* the matrices are exact at the export mount; another mount enters
       through the core's mount correction (re-discretised as it says) */
    if (differs) epw_core_set_mount(in->core, in->p);
    else if (epw_core_prepare(in->core, DEFAULT_STEP, in->msg, sizeof in->msg) != EPW_OK) {
        /* not fatal: the first step tries again (and says so if it fails) */
        say(in, fmi2Warning, "%s: %s", FN, in->msg);
        st = fmi2Warning;
    }
    in->time_warned = 0;
    in->slow_said = 0;
    in->modal_at_start = epw_core_modal(in->core);
    in->phase = PH_STEPPING;
    if (!differs) {
        /* the export's modes say whether the configuration is stable at V */
        char list[MSG_LEN];
        size_t i;
        int nun = 0;
        list[0] = 0;
        for (i = 0; i < in->n_vars; i++) {
            const epw_var *v = epw_model_var(in->model, i);
            size_t nl = strlen(v->name);
            if (v->kind == EPW_VAR_CALCULATED && nl > 5 && strcmp(v->name + nl - 5, ".zeta") == 0
                && v->start < 0.0) {
                char z[40];
                fmt_num(z, sizeof z, v->start);
                appendf(list, sizeof list, "%s%.*s (zeta = %s)", nun ? ", " : "", (int)(nl - 5),
                        v->name, z);
                nun++;
            }
        }
        if (nun) {
            say(in, fmi2Warning, "%s: unstable at the export's airspeed (flutter or divergence): "
                "%s; the response grows without bound", FN, list);
            st = fmi2Warning;
        }
    }
    {
        /* once per initialisation: a Mach number where Prandtl-Glauert is an estimate */
        double V, a, ground = 0.0;
        if (fixed_value(in, "V", &V) && fixed_value(in, "a_inf", &a) && a > 0.0
            && !(fixed_value(in, "on_ground", &ground) && ground != 0.0) && V / a > MACH_WARN) {
            char vs[40], as[40], ms[40], lim[40];
            fmt_num(vs, sizeof vs, V);
            fmt_num(as, sizeof as, a);
            fmt_num(ms, sizeof ms, V / a);
            fmt_num(lim, sizeof lim, MACH_WARN);
            say(in, fmi2Warning, "%s: Mach number M = V / a_inf = %s / %s = %s is above %s: the "
                "lift slopes' Prandtl-Glauert correction is a linear-theory estimate there "
                "(transonic effects not modelled)", FN, vs, as, ms, lim);
            st = fmi2Warning;
        }
    }
    return st;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN(EPW_NAME("fmi2Terminate", "fmi3Terminate"));
    NEED(in->phase == PH_STEPPING || in->phase == PH_ERROR, "%s: not allowed now (the instance "
         "is %s)", FN, phase_name(in->phase));
    in->phase = PH_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(EPW_NAME("fmi2Reset", "fmi3Reset"));
    to_start(in);
    epw_core_reset(in->core, 0.0);
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* get and set                                                               */
/* ------------------------------------------------------------------------ */

/* Check every value reference of a get/set call before anything happens
 * (all or nothing, as the Python FMU); 0 and a logged error if one is bad. */
static int check_vrs(Instance *in, const char *fn, const fmi2ValueReference vr[], size_t nvr,
                     int type)
{
    size_t k;
    int nbad = 0, other;
    for (k = 0; k < nvr; k++) {
        const epw_var *v = find_var(in, type, vr[k]);
        if (v) continue;
        if (nbad == 0) snprintf(in->msg, sizeof in->msg, "%s: ", fn);
        if (nbad < 10) {
            const epw_var *w = find_any(in, vr[k], &other);
            if (w)
                appendf(in->msg, sizeof in->msg, "%svalue reference %u (%s) is %s, not %s",
                        nbad ? "; " : "", vr[k], w->name, type_name(other), type_name(type));
            else
                appendf(in->msg, sizeof in->msg, "%svalue reference %u is not a %s variable of "
                        "this FMU", nbad ? "; " : "", vr[k], type_name(type));
        }
        nbad++;
    }
    if (nbad) {
        if (nbad > 10) appendf(in->msg, sizeof in->msg, " (and %d more)", nbad - 10);
        say(in, fmi2Error, "%s", in->msg);
    }
    return nbad == 0;
}

static void flush_outputs(Instance *in, size_t nrow, fmi2Real value[])
{
    size_t i;
    epw_core_outputs(in->core, in->u, in->rows, nrow, in->ybuf);
    for (i = 0; i < nrow; i++) value[in->pos[i]] = in->ybuf[i];
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    size_t k, nrow = 0;
    int any_out = 0;
    BEGIN(EPW_NAME("fmi2GetReal", "fmi3GetFloat64"));
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "%s: vr or value is NULL", FN);
    if (!check_vrs(in, FN, vr, nvr, EPW_TYPE_REAL)) {
        for (k = 0; k < nvr; k++) value[k] = NAN;
        return fmi2Error;
    }
    for (k = 0; k < nvr; k++) {
        const epw_var *v = find_var(in, EPW_TYPE_REAL, vr[k]);
        switch (v->kind) {
        case EPW_VAR_OUTPUT:
            in->rows[nrow] = v->index;
            in->pos[nrow] = k;
            any_out = 1;
            if (++nrow == OUT_CHUNK) {
                flush_outputs(in, nrow, value);
                nrow = 0;
            }
            break;
        case EPW_VAR_INPUT_PHYS: value[k] = in->u[v->index]; break;
        case EPW_VAR_INPUT_MOUNT: value[k] = in->p[v->index]; break;
        default: value[k] = v->start; break;
        }
    }
    if (nrow) flush_outputs(in, nrow, value);
    if (any_out) {
        /* outputs are C x + D u with the inputs as set; say so when an input
           is not a number (the outputs are then not numbers either) */
        for (k = 0; k < in->n_phys; k++)
            if (!isfinite(in->u[k])) {
                char val[40];
                fmt_num(val, sizeof val, in->u[k]);
                say(in, fmi2Warning, "%s: the outputs are computed with the input %s = %s",
                    FN, in->phys_var[k]->name, val);
                return fmi2Warning;
            }
        /* a finite state can still give an output past what a double holds
           (C x overflows): never an infinite output behind fmi2OK */
        for (k = 0; k < nvr; k++)
            if (!isfinite(value[k])) {
                const epw_var *v = find_var(in, EPW_TYPE_REAL, vr[k]);
                char val[40];
                if (v->kind != EPW_VAR_OUTPUT) continue;
                fmt_num(val, sizeof val, value[k]);
                say(in, fmi2Warning, "%s: the output %s = %s is not finite (the state has grown "
                    "too large: the response grows without bound)", FN, v->name, val);
                return fmi2Warning;
            }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    size_t k;
    BEGIN(EPW_NAME("fmi2GetInteger", "fmi3GetInt32"));
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "%s: vr or value is NULL", FN);
    if (!check_vrs(in, FN, vr, nvr, EPW_TYPE_INTEGER)) {
        for (k = 0; k < nvr; k++) value[k] = 0;
        return fmi2Error;
    }
    for (k = 0; k < nvr; k++) value[k] = (fmi2Integer)find_var(in, EPW_TYPE_INTEGER, vr[k])->start;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    size_t k;
    BEGIN(EPW_NAME("fmi2GetBoolean", "fmi3GetBoolean"));
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "%s: vr or value is NULL", FN);
    if (!check_vrs(in, FN, vr, nvr, EPW_TYPE_BOOLEAN)) {
        for (k = 0; k < nvr; k++) value[k] = fmi2False;
        return fmi2Error;
    }
    for (k = 0; k < nvr; k++)
        value[k] = find_var(in, EPW_TYPE_BOOLEAN, vr[k])->start != 0.0 ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    size_t k;
    BEGIN(EPW_NAME("fmi2GetString", "fmi3GetString"));
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "%s: vr or value is NULL", FN);
    if (!check_vrs(in, FN, vr, nvr, EPW_TYPE_STRING)) {
        for (k = 0; k < nvr; k++) value[k] = "";
        return fmi2Error;
    }
    for (k = 0; k < nvr; k++) {
        const epw_var *v = find_var(in, EPW_TYPE_STRING, vr[k]);
        value[k] = v->sstart ? v->sstart : "";
    }
    return fmi2OK;
}

/* The export option that sets parameter `name` ("outer.l_x1" -> "--outer-l-x1"). */
static void option_of(const char *name, char *buf, size_t len)
{
    size_t n = 0;
    if (len < 3) return;
    buf[n++] = '-';
    buf[n++] = '-';
    for (; *name && n + 1 < len; name++) buf[n++] = (*name == '.' || *name == '_') ? '-' : *name;
    buf[n] = 0;
}

/* Why setting variable v to a new value is refused now (NULL: it is not).
 * `same` says whether the value equals the export's. */
static const char *refuse_set(Instance *in, const epw_var *v, int same, const char *valtext)
{
    char opt[128], startv[64];
    switch (v->kind) {
    case EPW_VAR_OUTPUT:
        snprintf(in->msg, sizeof in->msg, "%s is an output: it cannot be set", v->name);
        return in->msg;
    case EPW_VAR_CALCULATED:
        snprintf(in->msg, sizeof in->msg, "%s is a calculated parameter (computed at export): "
                 "it cannot be set", v->name);
        return in->msg;
    case EPW_VAR_FIXED:
        if (in->phase != PH_INSTANTIATED && in->phase != PH_INITIALIZATION) {
            snprintf(in->msg, sizeof in->msg, "%s is a fixed parameter: it cannot be set after "
                     "initialisation (" EPW_NAME("FMI 2.0", "FMI 3.0") ": variability fixed)",
                     v->name);
            return in->msg;
        }
        if (same) return NULL;
        option_of(v->name, opt, sizeof opt);
        if (v->type == EPW_TYPE_STRING)
            snprintf(startv, sizeof startv, "\"%.40s%s\"", v->sstart ? v->sstart : "",
                     v->sstart && strlen(v->sstart) > 40 ? "..." : "");
        else if (v->type == EPW_TYPE_BOOLEAN)
            snprintf(startv, sizeof startv, "%s", v->start != 0.0 ? "true" : "false");
        else {
            const char *u = unit_of(in, v);
            fmt_num(startv, sizeof startv, v->start);
            if (u[0] && strcmp(u, "1") != 0) appendf(startv, sizeof startv, " %s", u);
        }
        if (v->type == EPW_TYPE_BOOLEAN)
            snprintf(in->msg, sizeof in->msg, "%s = %s is not allowed: this native FMU's %s is "
                     "fixed at export (%s); export another with `python build_fmu.py --native` "
                     "%s the option %s (or use the Python FMU, EnginePylonWing.fmu, where it is a "
                     "parameter)", v->name, valtext, v->name, startv,
                     v->start != 0.0 ? "without" : "with", opt);
        else
            snprintf(in->msg, sizeof in->msg, "%s = %s is not allowed: this native FMU's %s is "
                     "fixed at export (%s); export another with `python build_fmu.py --native %s "
                     "VALUE` (or use the Python FMU, EnginePylonWing.fmu, where it is a parameter)",
                     v->name, valtext, v->name, startv, opt);
        return in->msg;
    default:                         /* inputs */
        if (in->phase == PH_TERMINATED || in->phase == PH_ERROR) {
            snprintf(in->msg, sizeof in->msg, "input %s cannot be set now (the instance is %s)",
                     v->name, phase_name(in->phase));
            return in->msg;
        }
        return NULL;
    }
}

/* one failed set: the message, nothing set */
static fmi2Status set_refused(Instance *in, const char *fn, const char *why)
{
    say(in, fmi2Error, "%s: %s; nothing was set", fn, why);
    return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    size_t k;
    char val[40];
    BEGIN(EPW_NAME("fmi2SetReal", "fmi3SetFloat64"));
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "%s: vr or value is NULL", FN);
    if (!check_vrs(in, FN, vr, nvr, EPW_TYPE_REAL)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const epw_var *v = find_var(in, EPW_TYPE_REAL, vr[k]);
        const char *why;
        if (v->kind == EPW_VAR_INPUT_PHYS || v->kind == EPW_VAR_INPUT_MOUNT) {
            /* the fast path: inputs are checked when the step uses them */
            if (in->phase != PH_TERMINATED && in->phase != PH_ERROR) continue;
        }
        fmt_num(val, sizeof val, value[k]);
        why = refuse_set(in, v, value[k] == v->start, val);
        if (why) return set_refused(in, FN, why);
    }
    for (k = 0; k < nvr; k++) {
        const epw_var *v = find_var(in, EPW_TYPE_REAL, vr[k]);
        if (v->kind == EPW_VAR_INPUT_PHYS) {
            in->u[v->index] = value[k];
        } else if (v->kind == EPW_VAR_INPUT_MOUNT) {
            in->p[v->index] = value[k];
            in->p_dirty[v->index] = 1;
            in->any_dirty = 1;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    size_t k;
    char val[40];
    BEGIN(EPW_NAME("fmi2SetInteger", "fmi3SetInt32"));
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "%s: vr or value is NULL", FN);
    if (!check_vrs(in, FN, vr, nvr, EPW_TYPE_INTEGER)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const epw_var *v = find_var(in, EPW_TYPE_INTEGER, vr[k]);
        const char *why;
        snprintf(val, sizeof val, "%d", (int)value[k]);
        why = refuse_set(in, v, (double)value[k] == v->start, val);
        if (why) return set_refused(in, FN, why);
    }
    return fmi2OK;                   /* only fixed parameters, at their export values */
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    size_t k;
    BEGIN(EPW_NAME("fmi2SetBoolean", "fmi3SetBoolean"));
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "%s: vr or value is NULL", FN);
    if (!check_vrs(in, FN, vr, nvr, EPW_TYPE_BOOLEAN)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const epw_var *v = find_var(in, EPW_TYPE_BOOLEAN, vr[k]);
        const char *why = refuse_set(in, v, (value[k] != fmi2False) == (v->start != 0.0),
                                     value[k] ? "true" : "false");
        if (why) return set_refused(in, FN, why);
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    size_t k;
    char val[80];
    BEGIN(EPW_NAME("fmi2SetString", "fmi3SetString"));
    if (nvr == 0) return fmi2OK;
    NEED(vr && value, "%s: vr or value is NULL", FN);
    if (!check_vrs(in, FN, vr, nvr, EPW_TYPE_STRING)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const epw_var *v = find_var(in, EPW_TYPE_STRING, vr[k]);
        const char *why;
        NEED(value[k], "%s: the value for %s is NULL; nothing was set", FN, v->name);
        snprintf(val, sizeof val, "\"%.40s%s\"", value[k], strlen(value[k]) > 40 ? "..." : "");
        why = refuse_set(in, v, strcmp(value[k], v->sstart ? v->sstart : "") == 0, val);
        if (why) return set_refused(in, FN, why);
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------------ */
/* stepping                                                                  */
/* ------------------------------------------------------------------------ */

/*
 * Say once per cause (EPW_WORK_* of the core) that a step discretised the
 * model anew, what it cost and what is kept (issue 19, item 5: a real-time
 * host misses its deadline there and should know why).  An information
 * message (status fmi2OK, category logAll): the step's result is right, and
 * the step returns fmi2OK.
 */
static void say_slow(Instance *in, int work, double secs, double t, double h)
{
    char tt[40], hh[40], cost[200], kept[200];
    int why = (work & EPW_WORK_MOUNT) ? EPW_WORK_MOUNT : EPW_WORK_STEP_SIZE;
    if (in->slow_said & why) return;
    in->slow_said |= why;
    fmt_num(tt, sizeof tt, t);
    fmt_num(hh, sizeof hh, h);
    snprintf(cost, sizeof cost, "a matrix exponential of the %lu-state model, O(n^3), against a "
             "product with cached matrices in a plain step",
             (unsigned long)epw_model_n_states(in->model));
    snprintf(kept, sizeof kept, "the last %d discretisations (step size and mount pairs) are "
             "kept and a step at one of them costs a plain step again", EPW_CACHE_ENTRIES);
    if (why == EPW_WORK_STEP_SIZE)
        say(in, fmi2OK, EPW_NAME("fmi2DoStep", "fmi3DoStep")
            " at t = %s s spent %.1f ms of processor time "
            "discretising: the step size h = %s s is new for the current mount, so the step "
            "discretised the model for it (%s); %s; a host with a deadline per step should use "
            "few distinct step sizes or allow for this (said once)", tt, secs * 1e3, hh, cost,
            kept);
    else
        say(in, fmi2OK, EPW_NAME("fmi2DoStep", "fmi3DoStep")
            " at t = %s s spent %.1f ms of processor time "
            "discretising: the mount inputs changed, so the step discretised the model anew, "
            "exactly at the new mount (a value more than 25%% from the reference, or a change "
            "held 32 steps) or, for a smaller change, the hold integrals of the mount correction "
            "at this step size (%s); %s; a host with a deadline per step should allow for this "
            "after a mount change (said once)", tt, secs * 1e3, cost, kept);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    char tt[40], hh[40], val[40], rng[96];
    double t, h = communicationStepSize;
    size_t k;
    int nbad = 0, rc, first;
    fmi2Status st = fmi2OK;
    BEGIN(EPW_NAME("fmi2DoStep", "fmi3DoStep"));
    (void)noSetFMUStatePriorToCurrentPoint;
    if (in->phase != PH_STEPPING) {
        say(in, fmi2Error, "%s: the instance cannot step (%s)", FN,
            in->phase == PH_ERROR && in->why[0] ? in->why : phase_name(in->phase));
        return fmi2Error;
    }
    /* the times as text only for a message: formatting costs more than a step */
#define TIMES_TEXT() (fmt_num(hh, sizeof hh, h), fmt_num(tt, sizeof tt, currentCommunicationPoint))
    if (!(h > 0.0 && isfinite(h))) {
        TIMES_TEXT();
        say(in, fmi2Error, "%s: communicationStepSize = %s s is not allowed (allowed: finite, "
            "> 0 s)", FN, hh);
        return fmi2Error;
    }
    if (!isfinite(currentCommunicationPoint)) {
        TIMES_TEXT();
        say(in, fmi2Error, "%s: currentCommunicationPoint = %s s is not allowed (allowed: "
            "finite)", FN, tt);
        return fmi2Error;
    }
    for (k = 0; k < in->n_phys; k++) {
        const epw_var *v = in->phys_var[k];
        double x = in->u[k];
        if (x >= v->lo && x <= v->hi && isfinite(x)) continue;
        if (nbad == 0) {
            TIMES_TEXT();
            snprintf(in->msg, sizeof in->msg, "step discarded at t = %s s: input ", tt);
        }
        fmt_num(val, sizeof val, x);
        range_text(rng, sizeof rng, v, unit_of(in, v));
        appendf(in->msg, sizeof in->msg, "%s%s = %s (allowed: %s)", nbad ? ", " : "", v->name,
                val, rng);
        nbad++;
    }
    if (nbad) {
        say(in, fmi2Discard, "%s %s out of range", in->msg, nbad > 1 ? "are" : "is");
        return fmi2Discard;
    }
    if (in->any_dirty) {
        char bad[MSG_LEN];
        if (bad_mount(in, bad, sizeof bad, 1)) {
            TIMES_TEXT();
            say(in, fmi2Discard, "step discarded at t = %s s: mount input %s is out of range",
                tt, bad);
            return fmi2Discard;
        }
        epw_core_set_mount(in->core, in->p);
        for (k = 0; k < in->n_mount; k++) in->p_dirty[k] = 0;
        in->any_dirty = 0;
    }
    t = epw_core_time(in->core);
    if (!in->time_warned && fabs(currentCommunicationPoint - t) > 1e-9 * (fabs(t) > 1 ? fabs(t) : 1)) {
        char ct[40];
        TIMES_TEXT();
        in->time_warned = 1;
        fmt_num(ct, sizeof ct, t);
        say(in, fmi2Warning, "%s: currentCommunicationPoint %s s is not the end of the previous "
            "step (%s s); stepping on from the FMU's own time (said once)", FN, tt, ct);
        st = fmi2Warning;
    }
    in->msg[0] = 0;
    first = epw_core_n_steps(in->core) == 0;
    rc = epw_core_step(in->core, in->u, h, in->msg, sizeof in->msg);
    if (rc == EPW_OK) {
        double secs;
        int work = epw_core_last_work(in->core, &secs);
        /* a step that discretised the model anew: said once per cause (the first
           step starts the run and says nothing) */
        if (work && !first) say_slow(in, work, secs, currentCommunicationPoint, h);
        if (in->modal_at_start && !epw_core_modal(in->core)) {
            /* the step's cost changes: a host with a deadline per step should know */
            in->modal_at_start = 0;          /* said once */
            TIMES_TEXT();
            say(in, fmi2OK, "%s at t = %s s: the model now steps in its dense form, no longer "
                "in the modal form of the export mount (the mount inputs moved so far from "
                "the export's, or held a change so long, that the model was discretised anew "
                "at the new mount; or a state saved in the dense form was set; or the form "
                "missed its accuracy check at the step size h = %s s); "
                "the results stay exact to round-off, a plain step costs about 1.3 to 1.4 "
                "times what it did, and a reset returns to the modal form (said once)", FN, tt, hh);
        }
        return st;
    }
    TIMES_TEXT();
#undef TIMES_TEXT
    switch (rc) {
    case EPW_WARNING:
        say(in, fmi2Warning, "%s at t = %s s: %s", FN, tt, in->msg);
        return fmi2Warning;
    case EPW_DISCARD:
        say(in, fmi2Discard, "step discarded at t = %s s: %s; the configuration is unstable at "
            "this airspeed (flutter or divergence)", tt, in->msg[0] ? in->msg : "the state "
            "would not be finite");
        return fmi2Discard;
    default:
        say(in, fmi2Error, "%s: the step failed at t = %s s (h = %s s): %s", FN, tt, hh,
            in->msg[0] ? in->msg : "(no reason given)");
        return fmi2Error;
    }
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(EPW_NAME("fmi2CancelStep", "fmi3CancelStep"));
    say(in, fmi2Error, "%s: not provided (fmi2DoStep never returns fmi2Pending)", FN);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    BEGIN(EPW_NAME("fmi2GetStatus", "fmi3GetStatus"));
    (void)s; (void)value;
    say(in, fmi2Discard, "%s: not provided (fmi2DoStep never returns fmi2Pending)", FN);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN(EPW_NAME("fmi2GetRealStatus", "fmi3GetRealStatus"));
    NEED(value, "%s: value is NULL", FN);
    if (s == fmi2LastSuccessfulTime) {
        *value = epw_core_time(in->core);
        return fmi2OK;
    }
    say(in, fmi2Discard, "%s: status kind %d is not provided (fmi2LastSuccessfulTime is)", FN,
        (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN(EPW_NAME("fmi2GetIntegerStatus", "fmi3GetIntegerStatus"));
    (void)s; (void)value;
    say(in, fmi2Discard, "%s: no integer status", FN);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN(EPW_NAME("fmi2GetBooleanStatus", "fmi3GetBooleanStatus"));
    NEED(value, "%s: value is NULL", FN);
    if (s == fmi2Terminated) {
        *value = fmi2False;          /* the FMU never asks to end the simulation */
        return fmi2OK;
    }
    say(in, fmi2Discard, "%s: status kind %d is not provided (fmi2Terminated is)", FN, (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN(EPW_NAME("fmi2GetStringStatus", "fmi3GetStringStatus"));
    (void)s; (void)value;
    say(in, fmi2Discard, "%s: no string status", FN);
    return fmi2Discard;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    BEGIN(EPW_NAME("fmi2GetDirectionalDerivative", "fmi3GetDirectionalDerivative"));
    (void)vUnknown; (void)nUnknown; (void)vKnown; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    say(in, fmi2Error, "%s: not provided (providesDirectionalDerivative is false)", FN);
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    BEGIN(EPW_NAME("fmi2SetRealInputDerivatives", "fmi3SetRealInputDerivatives"));
    (void)vr; (void)nvr; (void)order; (void)value;
    say(in, fmi2Error, "%s: not provided (canInterpolateInputs is false)", FN);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    BEGIN(EPW_NAME("fmi2GetRealOutputDerivatives", "fmi3GetRealOutputDerivatives"));
    (void)vr; (void)nvr; (void)order; (void)value;
    say(in, fmi2Error, "%s: not provided (maxOutputDerivativeOrder is 0)", FN);
    return fmi2Error;
}

/* ------------------------------------------------------------------------ */
/* FMU state                                                                 */
/*                                                                           */
/* Layout (little-endian), version 1:                                        */
/*   0   8  magic "EPWN2ST\0"                                                */
/*   8   4  version                                                          */
/*   12  4  phase (1..5)                                                     */
/*   16  4  flags (bit 0: the time warning was given)                        */
/*   20  4  n_phys                                                           */
/*   24  4  n_mount                                                          */
/*   28  4  reserved (0)                                                     */
/*   32  64 the model's fingerprint (hex SHA-256, NUL padded)                */
/*   96  8  t0 [s]                                                           */
/*   104    n_phys f64: the physical inputs as set                           */
/*          n_mount f64: the mount inputs as set                             */
/*          n_mount u8: set since the last step (1) or not (0)               */
/*          u64 length L of the core's state, then its L bytes               */
/*          u32 CRC-32 of everything before                                  */
/* Input values may be NaN (an input value as the host set it); everything   */
/* else is checked before anything changes.                                  */
/* ------------------------------------------------------------------------ */

static size_t state_fixed_size(const Instance *in)
{
    return STATE_HEAD + 8 * in->n_phys + 9 * in->n_mount + 8;
}

static Snap *find_snap(const Instance *in, fmi2FMUstate s)
{
    Snap *p;
    for (p = in->snaps; p; p = p->next)
        if ((void *)p == s) return p;
    return NULL;
}

/* this instance's state into snap s (its buffer grown as needed) */
static int save_into(Instance *in, Snap *s)
{
    size_t core_len = epw_core_state_size(in->core);
    size_t need = state_fixed_size(in) + core_len + 4, off, k;
    const char *fp = epw_model_fingerprint(in->model);
    unsigned char *b;
    if (need > s->cap) {
        unsigned char *nb = (unsigned char *)realloc(s->bytes, need);
        if (!nb) return 0;
        s->bytes = nb;
        s->cap = need;
    }
    b = s->bytes;
    memset(b, 0, STATE_HEAD);
    memcpy(b, STATE_MAGIC, 8);
    put_u32(b + 8, STATE_VERSION);
    put_u32(b + 12, (unsigned long)in->phase);
    put_u32(b + 16, in->time_warned ? 1ul : 0ul);
    put_u32(b + 20, (unsigned long)in->n_phys);
    put_u32(b + 24, (unsigned long)in->n_mount);
    put_u32(b + 28, 0);
    memcpy(b + 32, fp, strlen(fp) < STATE_FP_LEN ? strlen(fp) : STATE_FP_LEN);
    put_f64(b + 96, in->t0);
    off = STATE_HEAD;
    for (k = 0; k < in->n_phys; k++, off += 8) put_f64(b + off, in->u[k]);
    for (k = 0; k < in->n_mount; k++, off += 8) put_f64(b + off, in->p[k]);
    for (k = 0; k < in->n_mount; k++) b[off++] = in->p_dirty[k] ? 1 : 0;
    put_u64(b + off, (unsigned long long)core_len);
    off += 8;
    if (epw_core_state_save(in->core, b + off, core_len) != EPW_OK) return 0;
    off += core_len;
    put_u32(b + off, crc32_of(b, off));
    s->size = off + 4;
    return 1;
}

/* Check this layer's part of state bytes; on success *core_off / *core_len
 * locate the core's part.  0 and a message in in->msg otherwise. */
static int check_layout(Instance *in, const unsigned char *b, size_t n, size_t *core_off,
                        size_t *core_len)
{
    size_t fixed = state_fixed_size(in), off, k;
    unsigned long long clen;
    unsigned long phase, flags;
    const char *fp = epw_model_fingerprint(in->model);
    char fpbuf[STATE_FP_LEN + 1];
    if (n < fixed + 4) {
        snprintf(in->msg, sizeof in->msg, "%lu bytes is too short for a state of this FMU "
                 "(at least %lu)", (unsigned long)n, (unsigned long)(fixed + 4));
        return 0;
    }
    if (memcmp(b, STATE_MAGIC, 8) != 0) {
        snprintf(in->msg, sizeof in->msg, "not a state of the native EnginePylonWing FMU "
                 "(wrong magic bytes)");
        return 0;
    }
    if (get_u32(b + 8) != STATE_VERSION) {
        snprintf(in->msg, sizeof in->msg, "state layout version %lu (this FMU reads version %u)",
                 get_u32(b + 8), STATE_VERSION);
        return 0;
    }
    if (crc32_of(b, n - 4) != get_u32(b + n - 4)) {
        snprintf(in->msg, sizeof in->msg, "checksum mismatch: the state bytes are corrupted or "
                 "truncated");
        return 0;
    }
    memset(fpbuf, 0, sizeof fpbuf);
    memcpy(fpbuf, b + 32, STATE_FP_LEN);
    if (strncmp(fpbuf, fp, STATE_FP_LEN) != 0) {
        snprintf(in->msg, sizeof in->msg, "the state was saved by another model (fingerprint "
                 "%.16s..., this FMU's %.16s...)", fpbuf, fp);
        return 0;
    }
    phase = get_u32(b + 12);
    flags = get_u32(b + 16);
    if (phase < PH_INSTANTIATED || phase > PH_ERROR || flags > 1 || get_u32(b + 28) != 0) {
        snprintf(in->msg, sizeof in->msg, "the state's phase %lu or flags %lu are not valid",
                 phase, flags);
        return 0;
    }
    if (get_u32(b + 20) != in->n_phys || get_u32(b + 24) != in->n_mount) {
        snprintf(in->msg, sizeof in->msg, "the state has %lu physical and %lu mount inputs, "
                 "this FMU %lu and %lu", get_u32(b + 20), get_u32(b + 24),
                 (unsigned long)in->n_phys, (unsigned long)in->n_mount);
        return 0;
    }
    if (!isfinite(get_f64(b + 96))) {
        snprintf(in->msg, sizeof in->msg, "the state's start time is not finite");
        return 0;
    }
    off = STATE_HEAD + 8 * (in->n_phys + in->n_mount);
    for (k = 0; k < in->n_mount; k++)
        if (b[off + k] > 1) {
            snprintf(in->msg, sizeof in->msg, "the state's mount flags are not valid");
            return 0;
        }
    off += in->n_mount;
    clen = get_u64(b + off);
    off += 8;
    if (clen != (unsigned long long)(n - 4 - off)) {
        snprintf(in->msg, sizeof in->msg, "the state's core part says %llu bytes, there are %lu",
                 clen, (unsigned long)(n - 4 - off));
        return 0;
    }
    *core_off = off;
    *core_len = (size_t)clen;
    return 1;
}

/* this layer's part of checked bytes into the instance (after the core took its part) */
static void commit_layout(Instance *in, const unsigned char *b)
{
    size_t off = STATE_HEAD, k;
    in->phase = (int)get_u32(b + 12);
    in->time_warned = (int)(get_u32(b + 16) & 1);
    in->t0 = get_f64(b + 96);
    in->why[0] = 0;
    if (in->phase == PH_ERROR)
        snprintf(in->why, sizeof in->why, "it was in the error state when its state was saved");
    for (k = 0; k < in->n_phys; k++, off += 8) in->u[k] = get_f64(b + off);
    for (k = 0; k < in->n_mount; k++, off += 8) in->p[k] = get_f64(b + off);
    in->any_dirty = 0;
    for (k = 0; k < in->n_mount; k++) {
        in->p_dirty[k] = b[off++];
        if (in->p_dirty[k]) in->any_dirty = 1;
    }
}

static Snap *new_snap(Instance *in)
{
    Snap *s = (Snap *)calloc(1, sizeof *s);
    if (!s) return NULL;
    s->magic = SNAP_MAGIC;
    s->next = in->snaps;
    in->snaps = s;
    return s;
}

static void drop_snap(Instance *in, Snap *s)
{
    Snap **p;
    for (p = &in->snaps; *p; p = &(*p)->next)
        if (*p == s) {
            *p = s->next;
            break;
        }
    s->magic = 0;
    free(s->bytes);
    free(s);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Snap *s;
    BEGIN(EPW_NAME("fmi2GetFMUstate", "fmi3GetFMUState"));
    NEED(FMUstate, "%s: FMUstate is NULL", FN);
    if (*FMUstate) {                 /* the host hands an old state back to be overwritten */
        s = find_snap(in, *FMUstate);
        NEED(s, "%s: *FMUstate is not a state of this instance (pass NULL for a new one)", FN);
    } else {
        s = new_snap(in);
        NEED(s, "%s: out of memory", FN);
    }
    if (!save_into(in, s)) {
        if (!*FMUstate) drop_snap(in, s);
        say(in, fmi2Error, "%s: out of memory for the state", FN);
        return fmi2Error;
    }
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Snap *s;
    size_t off = 0, len = 0;
    char cmsg[MSG_LEN];
    BEGIN(EPW_NAME("fmi2SetFMUstate", "fmi3SetFMUState"));
    s = find_snap(in, FMUstate);
    NEED(s, "%s: FMUstate is not a state of this instance (made by "
         EPW_NAME("fmi2GetFMUstate or fmi2DeSerializeFMUstate",
                  "fmi3GetFMUState or fmi3DeserializeFMUState")
         " on it, and not freed)", FN);
    if (!check_layout(in, s->bytes, s->size, &off, &len)) {
        say(in, fmi2Error, "%s: the state is refused (%s); the instance is unchanged", FN, in->msg);
        return fmi2Error;
    }
    cmsg[0] = 0;
    if (epw_core_state_load(in->core, s->bytes + off, len, cmsg, sizeof cmsg) != EPW_OK) {
        say(in, fmi2Error, "%s: the state is refused (%s); the instance is unchanged", FN,
            cmsg[0] ? cmsg : "the core refused it");
        return fmi2Error;
    }
    commit_layout(in, s->bytes);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Snap *s;
    BEGIN(EPW_NAME("fmi2FreeFMUstate", "fmi3FreeFMUState"));
    if (!FMUstate || !*FMUstate) return fmi2OK;
    s = find_snap(in, *FMUstate);
    NEED(s, "%s: *FMUstate is not a state of this instance (freed twice?)", FN);
    drop_snap(in, s);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Snap *s;
    BEGIN(EPW_NAME("fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize"));
    NEED(size, "%s: size is NULL", FN);
    s = find_snap(in, FMUstate);
    NEED(s, "%s: FMUstate is not a state of this instance", FN);
    *size = s->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte bytes[],
                                 size_t size)
{
    Snap *s;
    BEGIN(EPW_NAME("fmi2SerializeFMUstate", "fmi3SerializeFMUState"));
    s = find_snap(in, FMUstate);
    NEED(s, "%s: FMUstate is not a state of this instance", FN);
    NEED(bytes, "%s: bytes is NULL", FN);
    NEED(size >= s->size, "%s: the buffer of %lu bytes is smaller than the state's %lu bytes "
         "(ask " EPW_NAME("fmi2SerializedFMUstateSize", "fmi3SerializedFMUStateSize") ")", FN,
         (unsigned long)size, (unsigned long)s->size);
    memcpy(bytes, s->bytes, s->size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    const unsigned char *b = (const unsigned char *)serializedState;
    size_t off = 0, len = 0;
    epw_core *scratch;
    char cmsg[MSG_LEN];
    Snap *s;
    BEGIN(EPW_NAME("fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState"));
    NEED(FMUstate, "%s: FMUstate is NULL", FN);
    NEED(serializedState || size == 0, "%s: serializedState is NULL", FN);
    NEED(size <= STATE_MAX_BYTES, "%s: %lu bytes is larger than the limit of %lu bytes", FN,
         (unsigned long)size, (unsigned long)STATE_MAX_BYTES);
    if (!check_layout(in, b, size, &off, &len)) {
        say(in, fmi2Error, "%s: the %lu bytes are refused: %s", FN, (unsigned long)size, in->msg);
        return fmi2Error;
    }
    /* the core's part is checked now, in a scratch stepper, so that bytes
       that cannot be set are refused here rather than at fmi2SetFMUstate */
    scratch = epw_core_new(in->model, 0.0);
    NEED(scratch, "%s: out of memory", FN);
    cmsg[0] = 0;
    if (epw_core_state_load(scratch, b + off, len, cmsg, sizeof cmsg) != EPW_OK) {
        epw_core_free(scratch);
        say(in, fmi2Error, "%s: the %lu bytes are refused: %s", FN, (unsigned long)size,
            cmsg[0] ? cmsg : "the core refused them");
        return fmi2Error;
    }
    epw_core_free(scratch);
    s = new_snap(in);
    NEED(s, "%s: out of memory", FN);
    s->bytes = (unsigned char *)malloc(size);
    if (!s->bytes) {
        drop_snap(in, s);
        say(in, fmi2Error, "%s: out of memory", FN);
        return fmi2Error;
    }
    memcpy(s->bytes, b, size);
    s->size = s->cap = size;
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

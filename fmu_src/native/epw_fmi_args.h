/*
 * EnginePylonWing: the rules for the arguments of fmi2Instantiate, one table
 * for both FMUs.  The native FMU (epw_fmi2.c) and the Python FMU's guard
 * (fmu_src/guard/epw_guard.c, in front of pythonfmu's library) include this
 * header, so that both refuse the same arguments with the same message text
 * before anything is read or any Python runs:
 *
 *   - functions or functions->logger NULL: nothing can be said, NULL silently
 *     (EPW_ARGS_SILENT); allocateMemory and freeMemory may be NULL (both
 *     FMUs declare canNotUseMemoryManagementFunctions and never call them);
 *   - instanceName NULL, empty or blank (FMI 2.0 requires a name), or not
 *     valid UTF-8 (FMI 2.0 strings are UTF-8; pythonfmu crashed on one);
 *   - fmuType not fmi2CoSimulation;
 *   - fmuResourceLocation not a local file URI (file:///p, file:/p,
 *     file://localhost/p, percent-encoded; on Windows file:///C:/p and UNC
 *     file://host/share/p) or, as some hosts pass it, a plain path, whose
 *     decoded path is valid UTF-8;
 *   - that path not an existing folder, or a folder that does not hold what
 *     the FMU needs there (the caller's list: files and folders).
 *
 * Every message starts with "fmi2Instantiate: " (the FMI 3.0 layer sets
 * fn, std and loc_name: "fmi3InstantiateCoSimulation: ", "FMI 3.0",
 * "resourcePath", and plain_path: FMI 3.0 passes a path, never a URI,
 * so it is taken as it is).  Static functions only: the
 * header compiles into each FMU's binary (C99, libc; kernel32 on Windows).
 */

#ifndef EPW_FMI_ARGS_H
#define EPW_FMI_ARGS_H

#include <stdio.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dirent.h>
#endif

#include "fmi2Functions.h"

#define EPW_ARGS_PATH_MAX 4096
#define EPW_ARGS_MSG_MAX 2048

/* a file (is_dir 0) or folder (is_dir 1) the resources folder must hold */
typedef struct {
    const char *name;
    int is_dir;
} epw_resource;

typedef struct {
    /* in */
    fmi2String name;
    fmi2Type type;
    fmi2String location;
    const fmi2CallbackFunctions *functions;
    const epw_resource *need;           /* what the resources folder must hold */
    size_t n_need;
    /* for FMI 3.0 (fmi3InstantiateCoSimulation; zero/NULL: FMI 2.0's): the
       function named in the messages, the standard ("FMI 3.0"), the name of
       the resource argument ("resourcePath") and whether it is a plain path
       (FMI 3.0: no URI, no percent-decoding) */
    const char *fn, *std, *loc_name;
    int plain_path;
    /* out */
    char dir[EPW_ARGS_PATH_MAX];        /* the resources folder, decoded, no trailing '/' */
    char msg[EPW_ARGS_MSG_MAX];         /* why not, when a rule refuses */
} epw_instantiate_args;

enum { EPW_ARGS_OK = 0, EPW_ARGS_REFUSED = 1, EPW_ARGS_SILENT = 2 };

/* ------------------------------------------------------------------------ */

static int epw_hexval(int ch)
{
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* Strict UTF-8 (as Python decodes it): no overlong forms, no surrogates,
 * nothing past U+10FFFF. */
static int epw_utf8_valid(const char *str)
{
    const unsigned char *s = (const unsigned char *)str;
    while (*s) {
        unsigned c = *s, extra, k;
        unsigned long cp;
        if (c < 0x80u) {
            s++;
            continue;
        }
        if (c >= 0xC2u && c <= 0xDFu) extra = 1, cp = c & 0x1Fu;
        else if (c >= 0xE0u && c <= 0xEFu) extra = 2, cp = c & 0x0Fu;
        else if (c >= 0xF0u && c <= 0xF4u) extra = 3, cp = c & 0x07u;
        else return 0;
        for (k = 1; k <= extra; k++) {        /* a NUL ends the string: not a continuation */
            if ((s[k] & 0xC0u) != 0x80u) return 0;
            cp = (cp << 6) | (s[k] & 0x3Fu);
        }
        if ((extra == 2 && cp < 0x800ul) || (extra == 3 && (cp < 0x10000ul || cp > 0x10FFFFul)) ||
            (cp >= 0xD800ul && cp <= 0xDFFFul))
            return 0;
        s += extra + 1;
    }
    return 1;
}

static int epw_starts_nocase(const char *s, const char *prefix)
{
    for (; *prefix; s++, prefix++) {
        int a = (unsigned char)*s, b = (unsigned char)*prefix;
        if (a >= 'A' && a <= 'Z') a += 'a' - 'A';
        if (a != b) return 0;
    }
    return 1;
}

/* The folder fmuResourceLocation names, decoded into out (no trailing '/').
 * Returns 0 and a message (without the function's prefix) when the
 * location cannot be used. */
static int epw_resource_dir(const char *loc, char *out, size_t outlen, char *msg, size_t msglen,
                            const char *ln, int plain)
{
    const char *s = loc;
    size_t n = 0;
    if (!loc || !loc[0]) {
        snprintf(msg, msglen, "no %s (the FMU needs its resources folder)", ln);
        return 0;
    }
    if (plain) {
        /* FMI 3.0: a path as it is */
    } else if (epw_starts_nocase(s, "file:")) {
        s += 5;
        if (s[0] == '/' && s[1] == '/') {            /* an authority follows */
            const char *auth = s + 2, *end = strchr(auth, '/');
            size_t alen = end ? (size_t)(end - auth) : strlen(auth);
            if (alen == 0 || (alen == 9 && epw_starts_nocase(auth, "localhost"))) {
                s = auth + alen;
            } else {
#ifdef _WIN32
                /* UNC: keep //host/share/... as the path */
#else
                snprintf(msg, msglen, "%s %.512s names the host %.*s: only "
                         "local files are supported", ln, loc, (int)(alen > 200 ? 200 : alen),
                         auth);
                return 0;
#endif
            }
        }
    } else if (strstr(s, "://")) {                  /* another scheme; else a plain path */
        snprintf(msg, msglen, "%s %.512s is not a file URI (file:///...)", ln, loc);
        return 0;
    }
    /* percent-decoding */
    for (; *s; s++) {
        int ch = (unsigned char)*s;
        if (plain) {
            /* as it is */
        } else if (ch == '%') {
            int hi = epw_hexval((unsigned char)s[1]);
            int lo = hi >= 0 ? epw_hexval((unsigned char)s[2]) : -1;
            if (hi < 0 || lo < 0) {
                snprintf(msg, msglen, "%s %.512s has a bad percent-escape", ln, loc);
                return 0;
            }
            ch = hi * 16 + lo;
            if (ch == 0) {
                snprintf(msg, msglen, "%s %.512s contains %%00", ln, loc);
                return 0;
            }
            s += 2;
        } else if (ch == '?' || ch == '#') {
            break;                          /* a query or fragment is not part of the path */
        }
        if (n + 1 >= outlen) {
            snprintf(msg, msglen, "%s is too long", ln);
            return 0;
        }
        out[n++] = (char)ch;
    }
    out[n] = 0;
#ifdef _WIN32
    /* /C:/dir or /C|/dir -> C:/dir */
    if (out[0] == '/' && ((out[1] >= 'A' && out[1] <= 'Z') || (out[1] >= 'a' && out[1] <= 'z')) &&
        (out[2] == ':' || out[2] == '|') && (out[3] == '/' || out[3] == 0)) {
        memmove(out, out + 1, n);
        n--;
        out[1] = ':';
    }
#endif
    while (n > 1 && (out[n - 1] == '/' || out[n - 1] == '\\')) out[--n] = 0;
    if (n == 0) {
        snprintf(msg, msglen, "%s %.512s has no path", ln, loc);
        return 0;
    }
    return 1;
}

/* dir + '/' + file into out; 0 when it does not fit. */
static int epw_join(const char *dir, const char *file, char *out, size_t outlen)
{
    size_t a = strlen(dir), b = strlen(file);
    if (a + 1 + b + 1 > outlen) return 0;
    memcpy(out, dir, a);
    out[a] = '/';
    memcpy(out + a + 1, file, b + 1);
    return 1;
}

/* 1 a folder, 2 another file, 0 nothing there (or not readable). */
static int epw_path_kind(const char *path)
{
#ifdef _WIN32
    wchar_t wpath[EPW_ARGS_PATH_MAX];
    DWORD at;
    if (MultiByteToWideChar(CP_UTF8, MB_ERR_INVALID_CHARS, path, -1, wpath,
                            EPW_ARGS_PATH_MAX) <= 0)
        return 0;
    at = GetFileAttributesW(wpath);
    if (at == INVALID_FILE_ATTRIBUTES) return 0;
    return (at & FILE_ATTRIBUTE_DIRECTORY) ? 1 : 2;
#else
    DIR *d = opendir(path);
    FILE *f;
    if (d) {
        closedir(d);
        return 1;
    }
    f = fopen(path, "rb");
    if (!f) return 0;
    fclose(f);
    return 2;
#endif
}

/* ------------------------------------------------------------------------ */
/* the rules, in the order they are applied                                  */
/* ------------------------------------------------------------------------ */

#define EPW_A_FN(a) ((a)->fn ? (a)->fn : "fmi2Instantiate")
#define EPW_A_STD(a) ((a)->std ? (a)->std : "FMI 2.0")
#define EPW_A_LOC(a) ((a)->loc_name ? (a)->loc_name : "fmuResourceLocation")

static int epw_rule_name(epw_instantiate_args *a)
{
    const char *s = a->name;
    if (!s) {
        snprintf(a->msg, sizeof a->msg, "%s: instanceName is NULL (%s "
                 "requires a non-empty instance name)", EPW_A_FN(a), EPW_A_STD(a));
        return 0;
    }
    while (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r' || *s == '\f' || *s == '\v') s++;
    if (!*s) {
        snprintf(a->msg, sizeof a->msg, "%s: instanceName \"%.64s\" is %s (%s "
                 "requires a non-empty instance name)", EPW_A_FN(a), a->name,
                 a->name[0] ? "blank" : "empty", EPW_A_STD(a));
        return 0;
    }
    if (!epw_utf8_valid(a->name)) {
        snprintf(a->msg, sizeof a->msg, "%s: instanceName is not valid UTF-8 "
                 "(%s strings are UTF-8)", EPW_A_FN(a), EPW_A_STD(a));
        return 0;
    }
    return 1;
}

static int epw_rule_type(epw_instantiate_args *a)
{
    if (a->type != fmi2CoSimulation) {
        snprintf(a->msg, sizeof a->msg, "%s: this FMU is for co-simulation only "
                 "(fmuType = %d; fmi2CoSimulation = %d)", EPW_A_FN(a), (int)a->type,
                 (int)fmi2CoSimulation);
        return 0;
    }
    return 1;
}

static int epw_rule_location(epw_instantiate_args *a)
{
    char why[EPW_ARGS_MSG_MAX - 32];
    if (!epw_resource_dir(a->location, a->dir, sizeof a->dir, why, sizeof why, EPW_A_LOC(a),
                          a->plain_path)) {
        snprintf(a->msg, sizeof a->msg, "%s: %s", EPW_A_FN(a), why);
        return 0;
    }
    if (!epw_utf8_valid(a->dir)) {
        if (epw_utf8_valid(a->location))
            snprintf(a->msg, sizeof a->msg, "%s: %s %.512s names "
                     "a path that is not valid UTF-8", EPW_A_FN(a), EPW_A_LOC(a), a->location);
        else
            snprintf(a->msg, sizeof a->msg, "%s: %s is not valid "
                     "UTF-8", EPW_A_FN(a), EPW_A_LOC(a));
        return 0;
    }
    return 1;
}

static int epw_rule_folder(epw_instantiate_args *a)
{
    int kind = epw_path_kind(a->dir);
    if (kind != 1) {
        snprintf(a->msg, sizeof a->msg, "%s: %s %.512s: %.1024s %s "
                 "(the FMU needs its resources folder)", EPW_A_FN(a), EPW_A_LOC(a), a->location,
                 a->dir,
                 kind == 0 ? "does not exist" : "is not a folder");
        return 0;
    }
    return 1;
}

static int epw_rule_contents(epw_instantiate_args *a)
{
    char path[EPW_ARGS_PATH_MAX];
    size_t k;
    for (k = 0; k < a->n_need; k++) {
        const epw_resource *r = &a->need[k];
        if (!epw_join(a->dir, r->name, path, sizeof path)) {
            snprintf(a->msg, sizeof a->msg, "%s: %s is too long", EPW_A_FN(a), EPW_A_LOC(a));
            return 0;
        }
        if (epw_path_kind(path) != (r->is_dir ? 1 : 2)) {
            snprintf(a->msg, sizeof a->msg, "%s: %s %.512s: the "
                     "folder %.1024s has no %s %s (is it this FMU's resources folder?)",
                     EPW_A_FN(a), EPW_A_LOC(a), a->location, a->dir,
                     r->is_dir ? "folder" : "file", r->name);
            return 0;
        }
    }
    return 1;
}

typedef int (*epw_rule)(epw_instantiate_args *a);

static const epw_rule EPW_INSTANTIATE_RULES[] = {
    epw_rule_name, epw_rule_type, epw_rule_location, epw_rule_folder, epw_rule_contents,
};

/* Applies the rules (no logger: nothing can be said, so that comes first
 * and silently): EPW_ARGS_OK (a->dir is the resources folder),
 * EPW_ARGS_REFUSED (a->msg says why: log it as an error, return NULL) or
 * EPW_ARGS_SILENT (no logger: return NULL). */
static int epw_check_instantiate(epw_instantiate_args *a)
{
    size_t k;
    a->dir[0] = 0;
    a->msg[0] = 0;
    if (!a->functions || !a->functions->logger) return EPW_ARGS_SILENT;
    for (k = 0; k < sizeof EPW_INSTANTIATE_RULES / sizeof EPW_INSTANTIATE_RULES[0]; k++)
        if (!EPW_INSTANTIATE_RULES[k](a)) return EPW_ARGS_REFUSED;
    return EPW_ARGS_OK;
}

/* The instance name to log with (a refused NULL name is logged as ""). */
static const char *epw_log_name(const char *name) { return name ? name : ""; }

#endif /* EPW_FMI_ARGS_H */

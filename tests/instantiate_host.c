/*
 * A tiny FMI 2.0 host for tests/test_instantiate.py: it loads an FMU's
 * binary with dlopen and calls fmi2Instantiate once with the arguments a
 * case names (a NULL or blank instance name, no callbacks, no logger, model
 * exchange, a given fmuResourceLocation), which a Python host cannot easily
 * pass.  Every message the FMU logs is printed on stdout as
 *   LOG <status> <category> [<instance name>] <message>
 * then RESULT NULL or RESULT INSTANCE.  Exit 0 unless something crashed.
 *
 *   instantiate_host LIBRARY GUID CASE LOCATION
 *   CASE: good, null_name, empty_name, blank_name, null_functions,
 *         null_logger, model_exchange, null_memory (no allocateMemory and
 *         freeMemory: both FMUs declare canNotUseMemoryManagementFunctions),
 *         not_utf8_name (bytes that are not UTF-8), utf8_name (a UTF-8 name
 *         with non-ASCII letters) (LOCATION is passed as is, except "-": NULL)
 */

#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char buf[8192];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "(null)", ap);
    va_end(ap);
    printf("LOG %d %s [%s] %s\n", (int)status, category ? category : "(null)",
           name ? name : "(null)", buf);
    fflush(stdout);
}

static void *alloc_mem(size_t n, size_t size) { return calloc(n, size); }

static void free_mem(void *p) { free(p); }

int main(int argc, char **argv)
{
    fmi2CallbackFunctions cb = {logger, alloc_mem, free_mem, NULL, NULL};
    const fmi2CallbackFunctions *functions = &cb;
    const char *name = "epw", *loc, *which;
    fmi2Type type = fmi2CoSimulation;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2Component c;
    void *lib;
    if (argc != 5) {
        fprintf(stderr, "usage: instantiate_host LIBRARY GUID CASE LOCATION\n");
        return 2;
    }
    which = argv[3];
    loc = strcmp(argv[4], "-") == 0 ? NULL : argv[4];
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    instantiate = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate");
    free_instance = (fmi2FreeInstanceTYPE *)dlsym(lib, "fmi2FreeInstance");
    if (!instantiate || !free_instance) {
        fprintf(stderr, "dlsym: %s\n", dlerror());
        return 2;
    }
    if (strcmp(which, "null_name") == 0) name = NULL;
    else if (strcmp(which, "empty_name") == 0) name = "";
    else if (strcmp(which, "blank_name") == 0) name = "   ";
    else if (strcmp(which, "null_functions") == 0) functions = NULL;
    else if (strcmp(which, "null_logger") == 0) cb.logger = NULL;
    else if (strcmp(which, "model_exchange") == 0) type = fmi2ModelExchange;
    else if (strcmp(which, "null_memory") == 0) cb.allocateMemory = NULL, cb.freeMemory = NULL;
    else if (strcmp(which, "not_utf8_name") == 0) name = "epw\xff\xfe";
    else if (strcmp(which, "utf8_name") == 0) name = "Fl\xc3\xbcgel \xe2\x9c\x88";
    else if (strcmp(which, "good") != 0) {
        fprintf(stderr, "unknown case %s\n", which);
        return 2;
    }
    c = instantiate(name, type, argv[2], loc, functions, fmi2False, fmi2False);
    printf("RESULT %s\n", c ? "INSTANCE" : "NULL");
    fflush(stdout);
    if (c) free_instance(c);
    /* unloaded as tests/native_host.c does (the Python FMU's guard then ends
     * the embedded Python while the library is still there) */
    if (dlclose(lib) != 0) {
        fprintf(stderr, "dlclose: %s\n", dlerror());
        return 2;
    }
    return 0;
}

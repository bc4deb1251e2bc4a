/*
 * A seeded fuzz of the native FMU's FMI 3.0 layer (epw_fmi3.c over
 * epw_fmi2.c and the core), run by tests/test_native_fmi3.py with the layer
 * compiled under ASan and UBSan.  Each sequence instantiates one or two
 * instances (sometimes with refused arguments: NULL and a message
 * expected), makes random calls to them, legal and hostile (any phase, NULL
 * pointers, wrong types, unknown value references, non-finite times and
 * values, nValues mismatches, mutated serialised states, every refused
 * function), and frees everything.
 *
 * Invariants checked (a violation prints "FUZZ FAIL seed S seq I: ..." and
 * exits 1): every status is fmi3OK..fmi3Fatal; a refused instantiation
 * returns NULL and says why; a refused call (fmi3Error) said why; fmi3DoStep
 * leaves the early-return flags false and lastSuccessfulTime finite; a
 * state round trip (get, step, set, step again) gives the same output bits.
 *
 *   fuzz_host3 LIB RESOURCES TOKEN N_VR VR_GUST VR_OUT SEED SEQUENCES CALLS
 *
 * Prints "FUZZ DONE sequences=N calls=M ok=.. warning=.. discard=.. error=..
 * roundtrips=.. refused_inst=.." at the end.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

static unsigned long long rng_state;
static unsigned long long rnd(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return rng_state;
}
static int pick(int n) { return (int)(rnd() % (unsigned long long)n); }

static int said;                    /* messages logged since the last reset */
static int has_log;                 /* the instance called has a logger */
static int log_errors;
static void logger(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg)
{
    (void)env; (void)cat;
    said++;
    if (st == fmi3Error) log_errors++;
    if (!msg) log_errors += 1000;   /* never NULL */
}

static unsigned long seed;
static int seq;
#define FAIL(...)                                                                          \
    do {                                                                                   \
        printf("FUZZ FAIL seed %lu seq %d: ", seed, seq);                                  \
        printf(__VA_ARGS__);                                                               \
        printf("\n");                                                                      \
        exit(1);                                                                           \
    } while (0)

static long counts[5];
static long n_calls, roundtrips, refused_inst;

static void check(fmi3Status st, const char *fn)
{
    n_calls++;
    if ((int)st < 0 || (int)st > 4) FAIL("%s returned status %d", fn, (int)st);
    counts[st]++;
    if (st == fmi3Error && said == 0 && has_log)
        FAIL("%s returned fmi3Error without a message", fn);
}

static double any_double(void)
{
    static const double odd[] = {0.0, -0.0, 1.0, -1.0, 1e-300, 1e300, -1e300, 0.01, 2.5, 1e6};
    switch (pick(8)) {
    case 0: return NAN;
    case 1: return pick(2) ? INFINITY : -INFINITY;
    case 2: return odd[pick(10)];
    default: return ((double)(rnd() % 2000000) - 1e6) / 1e5;
    }
}

#define LOAD(T, name) T *name = (T *)dlsym(lib, #name); if (!name) FAIL("no %s", #name)

int main(int argc, char **argv)
{
    void *lib;
    const char *res, *token;
    unsigned n_vr, vr_gust, vr_out;
    int sequences, calls;
    if (argc != 10) {
        fprintf(stderr, "usage: fuzz_host3 LIB RESOURCES TOKEN N_VR VR_GUST VR_OUT SEED "
                "SEQUENCES CALLS\n");
        return 2;
    }
    res = argv[2];
    token = argv[3];
    n_vr = (unsigned)strtoul(argv[4], NULL, 10);
    vr_gust = (unsigned)strtoul(argv[5], NULL, 10);
    vr_out = (unsigned)strtoul(argv[6], NULL, 10);
    seed = strtoul(argv[7], NULL, 10);
    sequences = atoi(argv[8]);
    calls = atoi(argv[9]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    {
        LOAD(fmi3InstantiateCoSimulationTYPE, fmi3InstantiateCoSimulation);
        LOAD(fmi3InstantiateModelExchangeTYPE, fmi3InstantiateModelExchange);
        LOAD(fmi3FreeInstanceTYPE, fmi3FreeInstance);
        LOAD(fmi3EnterInitializationModeTYPE, fmi3EnterInitializationMode);
        LOAD(fmi3ExitInitializationModeTYPE, fmi3ExitInitializationMode);
        LOAD(fmi3EnterStepModeTYPE, fmi3EnterStepMode);
        LOAD(fmi3EnterEventModeTYPE, fmi3EnterEventMode);
        LOAD(fmi3DoStepTYPE, fmi3DoStep);
        LOAD(fmi3SetFloat64TYPE, fmi3SetFloat64);
        LOAD(fmi3GetFloat64TYPE, fmi3GetFloat64);
        LOAD(fmi3GetInt32TYPE, fmi3GetInt32);
        LOAD(fmi3SetInt32TYPE, fmi3SetInt32);
        LOAD(fmi3GetBooleanTYPE, fmi3GetBoolean);
        LOAD(fmi3SetBooleanTYPE, fmi3SetBoolean);
        LOAD(fmi3GetStringTYPE, fmi3GetString);
        LOAD(fmi3SetStringTYPE, fmi3SetString);
        LOAD(fmi3GetUInt64TYPE, fmi3GetUInt64);
        LOAD(fmi3GetClockTYPE, fmi3GetClock);
        LOAD(fmi3UpdateDiscreteStatesTYPE, fmi3UpdateDiscreteStates);
        LOAD(fmi3GetFMUStateTYPE, fmi3GetFMUState);
        LOAD(fmi3SetFMUStateTYPE, fmi3SetFMUState);
        LOAD(fmi3FreeFMUStateTYPE, fmi3FreeFMUState);
        LOAD(fmi3SerializedFMUStateSizeTYPE, fmi3SerializedFMUStateSize);
        LOAD(fmi3SerializeFMUStateTYPE, fmi3SerializeFMUState);
        LOAD(fmi3DeserializeFMUStateTYPE, fmi3DeserializeFMUState);
        LOAD(fmi3SetDebugLoggingTYPE, fmi3SetDebugLogging);
        LOAD(fmi3ResetTYPE, fmi3Reset);
        LOAD(fmi3TerminateTYPE, fmi3Terminate);
        rng_state = 0x9E3779B97F4A7C15ull ^ (seed * 0x100000001B3ull);
        for (seq = 0; seq < sequences; seq++) {
            fmi3Instance in[2] = {NULL, NULL};
            int logs[2] = {0, 0};
            fmi3FMUState st[2][3];
            double t[2] = {0.0, 0.0};
            int k, c, ni = 1 + pick(2);
            memset(st, 0, sizeof st);
            /* sometimes a refused instantiation first */
            if (pick(3) == 0) {
                fmi3Instance bad;
                said = 0;
                switch (pick(5)) {
                case 0: bad = fmi3InstantiateCoSimulation(NULL, token, res, 0, 0, 0, 0, NULL, 0,
                                                          NULL, logger, NULL); break;
                case 1: bad = fmi3InstantiateCoSimulation("b", "{bad}", res, 0, 0, 0, 0, NULL, 0,
                                                          NULL, logger, NULL); break;
                case 2: bad = fmi3InstantiateCoSimulation("b", token, NULL, 0, 0, 0, 0, NULL, 0,
                                                          NULL, logger, NULL); break;
                case 3: bad = fmi3InstantiateCoSimulation("b", token, res, 0, 0, 1, 0, NULL, 0,
                                                          NULL, logger, NULL); break;
                default: bad = fmi3InstantiateModelExchange("b", token, res, 0, 0, NULL,
                                                            logger); break;
                }
                if (bad) FAIL("a refused instantiation returned an instance");
                if (!said) FAIL("a refused instantiation said nothing");
                refused_inst++;
            }
            for (k = 0; k < ni; k++) {
                logs[k] = pick(4) != 0;
                in[k] = fmi3InstantiateCoSimulation(k ? "second" : "first", token, res, 0,
                                                    pick(2), 0, pick(2), NULL, 0, NULL,
                                                    logs[k] ? logger : NULL, NULL);
                if (!in[k]) FAIL("instantiation %d failed", k);
                if (pick(4)) {                  /* mostly: into Step Mode, as hosts do */
                    said = 0;
                    has_log = logs[k];
                    check(fmi3EnterInitializationMode(in[k], 0, 0.0, 0.0, 0, 0.0),
                          "EnterInitializationMode");
                    said = 0;
                    check(fmi3ExitInitializationMode(in[k]), "ExitInitializationMode");
                }
            }
            for (c = 0; c < calls; c++) {
                int w = pick(ni);
                fmi3Instance x = in[w];
                has_log = logs[w];
                fmi3ValueReference vr[4];
                double v[4];
                int j, n = 1 + pick(4);
                for (j = 0; j < 4; j++) {
                    vr[j] = pick(5) ? (fmi3ValueReference)pick((int)n_vr + 3)
                                    : (fmi3ValueReference)rnd();
                    v[j] = pick(3) ? any_double() : 0.1 * pick(20);
                }
                said = 0;
                switch (pick(30)) {
                case 0:
                    check(fmi3EnterInitializationMode(x, pick(2), 1e-6, pick(4) ? 0.0 :
                                                      any_double(), pick(2), any_double()),
                          "EnterInitializationMode");
                    t[w] = 0.0;
                    break;
                case 1: check(fmi3ExitInitializationMode(x), "ExitInitializationMode"); break;
                case 2: check(fmi3EnterStepMode(x), "EnterStepMode"); break;
                case 3: case 4: case 5: {
                    fmi3Boolean ev = 1, term = 1, early = 1;
                    double last = NAN, h = pick(5) ? 0.01 * (1 + pick(3)) : any_double();
                    fmi3Status s;
                    double g = pick(4) ? 0.5 * pick(10) : any_double();
                    check(fmi3SetFloat64(x, &vr_gust, 1, &g, 1), "SetFloat64(input)");
                    said = 0;
                    if (pick(10) == 0) {
                        s = fmi3DoStep(x, t[w], h, 0, NULL, &term, &early, &last);
                        check(s, "DoStep(NULL)");
                        if (s != fmi3Error) FAIL("DoStep with a NULL flag: status %d", s);
                        break;
                    }
                    s = fmi3DoStep(x, t[w], h, pick(2), &ev, &term, &early, &last);
                    check(s, "DoStep");
                    if (ev || term || early) FAIL("DoStep set a flag");
                    if (!isfinite(last)) FAIL("DoStep: lastSuccessfulTime not finite");
                    if (s <= fmi3Warning) t[w] = last;
                    break;
                }
                case 6: check(fmi3SetFloat64(x, vr, (size_t)n, v, pick(6) ? (size_t)n :
                                             (size_t)n + 1), "SetFloat64"); break;
                case 7: check(fmi3GetFloat64(x, vr, (size_t)n, v, (size_t)n), "GetFloat64");
                    break;
                case 8: {
                    fmi3Int32 iv[4] = {0, 1, -1, 30};
                    if (pick(2)) check(fmi3GetInt32(x, vr, (size_t)n, iv, (size_t)n), "GetInt32");
                    else check(fmi3SetInt32(x, vr, (size_t)n, iv, (size_t)n), "SetInt32");
                    break;
                }
                case 9: {
                    fmi3Boolean bv[4] = {0, 1, 0, 1};
                    if (pick(2)) check(fmi3GetBoolean(x, vr, (size_t)n, bv, (size_t)n),
                                       "GetBoolean");
                    else check(fmi3SetBoolean(x, vr, (size_t)n, bv, (size_t)n), "SetBoolean");
                    break;
                }
                case 10: {
                    fmi3String sv[4] = {"", "x", "aircraft.toml", NULL};
                    if (pick(2)) check(fmi3GetString(x, vr, (size_t)n, sv, (size_t)n),
                                       "GetString");
                    else check(fmi3SetString(x, vr, (size_t)n, sv, (size_t)(n < 4 ? n : 3)),
                               "SetString");
                    break;
                }
                case 11: {
                    fmi3UInt64 uv[4];
                    fmi3Clock cl[4];
                    check(fmi3GetUInt64(x, vr, (size_t)n, uv, (size_t)n), "GetUInt64");
                    said = 0;
                    check(fmi3GetClock(x, vr, (size_t)n, cl), "GetClock");
                    break;
                }
                case 12: {
                    fmi3Boolean a, b, cc, d, e;
                    double ne;
                    check(fmi3EnterEventMode(x), "EnterEventMode");
                    said = 0;
                    check(fmi3UpdateDiscreteStates(x, &a, &b, &cc, &d, &e, &ne),
                          "UpdateDiscreteStates");
                    break;
                }
                case 13: case 14: {
                    int s = pick(3);
                    check(fmi3GetFMUState(x, &st[w][s]), "GetFMUState");
                    break;
                }
                case 15: {
                    int s = pick(3);
                    check(fmi3SetFMUState(x, st[w][s]), "SetFMUState");
                    break;
                }
                case 16: {
                    int s = pick(3);
                    check(fmi3FreeFMUState(x, &st[w][s]), "FreeFMUState");
                    break;
                }
                case 17: {                      /* serialise, maybe mutate, deserialise */
                    int s = pick(3);
                    size_t size = 0;
                    fmi3FMUState back = NULL;
                    fmi3Byte *buf;
                    if (!st[w][s]) break;
                    check(fmi3SerializedFMUStateSize(x, st[w][s], &size), "SerializedSize");
                    if (size == 0) break;
                    buf = (fmi3Byte *)malloc(size);
                    said = 0;
                    check(fmi3SerializeFMUState(x, st[w][s], buf, size), "SerializeFMUState");
                    if (pick(2)) buf[pick((int)size)] ^= (fmi3Byte)(1 + pick(255));
                    said = 0;
                    check(fmi3DeserializeFMUState(x, buf,
                                                  pick(5) ? size : size - 1 - (size_t)pick(8),
                                                  &back), "DeserializeFMUState");
                    if (back) {
                        said = 0;
                        check(fmi3SetFMUState(x, back), "SetFMUState(deser)");
                        said = 0;
                        check(fmi3FreeFMUState(x, &back), "FreeFMUState(deser)");
                    }
                    free(buf);
                    break;
                }
                case 18: {                      /* the round trip invariant */
                    fmi3FMUState s0 = NULL;
                    fmi3Boolean ev, term, early;
                    double last, y1, y2, t0 = t[w];
                    if (fmi3GetFMUState(x, &s0) != fmi3OK) break;
                    if (fmi3DoStep(x, t0, 0.01, 0, &ev, &term, &early, &last) != fmi3OK ||
                        fmi3GetFloat64(x, &vr_out, 1, &y1, 1) > fmi3Warning) {
                        fmi3SetFMUState(x, s0);
                        fmi3FreeFMUState(x, &s0);
                        break;
                    }
                    if (fmi3SetFMUState(x, s0) != fmi3OK) FAIL("SetFMUState of a fresh state");
                    if (fmi3DoStep(x, t0, 0.01, 0, &ev, &term, &early, &last) != fmi3OK)
                        FAIL("the repeated step failed");
                    fmi3GetFloat64(x, &vr_out, 1, &y2, 1);
                    if (memcmp(&y1, &y2, sizeof y1) != 0)
                        FAIL("the round trip differs: %.17g vs %.17g", y1, y2);
                    t[w] = last;
                    fmi3FreeFMUState(x, &s0);
                    roundtrips++;
                    n_calls += 5;
                    break;
                }
                case 19: {
                    fmi3String cats[2] = {"logAll", pick(2) ? "logStatusError" : "nope"};
                    check(fmi3SetDebugLogging(x, pick(2), (size_t)pick(3), cats),
                          "SetDebugLogging");
                    break;
                }
                case 20: check(fmi3Reset(x), "Reset"); t[w] = 0.0; break;
                case 21: check(fmi3Terminate(x), "Terminate"); break;
                default: {                      /* a plain step at the FMU's time */
                    fmi3Boolean ev, term, early;
                    double last = NAN;
                    check(fmi3DoStep(x, t[w], 0.01, 0, &ev, &term, &early, &last), "DoStep");
                    if (isfinite(last)) t[w] = last;
                    break;
                }
                }
            }
            for (k = 0; k < ni; k++) {
                int s;
                for (s = 0; s < 3; s++)
                    if (st[k][s] && pick(2)) fmi3FreeFMUState(in[k], &st[k][s]);
                fmi3FreeInstance(in[k]);   /* frees the states left too */
            }
            printf("SEQ %d\n", seq);
        }
    }
    printf("FUZZ DONE sequences=%d calls=%ld ok=%ld warning=%ld discard=%ld error=%ld "
           "fatal=%ld roundtrips=%ld refused_inst=%ld\n", sequences, n_calls, counts[0],
           counts[1], counts[2], counts[3], counts[4], roundtrips, refused_inst);
    dlclose(lib);
    return 0;
}

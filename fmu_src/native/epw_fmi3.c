/*
 * EnginePylonWing native FMU: the FMI 3.0 co-simulation interface over the
 * same core (epw_core.h) and the same model part as the FMI 2.0 FMU.
 *
 * One source, two standards
 * -------------------------
 * epw_fmi2.c is the model part of both FMUs: instance bookkeeping, the
 * variable table, the input checks, stepping, the FMU state layout and the
 * messages.  This file includes it as the model part with its FMI 2.0
 * functions renamed (epw2_*, not exported: -fvisibility=hidden, and on
 * Windows only dllexport'ed functions are exported) and EPW_FMI3 defined
 * (the messages then name the FMI 3.0 functions and types), and maps each
 * FMI 3.0 function onto them:
 *
 *   - fmi3InstantiateCoSimulation: the argument rules of epw_fmi_args.h (the
 *     resource argument is a plain path in FMI 3.0, not decoded as a URI);
 *     the instantiationToken is the FMI 2.0 GUID of the same export (both
 *     made from the model's fingerprint); the FMI 3.0 logger (no instance
 *     name, no format) is reached through a small adapter;
 *   - Float64, Int32, Boolean and String variables are the FMI 2.0 Real,
 *     Integer, Boolean and String ones, with the same value references (they
 *     are unique across types in this FMU, as FMI 3.0 requires); the other
 *     FMI 3.0 types (the FMU has none of them) give fmi3Error with a message;
 *   - the FMU state is the FMI 2.0 layer's: the same bytes serialised;
 *   - the model has no events and no clocks: Event Mode, Model Exchange,
 *     Scheduled Execution, clocks, configuration mode and derivatives are
 *     refused with fmi3Error and a message.  Every function of
 *     fmi3Functions.h is exported, as FMI 3.0.1 requires.
 *
 * C99, libc and libm only (plus kernel32's UTF-8 conversion on Windows).
 */

#include <stdarg.h>
#include <stdbool.h>

/* The FMI 2.0 types, without fmi2Functions.h's exported declarations: the
 * FMI 2.0 functions of the model part are internal to this binary. */
#include "fmi2TypesPlatform.h"
#include "fmi2FunctionTypes.h"
#define fmi2Functions_h
#define fmi2Version "2.0"

#define fmi2GetTypesPlatform epw2_GetTypesPlatform
#define fmi2GetVersion epw2_GetVersion
#define fmi2Instantiate epw2_Instantiate
#define fmi2FreeInstance epw2_FreeInstance
#define fmi2SetDebugLogging epw2_SetDebugLogging
#define fmi2SetupExperiment epw2_SetupExperiment
#define fmi2EnterInitializationMode epw2_EnterInitializationMode
#define fmi2ExitInitializationMode epw2_ExitInitializationMode
#define fmi2Terminate epw2_Terminate
#define fmi2Reset epw2_Reset
#define fmi2GetReal epw2_GetReal
#define fmi2GetInteger epw2_GetInteger
#define fmi2GetBoolean epw2_GetBoolean
#define fmi2GetString epw2_GetString
#define fmi2SetReal epw2_SetReal
#define fmi2SetInteger epw2_SetInteger
#define fmi2SetBoolean epw2_SetBoolean
#define fmi2SetString epw2_SetString
#define fmi2DoStep epw2_DoStep
#define fmi2CancelStep epw2_CancelStep
#define fmi2GetStatus epw2_GetStatus
#define fmi2GetRealStatus epw2_GetRealStatus
#define fmi2GetIntegerStatus epw2_GetIntegerStatus
#define fmi2GetBooleanStatus epw2_GetBooleanStatus
#define fmi2GetStringStatus epw2_GetStringStatus
#define fmi2GetDirectionalDerivative epw2_GetDirectionalDerivative
#define fmi2SetRealInputDerivatives epw2_SetRealInputDerivatives
#define fmi2GetRealOutputDerivatives epw2_GetRealOutputDerivatives
#define fmi2GetFMUstate epw2_GetFMUstate
#define fmi2SetFMUstate epw2_SetFMUstate
#define fmi2FreeFMUstate epw2_FreeFMUstate
#define fmi2SerializedFMUstateSize epw2_SerializedFMUstateSize
#define fmi2SerializeFMUstate epw2_SerializeFMUstate
#define fmi2DeSerializeFMUstate epw2_DeSerializeFMUstate

#define EPW_FMI3 1
#include "epw_fmi2.c"

#include "fmi3Functions.h"

#define FN_INSTANTIATE "fmi3InstantiateCoSimulation"

/* the model part's BEGIN and NEED with FMI 3.0 statuses */
#define BEGIN3(fname)                                                                        \
    Instance *in = as_instance((fmi2Component)instance);                                     \
    const char *const FN = fname;                                                            \
    if (!in) return fmi3Error;                                                               \
    (void)FN

#define NEED3(cond, ...)                                                                     \
    do {                                                                                     \
        if (!(cond)) {                                                                       \
            say(in, fmi2Error, __VA_ARGS__);                                                 \
            return fmi3Error;                                                                \
        }                                                                                    \
    } while (0)
/* values at most per get/set call converted between fmi2Boolean and fmi3Boolean at once */
#define BOOL_CHUNK 64

/* ------------------------------------------------------------------------ */
/* the logger and the statuses                                               */
/* ------------------------------------------------------------------------ */

/* the host's FMI 3.0 logger, reached from the model part's FMI 2.0 one */
typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Logger3;

/* The model part logs as fmi2CallbackLogger(env, name, status, category,
 * "%s", text) (epw_fmi2.c: say_to); FMI 3.0's logger takes the text. */
static void log_adapter(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st,
                        fmi2String category, fmi2String fmt, ...)
{
    const Logger3 *g = (const Logger3 *)env;
    const char *text = fmt;
    va_list ap;
    (void)name;
    if (!g || !g->log) return;
    if (fmt && strcmp(fmt, "%s") == 0) {
        va_start(ap, fmt);
        text = va_arg(ap, const char *);
        va_end(ap);
    }
    g->log(g->env, (fmi3Status)st, category ? category : "", text ? text : "");
}

static fmi3Status st3(fmi2Status s)
{
    switch (s) {
    case fmi2OK: return fmi3OK;
    case fmi2Warning: return fmi3Warning;
    case fmi2Discard: return fmi3Discard;
    case fmi2Fatal: return fmi3Fatal;
    default: return fmi3Error;
    }
}

/* A refused call: a message (when the instance is one of this FMU's), fmi3Error. */
static fmi3Status refuse(fmi3Instance instance, const char *fn, const char *why)
{
    Instance *in = as_instance((fmi2Component)instance);
    if (!in) return fmi3Error;
    say(in, fmi2Error, "%s: %s", fn, why);
    return fmi3Error;
}

#define NO_EVENTS "not provided: this FMU has no events (hasEventMode is false)"
#define NO_CLOCKS "not provided: this FMU has no clocks"
#define NO_ME "not provided: this FMU is for co-simulation only"

/* ------------------------------------------------------------------------ */
/* inquire version, logging, instances                                       */
/* ------------------------------------------------------------------------ */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    return st3(epw2_SetDebugLogging((fmi2Component)instance, loggingOn ? fmi2True : fmi2False,
                                    nCategories, categories));
}

/* Say why an instantiation is refused through the host's logger (there is
 * no instance yet). */
static void say3(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *fn,
                 const char *why)
{
    char buf[MSG_LEN];
    if (!log) return;
    snprintf(buf, sizeof buf, "%s: %s", fn, why);
    log(env, fmi3Error, CATEGORIES[2], buf);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    say3(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange", NO_ME);
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    say3(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution", NO_ME);
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    epw_instantiate_args opt;
    fmi2CallbackFunctions cb;
    Logger3 *g;
    Instance *in;
    (void)visible; (void)earlyReturnAllowed;        /* the FMU never returns early */
    (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (eventModeUsed) {
        say3(instanceEnvironment, logMessage, FN_INSTANTIATE, "eventModeUsed = true is not "
             "supported (the FMU has no events: hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        say3(instanceEnvironment, logMessage, FN_INSTANTIATE, "requiredIntermediateVariables "
             "are not supported (providesIntermediateUpdate is false)");
        return NULL;
    }
    /* FMI 3.0 allows logMessage NULL (nothing is logged); the rules' "no
       logger" case does not apply */
    g = (Logger3 *)calloc(1, sizeof *g);
    if (!g) return NULL;
    g->env = instanceEnvironment;
    g->log = logMessage;
    memset(&cb, 0, sizeof cb);
    cb.logger = log_adapter;
    cb.componentEnvironment = g;
    memset(&opt, 0, sizeof opt);
    opt.fn = FN_INSTANTIATE;
    opt.std = "FMI 3.0";
    opt.loc_name = "resourcePath";
    opt.plain_path = 1;
    in = new_instance(&opt, instanceName, fmi2CoSimulation, instantiationToken, resourcePath, &cb,
                      loggingOn ? fmi2True : fmi2False);
    if (!in) free(g);
    return (fmi3Instance)in;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    Instance *in = as_instance((fmi2Component)instance);
    Logger3 *g;
    if (!in) return;
    g = (Logger3 *)in->cb.componentEnvironment;
    free_instance(in);
    free(g);
}

/* ------------------------------------------------------------------------ */
/* the phases                                                                */
/* ------------------------------------------------------------------------ */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    fmi2Status st;
    BEGIN3("fmi3EnterInitializationMode");
    NEED3(in->phase == PH_INSTANTIATED, "%s: not allowed now (the instance is %s)", FN,
         phase_name(in->phase));
    st = epw2_SetupExperiment((fmi2Component)in, toleranceDefined ? fmi2True : fmi2False,
                              tolerance, startTime,
                              stopTimeDefined ? fmi2True : fmi2False, stopTime);
    if (st != fmi2OK) return st3(st);
    return st3(epw2_EnterInitializationMode((fmi2Component)in));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return st3(epw2_ExitInitializationMode((fmi2Component)instance));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return refuse(instance, "fmi3EnterEventMode", NO_EVENTS);
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    return st3(epw2_Terminate((fmi2Component)instance));
}

fmi3Status fmi3Reset(fmi3Instance instance) { return st3(epw2_Reset((fmi2Component)instance)); }

/* ------------------------------------------------------------------------ */
/* get and set                                                               */
/* ------------------------------------------------------------------------ */

/* Every variable of this FMU is a scalar: nValues must be nValueReferences. */
static int scalars(fmi3Instance instance, const char *fn, size_t nvr, size_t nValues)
{
    Instance *in = as_instance((fmi2Component)instance);
    if (!in) return 0;
    if (nvr != nValues) {
        say(in, fmi2Error, "%s: nValues = %lu is not nValueReferences = %lu (every variable of "
            "this FMU is a scalar)", fn, (unsigned long)nValues, (unsigned long)nvr);
        return 0;
    }
    return 1;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    if (!scalars(instance, "fmi3GetFloat64", nValueReferences, nValues)) return fmi3Error;
    return st3(epw2_GetReal((fmi2Component)instance, valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    if (!scalars(instance, "fmi3SetFloat64", nValueReferences, nValues)) return fmi3Error;
    return st3(epw2_SetReal((fmi2Component)instance, valueReferences, nValueReferences, values));
}

/* fmi2Integer is int: the same as fmi3Int32 on every platform this FMU is built for */
typedef char int32_is_int[sizeof(fmi2Integer) == sizeof(fmi3Int32) ? 1 : -1];

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    if (!scalars(instance, "fmi3GetInt32", nValueReferences, nValues)) return fmi3Error;
    return st3(epw2_GetInteger((fmi2Component)instance, valueReferences, nValueReferences,
                               (fmi2Integer *)values));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    if (!scalars(instance, "fmi3SetInt32", nValueReferences, nValues)) return fmi3Error;
    return st3(epw2_SetInteger((fmi2Component)instance, valueReferences, nValueReferences,
                               (const fmi2Integer *)values));
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    fmi2Boolean buf[BOOL_CHUNK];
    size_t k, j, n;
    fmi2Status st, worst = fmi2OK;
    if (!scalars(instance, "fmi3GetBoolean", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    if (!valueReferences || !values)     /* the model part says so */
        return st3(epw2_GetBoolean((fmi2Component)instance, valueReferences, nValueReferences,
                                   NULL));
    for (k = 0; k < nValueReferences; k += n) {
        n = nValueReferences - k < BOOL_CHUNK ? nValueReferences - k : BOOL_CHUNK;
        st = epw2_GetBoolean((fmi2Component)instance, valueReferences + k, n, buf);
        for (j = 0; j < n; j++) values[k + j] = buf[j] != fmi2False;
        if (st > worst) worst = st;
        if (st >= fmi2Error) break;
    }
    return st3(worst);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    fmi2Boolean buf[BOOL_CHUNK];
    size_t k, j, n;
    fmi2Status st;
    if (!scalars(instance, "fmi3SetBoolean", nValueReferences, nValues)) return fmi3Error;
    if (nValueReferences == 0) return fmi3OK;
    if (!valueReferences || !values)
        return st3(epw2_SetBoolean((fmi2Component)instance, valueReferences, nValueReferences,
                                   NULL));
    /* Boolean variables are fixed parameters only: nothing is stored, so a
       chunk at a time refuses the same values as one call */
    for (k = 0; k < nValueReferences; k += n) {
        n = nValueReferences - k < BOOL_CHUNK ? nValueReferences - k : BOOL_CHUNK;
        for (j = 0; j < n; j++) buf[j] = values[k + j] ? fmi2True : fmi2False;
        st = epw2_SetBoolean((fmi2Component)instance, valueReferences + k, n, buf);
        if (st != fmi2OK) return st3(st);
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, fmi3String values[], size_t nValues)
{
    if (!scalars(instance, "fmi3GetString", nValueReferences, nValues)) return fmi3Error;
    return st3(epw2_GetString((fmi2Component)instance, valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const fmi3String values[], size_t nValues)
{
    if (!scalars(instance, "fmi3SetString", nValueReferences, nValues)) return fmi3Error;
    return st3(epw2_SetString((fmi2Component)instance, valueReferences, nValueReferences, values));
}

/* A type this FMU has no variable of: nothing to get or set. */
static fmi3Status no_type(fmi3Instance instance, const char *fn, const char *type,
                          const fmi3ValueReference vr[], size_t nvr)
{
    Instance *in = as_instance((fmi2Component)instance);
    const epw_var *v;
    int t = 0;
    if (!in) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    v = vr ? find_any(in, vr[0], &t) : NULL;
    if (v)
        say(in, fmi2Error, "%s: this FMU has no %s variables (value reference %u, %s, is %s)",
            fn, type, vr[0], v->name, type_name(t));
    else
        say(in, fmi2Error, "%s: this FMU has no %s variables (its variables are Float64, Int32, "
            "Boolean and String)", fn, type);
    return fmi3Error;
}

#define NO_TYPE_GET(T, CT)                                                                     \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],  \
                          size_t nValueReferences, CT values[], size_t nValues)               \
    {                                                                                          \
        (void)values; (void)nValues;                                                           \
        return no_type(instance, "fmi3Get" #T, #T, valueReferences, nValueReferences);         \
    }                                                                                          \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],  \
                          size_t nValueReferences, const CT values[], size_t nValues)         \
    {                                                                                          \
        (void)values; (void)nValues;                                                           \
        return no_type(instance, "fmi3Set" #T, #T, valueReferences, nValueReferences);         \
    }

NO_TYPE_GET(Float32, fmi3Float32)
NO_TYPE_GET(Int8, fmi3Int8)
NO_TYPE_GET(UInt8, fmi3UInt8)
NO_TYPE_GET(Int16, fmi3Int16)
NO_TYPE_GET(UInt16, fmi3UInt16)
NO_TYPE_GET(UInt32, fmi3UInt32)
NO_TYPE_GET(Int64, fmi3Int64)
NO_TYPE_GET(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return no_type(instance, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return no_type(instance, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return refuse(instance, "fmi3GetClock", NO_CLOCKS);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    return refuse(instance, "fmi3SetClock", NO_CLOCKS);
}

/* ------------------------------------------------------------------------ */
/* dependencies and derivatives: not provided                                */
/* ------------------------------------------------------------------------ */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    return refuse(instance, "fmi3GetNumberOfVariableDependencies", "not provided (the "
                  "modelDescription's ModelStructure lists the outputs and initial unknowns)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return refuse(instance, "fmi3GetVariableDependencies", "not provided (the "
                  "modelDescription's ModelStructure lists the outputs and initial unknowns)");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return refuse(instance, "fmi3GetDirectionalDerivative", "not provided "
                  "(providesDirectionalDerivatives is false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return refuse(instance, "fmi3GetAdjointDerivative", "not provided "
                  "(providesAdjointDerivatives is false)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return refuse(instance, "fmi3GetOutputDerivatives", "not provided "
                  "(maxOutputDerivativeOrder is 0)");
}

/* ------------------------------------------------------------------------ */
/* FMU state: the FMI 2.0 layer's, the same bytes                            */
/* ------------------------------------------------------------------------ */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return st3(epw2_GetFMUstate((fmi2Component)instance, (fmi2FMUstate *)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    return st3(epw2_SetFMUstate((fmi2Component)instance, (fmi2FMUstate)FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    return st3(epw2_FreeFMUstate((fmi2Component)instance, (fmi2FMUstate *)FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    return st3(epw2_SerializedFMUstateSize((fmi2Component)instance, (fmi2FMUstate)FMUState,
                                           size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    return st3(epw2_SerializeFMUstate((fmi2Component)instance, (fmi2FMUstate)FMUState,
                                      (fmi2Byte *)serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    return st3(epw2_DeSerializeFMUstate((fmi2Component)instance,
                                        (const fmi2Byte *)serializedState, size,
                                        (fmi2FMUstate *)FMUState));
}

/* ------------------------------------------------------------------------ */
/* configuration mode, clocks, events, Model Exchange: not provided          */
/* ------------------------------------------------------------------------ */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return refuse(instance, "fmi3EnterConfigurationMode", "not provided: this FMU has no "
                  "structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return refuse(instance, "fmi3ExitConfigurationMode", "not provided: this FMU has no "
                  "structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return refuse(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    (void)qualifiers;
    return refuse(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return refuse(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return refuse(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return refuse(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return refuse(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return refuse(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return refuse(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return refuse(instance, "fmi3EvaluateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return refuse(instance, "fmi3UpdateDiscreteStates", NO_EVENTS);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return refuse(instance, "fmi3EnterContinuousTimeMode", NO_ME);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return refuse(instance, "fmi3CompletedIntegratorStep", NO_ME);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return refuse(instance, "fmi3SetTime", NO_ME);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return refuse(instance, "fmi3SetContinuousStates", NO_ME);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    return refuse(instance, "fmi3GetContinuousStateDerivatives", NO_ME);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    return refuse(instance, "fmi3GetEventIndicators", NO_ME);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    return refuse(instance, "fmi3GetContinuousStates", NO_ME);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    return refuse(instance, "fmi3GetNominalsOfContinuousStates", NO_ME);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    return refuse(instance, "fmi3GetNumberOfEventIndicators", NO_ME);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    return refuse(instance, "fmi3GetNumberOfContinuousStates", NO_ME);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return refuse(instance, "fmi3ActivateModelPartition", "not provided: this FMU is for "
                  "co-simulation only (no Scheduled Execution)");
}

/* ------------------------------------------------------------------------ */
/* stepping                                                                  */
/* ------------------------------------------------------------------------ */

/* Without Event Mode the instance is in Step Mode from
 * fmi3ExitInitializationMode on: fmi3EnterStepMode changes nothing then. */
fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    BEGIN3("fmi3EnterStepMode");
    NEED3(in->phase == PH_STEPPING, "%s: not allowed now (the instance is %s; without Event Mode "
         "it is in Step Mode from fmi3ExitInitializationMode on)", FN, phase_name(in->phase));
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    fmi2Status st;
    BEGIN3("fmi3DoStep");
    NEED3(eventHandlingNeeded && terminateSimulation && earlyReturn && lastSuccessfulTime,
         "%s: eventHandlingNeeded, terminateSimulation, earlyReturn or lastSuccessfulTime is "
         "NULL", FN);
    *eventHandlingNeeded = false;    /* no events */
    *terminateSimulation = false;    /* the FMU never asks to end the simulation */
    *earlyReturn = false;            /* a step is done whole or not at all */
    st = epw2_DoStep((fmi2Component)in, currentCommunicationPoint, communicationStepSize,
                     noSetFMUStatePriorToCurrentPoint ? fmi2True : fmi2False);
    /* the end of the step, or (a discarded or refused step: the state is
       unchanged) the time it started from */
    *lastSuccessfulTime = epw_core_time(in->core);
    return st3(st);
}

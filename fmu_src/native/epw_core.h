/*
 * EnginePylonWing native runtime: the numerical core (no FMI in here).
 *
 * Contract between the core (epw_core.c) and the FMI 2.0 layer
 * (epw_fmi2.c).  C99, libc and libm only, no global mutable state: every
 * function works on the objects handed to it, so any number of instances
 * may live in one process.
 *
 * The model ("blob") is written at export by epw_mmae.native_blob.model_blob
 * (Python) and read here by epw_model_parse: a checked binary layout (magic,
 * version, dimensions, CRC-32) holding the continuous state space at the
 * export (reference) mount
 *
 *     x' = A x + B u,   y = C x + D u,   u_j = w_src(j)(t - tau_j),
 *
 * the affine mount terms (A(p) = A(p_ref) + E diag(dp[col]) F^T, the same
 * for C with Ec; see epw_mmae.statespace.MountTerms), and the FMU's
 * variable table.  The stepping method is the one of
 * epw_mmae.stepping.DiscreteStepper (exact zero-order hold per step size,
 * cached; the time-stamped input history; the low-rank mount correction with
 * REL_CHANGE_MAX / SETTLE_STEPS re-discretisation).
 *
 * Status codes: EPW_OK, EPW_WARNING, EPW_DISCARD (the step was refused, the
 * core's state is unchanged), EPW_ERROR (the call failed, the state is
 * unchanged).  Functions that can fail write a one-line message (no
 * newline, NUL-terminated, truncated to msglen) into msg.
 */
#ifndef EPW_CORE_H
#define EPW_CORE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

enum { EPW_OK = 0, EPW_WARNING = 1, EPW_DISCARD = 2, EPW_ERROR = 3 };

/* Discretisations a core keeps (DiscreteStepper's cache_size): a bounded LRU
   keyed on (reference mount, step size); each entry's arrays have a fixed
   size for a model, about 8 (n (n + n_u) + 2 n R) bytes.  A step at a kept
   pair is a plain step, a step at another one computes a matrix exponential.
   A compile-time option (-DEPW_CACHE_ENTRIES=N, N >= 1; tests build N = 1). */
#ifndef EPW_CACHE_ENTRIES
#define EPW_CACHE_ENTRIES 16
#endif

/* kinds of FMU variables in the model's variable table */
enum {
    EPW_VAR_INPUT_PHYS = 1,   /* input: physical input `index` (gust.w_y, runway.h_nose, ...) */
    EPW_VAR_INPUT_MOUNT = 2,  /* input: mount parameter `index` (MountTerms.names order) */
    EPW_VAR_OUTPUT = 3,       /* output: row `index` of C, D */
    EPW_VAR_FIXED = 4,        /* parameter fixed at export: value `start` */
    EPW_VAR_CALCULATED = 5    /* calculated parameter (modes[k].f/.zeta at export): value `start` */
};
/* FMI types of a variable */
enum { EPW_TYPE_REAL = 0, EPW_TYPE_INTEGER = 1, EPW_TYPE_BOOLEAN = 2, EPW_TYPE_STRING = 3 };

typedef struct {
    const char *name;     /* the FMU variable's name, e.g. "outer.d_d4" */
    unsigned vr;          /* value reference (unique per FMI type) */
    int kind;             /* EPW_VAR_* */
    int type;             /* EPW_TYPE_* */
    int index;            /* see kind; -1 for FIXED/CALCULATED */
    double start;         /* start value (Real/Integer/Boolean as double) */
    double lo, hi;        /* allowed range of inputs (lo <= v <= hi), -inf/inf if none */
    const char *sstart;   /* start value of a String variable, else NULL */
} epw_var;

typedef struct epw_model epw_model;   /* immutable once parsed; may be shared by instances */
typedef struct epw_core epw_core;     /* one instance's stepper */

/* Parse and check a model blob (copied: the caller may free blob after). */
int epw_model_parse(const void *blob, size_t len, epw_model **out, char *msg, size_t msglen);
void epw_model_free(epw_model *m);

size_t epw_model_n_states(const epw_model *m);
size_t epw_model_n_phys(const epw_model *m);     /* physical inputs */
size_t epw_model_n_mount(const epw_model *m);    /* mount parameters */
size_t epw_model_n_outputs(const epw_model *m);  /* rows of C */
size_t epw_model_n_vars(const epw_model *m);
const epw_var *epw_model_var(const epw_model *m, size_t i);
/* the variable of FMI type `type` with value reference vr, NULL if none */
const epw_var *epw_model_find(const epw_model *m, int type, unsigned vr);
/* the export's description (aircraft, V, rho, on_ground, ...) and fingerprint (hex SHA-256) */
const char *epw_model_description(const epw_model *m);
const char *epw_model_fingerprint(const epw_model *m);
/* added by the core: the name of physical input i / mount parameter i (the
   blob's order, as indexed by EPW_VAR_INPUT_PHYS / EPW_VAR_INPUT_MOUNT), NULL
   if i is out of range */
const char *epw_model_physical_input(const epw_model *m, size_t i);
const char *epw_model_mount_name(const epw_model *m, size_t i);

/* A stepper at rest at t0 with the reference mount.  NULL on out of memory. */
epw_core *epw_core_new(const epw_model *m, double t0);
void epw_core_free(epw_core *c);
void epw_core_reset(epw_core *c, double t0);   /* at rest, reference mount, history cleared */
/* core: "reference mount" is the export's (p = p_ref = the blob's p_ref), the
   step and re-discretisation counters are zero again; the cache of
   discretisations stays (it is keyed on the reference mount and step size). */

/* The mount parameter vector (n_mount values, MountTerms.names order; the
   caller has checked them: finite, in range).  Takes effect from the next step. */
void epw_core_set_mount(epw_core *c, const double *p);

/* Advance over [t, t+h] with the physical inputs u_phys (n_phys values,
   finite, checked by the caller) held.  EPW_DISCARD when the step would
   make the state non-finite (state unchanged); EPW_ERROR for h not finite
   or <= 0, or out of memory for a new step size (state unchanged). */
int epw_core_step(epw_core *c, const double *u_phys, double h, char *msg, size_t msglen);
/* core: "state unchanged" includes the reference mount: an exact
   re-discretisation due in a refused step is taken again with the next one
   (to the same numbers).  As in DiscreteStepper, a compaction of old history
   rows that made room for the refused step's row stays (it does not change
   what the history means). */

/* y[i] = row rows[i] of C(p) x(t) + D u(t) with u_phys the physical inputs at t. */
void epw_core_outputs(epw_core *c, const double *u_phys, const int *rows, size_t nrows, double *y);

double epw_core_time(const epw_core *c);
size_t epw_core_n_steps(const epw_core *c);
size_t epw_core_n_rediscretisations(const epw_core *c);
/* added by the core: discretisations computed (cache misses) since creation */
size_t epw_core_n_discretisations(const epw_core *c);
/* added by the core: the state vector x (n_states values; in the system's own
   coordinates also while the core steps in modal ones) */
void epw_core_get_x(const epw_core *c, double *x);
/* 1 while the core steps in the modal coordinates of the blob's modal form
   (the export mount, every step size so far passing the check), else 0 */
int epw_core_modal(const epw_core *c);

/* What the last epw_core_step computed beyond a plain step (issue 19, item
   5): 0, or bits of EPW_WORK_STEP_SIZE (a discretisation at a step size new
   for the reference mount: a matrix exponential) and EPW_WORK_MOUNT (a mount
   change: the exact discretisation at the new mount, or the hold integrals of
   the mount correction at this step size).  *seconds (if not NULL): the
   time that work took by C clock() (processor time; the wall time on
   Windows), 0 for a plain step. */
enum { EPW_WORK_STEP_SIZE = 1, EPW_WORK_MOUNT = 2 };
int epw_core_last_work(const epw_core *c, double *seconds);
/* hold integrals of the mount correction computed (cache misses) since creation */
size_t epw_core_n_hold_integrals(const epw_core *c);
/* Discretise for steps of h at the reference mount now (cached as a step
   would): e.g. in the initialisation, so that the first step at h is a plain
   one.  Changes nothing else; the same numbers as when the step computes it.
   EPW_ERROR for h not finite or <= 0, or out of memory. */
int epw_core_prepare(epw_core *c, double h, char *msg, size_t msglen);

/* The complete state (time, x, mount, reference mount, history, counters)
   as bytes in a checked layout (magic, version, model fingerprint, lengths,
   CRC-32).  state_size is exact for the current state; state_save writes
   that many bytes and returns EPW_ERROR if len is smaller.  state_load
   checks everything (layout, checksum, fingerprint, every value finite and
   in range) before it changes anything: on EPW_ERROR the core is unchanged. */
size_t epw_core_state_size(const epw_core *c);
int epw_core_state_save(const epw_core *c, void *buf, size_t len);
int epw_core_state_load(epw_core *c, const void *buf, size_t len, char *msg, size_t msglen);

#ifdef __cplusplus
}
#endif
#endif

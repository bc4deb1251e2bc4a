/*
 * EnginePylonWing native runtime: the numerical core (see epw_core.h).
 *
 * C99, libc and libm only; no global mutable state (the only static data are
 * constant tables), so any number of models and cores may live in one
 * process.  Memory is allocated at model parse, at core creation, and when a
 * discretisation is computed (the first step of a new step size, an exact
 * re-discretisation at a new mount, the first correction step at a step
 * size); the cache of discretisations is bounded (CACHE_ENTRIES).  A plain
 * step allocates nothing.
 *
 * The method is the one of epw_mmae.stepping.DiscreteStepper in its dense
 * form, mirrored statement by statement where the order of operations
 * matters for round-off:
 *
 *   - exact zero-order hold per step size: [Phi | Gamma] = top rows of
 *     expm([[A h, B h], [0, 0]]) (scipy.signal.cont2discrete, "zoh"), and the
 *     hold integrals Psi0 E = h phi1(A h) E, Psi1 E = h phi2(A h) E from
 *     expm([[A h, E h, 0], [0, 0, I], [0, 0, 0]]) (stepping._hold_integrals);
 *   - the matrix exponential by scaling and squaring with Pade approximants
 *     of degree 3, 5, 7, 9 or 13 (Higham 2005, "The scaling and squaring
 *     method for the matrix exponential revisited", SIAM J. Matrix Anal.
 *     Appl. 26(4):1179-1193), with the degree and the number of squarings
 *     chosen from ||A^k||^(1/k) as in Al-Mohy & Higham 2009, "A new scaling
 *     and squaring algorithm for the matrix exponential", SIAM J. Matrix
 *     Anal. Appl. 31(3):970-989, Algorithm 5.1 -- the algorithm of
 *     scipy.linalg.expm, the Python side's truth.  Why not the 2005 choice
 *     s = ceil(log2(||A||_1 / theta13)): in flight ||A h|| is about 5e5 (stiff
 *     bonds) while |lambda h| <= 1e2, so it squares 18 times instead of 7 and
 *     the round-off of the extra squarings reaches 1e-8 of the outputs'
 *     peaks (measured against scipy); with the 2009 choice the outputs agree
 *     to about 2e-11 (tests/test_native_core.py).  Not mirrored from scipy:
 *     its exact recomputation of the diagonal of triangular matrices while
 *     squaring (our augmented matrices are not triangular unless A is), and
 *     its norm estimates for matrices of order >= 400 (computed exactly
 *     here; the number of squarings may then differ by one, accurate either
 *     way but no longer equal to round-off);
 *   - the input history (stepping.InputHistory): time-stamped held inputs,
 *     running integrals, the same drop and merge policy and bound;
 *   - the delayed channels: window averages of the delayed held signal over
 *     each step, by the window formula on runs of equal steps (the map S of
 *     DiscreteStepper; here applied as u_j = (1-r_j) w[N-m_j] + r_j w[N-m_j-1]
 *     and then Gamma u, which is G = Gamma S to round-off) and by the
 *     running integrals otherwise;
 *   - the live mount: A(p) = A(p_ref) + E diag(dp) F^T as an input to the
 *     reference system, linear over the step and solved implicitly for the
 *     changed columns, with the exact re-discretisation when a parameter
 *     moved more than REL_CHANGE_MAX from its reference value or a change was
 *     held SETTLE_STEPS steps (DiscreteStepper.step, _correction,
 *     _rediscretise).  A(p) and C(p) of a new reference are assembled here
 *     from the export's A, C, E, F, Ec.
 *
 * Dense products are written as loops over contiguous, zero-padded rows
 * (row strides a multiple of 4 doubles) with four independent partial sums
 * or four-wide updates, which GCC vectorises at -O2 without reassociating
 * anything.
 */
#include "epw_core.h"

#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* the byte layouts assume IEEE 754 binary64 doubles */
typedef char epw_check_double[(sizeof(double) == 8 && DBL_MANT_DIG == 53) ? 1 : -1];
/* index arrays are kept in double-sized slots of the exponential's workspace */
typedef char epw_check_size_t[sizeof(size_t) <= sizeof(double) ? 1 : -1];

/* ---- constants of epw_mmae.stepping (keep in step with it) ---- */
#define KEY_REL 1e-9          /* step sizes equal to this relative precision share a discretisation */
#define SNAP_TOL 1e-9         /* time alignments within this fraction of a step are snapped */
#define HISTORY_ROWS 16384    /* held input rows kept at most */
#define HISTORY_CAP0 64       /* InputHistory's initial capacity (its growth policy is mirrored) */
#define REL_CHANGE_MAX 0.25   /* largest relative mount change stepped by the correction */
#define SETTLE_STEPS 32       /* a change held this many steps is discretised exactly */
#define CACHE_ENTRIES EPW_CACHE_ENTRIES   /* discretisations kept (epw_core.h) */

/* ---- limits and codes of epw_mmae.native_blob (keep in step with it) ---- */
#define BLOB_HEADER 128u
#define BLOB_VERSION 1u
#define MAX_STATES 4096u
#define MAX_CHANNELS 4096u
#define MAX_OUTPUTS 65536u
#define MAX_PHYS 256u
#define MAX_MOUNT 4096u
#define MAX_COLS 4096u
#define MAX_VARS (1u << 20)
#define MAX_STRING 65535u
#define MAX_DESCRIPTION (1u << 20)
#define MAX_BLOB_BYTES (1u << 29)
#define NO_STRING 0xFFFFFFFFu
#define FLAG_TERMS 1u
#define FLAG_MODAL 2u         /* the blob carries the modal form of A at the export mount */

/* ---- the state layout (see epw_core_state_save) ---- */
#define STATE_VERSION 2u
#define STATE_HEADER 160u

/* ======================================================================== */
/* small helpers                                                            */
/* ======================================================================== */

static void set_msg(char *msg, size_t msglen, const char *fmt, ...)
{
    va_list ap;
    if (!msg || !msglen)
        return;
    va_start(ap, fmt);
    vsnprintf(msg, msglen, fmt, ap);
    va_end(ap);
}

static size_t pad4(size_t k) { return (k + 3u) & ~(size_t)3u; }

static uint32_t get_u32(const unsigned char *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint64_t get_u64(const unsigned char *p)
{
    return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32);
}

static double get_f64(const unsigned char *p)
{
    uint64_t u = get_u64(p);
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

static void put_u32(unsigned char *p, uint32_t v)
{
    p[0] = (unsigned char)(v & 0xFFu);
    p[1] = (unsigned char)((v >> 8) & 0xFFu);
    p[2] = (unsigned char)((v >> 16) & 0xFFu);
    p[3] = (unsigned char)((v >> 24) & 0xFFu);
}

static void put_u64(unsigned char *p, uint64_t v)
{
    put_u32(p, (uint32_t)(v & 0xFFFFFFFFu));
    put_u32(p + 4, (uint32_t)(v >> 32));
}

static void put_f64(unsigned char *p, double d)
{
    uint64_t u;
    memcpy(&u, &d, sizeof u);
    put_u64(p, u);
}

/* CRC-32 of zlib / IEEE 802.3 (reflected polynomial 0xEDB88320), four bits
   at a time from a constant 16-entry table. */
static uint32_t crc32_bytes(const unsigned char *p, size_t len)
{
    static const uint32_t tab[16] = {
        0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu, 0x76DC4190u, 0x6B6B51F4u,
        0x4DB26158u, 0x5005713Cu, 0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu,
        0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu};
    uint32_t crc = 0xFFFFFFFFu;
    size_t i;
    for (i = 0; i < len; i++) {
        crc ^= p[i];
        crc = (crc >> 4) ^ tab[crc & 15u];
        crc = (crc >> 4) ^ tab[crc & 15u];
    }
    return crc ^ 0xFFFFFFFFu;
}

/* strict UTF-8 (as Python's decode): no overlong forms, no surrogates, <= U+10FFFF */
static int utf8_ok(const unsigned char *s, size_t len)
{
    size_t i = 0;
    while (i < len) {
        unsigned c = s[i];
        size_t k, extra;
        unsigned long cp;
        if (c < 0x80u) {
            i++;
            continue;
        }
        if (c >= 0xC2u && c <= 0xDFu) {
            extra = 1;
            cp = c & 0x1Fu;
        } else if (c >= 0xE0u && c <= 0xEFu) {
            extra = 2;
            cp = c & 0x0Fu;
        } else if (c >= 0xF0u && c <= 0xF4u) {
            extra = 3;
            cp = c & 0x07u;
        } else {
            return 0;
        }
        if (extra > len - 1 - i)          /* the sequence runs past the end */
            return 0;
        for (k = 1; k <= extra; k++) {
            unsigned d = s[i + k];
            if ((d & 0xC0u) != 0x80u)
                return 0;
            cp = (cp << 6) | (d & 0x3Fu);
        }
        if ((extra == 2 && cp < 0x800ul) || (extra == 3 && (cp < 0x10000ul || cp > 0x10FFFFul)) ||
            (cp >= 0xD800ul && cp <= 0xDFFFul))
            return 0;
        i += extra + 1;
    }
    return 1;
}

/* ---- dense kernels ---- */

/* sum_i a[i] b[i] over k4 values (k4 % 4 == 0), four partial sums */
static double dot4(const double *restrict a, const double *restrict b, size_t k4)
{
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    size_t i;
    for (i = 0; i < k4; i += 4) {
        s0 += a[i] * b[i];
        s1 += a[i + 1] * b[i + 1];
        s2 += a[i + 2] * b[i + 2];
        s3 += a[i + 3] * b[i + 3];
    }
    return (s0 + s1) + (s2 + s3);
}

/* sum_i a[i] b[i] over any k */
static double dot_n(const double *restrict a, const double *restrict b, size_t k)
{
    size_t k4 = k & ~(size_t)3u, i;
    double s = dot4(a, b, k4);
    for (i = k4; i < k; i++)
        s += a[i] * b[i];
    return s;
}

/*
 * out[i] = row i of M (row stride ld, ld % 4 == 0) . z, for i < n: the step's
 * product [Phi | Gamma] [x; u].  The same four partial sums per row as dot4,
 * so every variant gives the same bits (ISO C: no contraction into fused
 * multiply-adds).  The product is most of a plain step.
 *
 * Rows 4g .. 4g+3 are summed over the columns jlo[g] .. jhi[g] - 1 only
 * (multiples of 4, from disc_col_ranges): outside them the four rows are
 * exact zeros (the gust states' rows: nothing but their own strip's gust
 * drives them, so A is block triangular and Phi with it), whose products
 * would add +-0 to each partial sum.  Skipping them leaves every sum's bits
 * as they were for a finite z, and a quarter of the example's product.
 */
static void rows_dot4_1(const double *restrict M, size_t ld, const double *restrict z,
                        double *restrict out, size_t n, const size_t *jlo, const size_t *jhi)
{
    size_t i, j;
    for (i = 0; i < n; i++) {
        const double *a = M + i * ld;
        double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
        for (j = jlo[i / 4]; j < jhi[i / 4]; j += 4) {
            s0 += a[j] * z[j];
            s1 += a[j + 1] * z[j + 1];
            s2 += a[j + 2] * z[j + 2];
            s3 += a[j + 3] * z[j + 3];
        }
        out[i] = (s0 + s1) + (s2 + s3);
    }
}

/*
 * Where GCC can make an AVX2 variant chosen at run time (x86-64 Linux), the
 * product takes four rows at once: one row's four sums are one vector
 * register, a single chain of additions that waits on the adder's latency
 * every iteration; four rows are four independent chains, and z is loaded
 * once for them.  Each row's sums are still taken over j in the same order,
 * so the bits are those of rows_dot4_1 (tests/test_native_core.py compares
 * the build without variants, EPW_NO_CLONES).  Measured on a 2-core AMD EPYC
 * (issue 23): the 180 x 204 product of the example 7.5 -> 3.8 us.  The
 * baseline SSE2 code keeps one row at a time: GCC 12 keeps the four-row
 * sums in memory there, and it is slower than one row.
 */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) \
    && !defined(EPW_NO_CLONES)
#define EPW_ROWS4_AVX2 1
__attribute__((target("avx2")))
static void rows_dot4_4(const double *restrict M, size_t ld, const double *restrict z,
                        double *restrict out, size_t n, const size_t *jlo, const size_t *jhi)
{
    size_t i, j, q;
    for (i = 0; i + 4 <= n; i += 4) {
        const double *a0 = M + i * ld, *a1 = a0 + ld, *a2 = a1 + ld, *a3 = a2 + ld;
        double s0[4] = {0.0, 0.0, 0.0, 0.0}, s1[4] = {0.0, 0.0, 0.0, 0.0};
        double s2[4] = {0.0, 0.0, 0.0, 0.0}, s3[4] = {0.0, 0.0, 0.0, 0.0};
        for (j = jlo[i / 4]; j < jhi[i / 4]; j += 4) {
            for (q = 0; q < 4; q++) {
                double zq = z[j + q];
                s0[q] += a0[j + q] * zq;
                s1[q] += a1[j + q] * zq;
                s2[q] += a2[j + q] * zq;
                s3[q] += a3[j + q] * zq;
            }
        }
        out[i] = (s0[0] + s0[1]) + (s0[2] + s0[3]);
        out[i + 1] = (s1[0] + s1[1]) + (s1[2] + s1[3]);
        out[i + 2] = (s2[0] + s2[1]) + (s2[2] + s2[3]);
        out[i + 3] = (s3[0] + s3[1]) + (s3[2] + s3[3]);
    }
    if (i < n)
        rows_dot4_1(M + i * ld, ld, z, out + i, n - i, jlo + i / 4, jhi + i / 4);
}
#endif

static void rows_dot4(const double *restrict M, size_t ld, const double *restrict z,
                      double *restrict out, size_t n, const size_t *jlo, const size_t *jhi)
{
#ifdef EPW_ROWS4_AVX2
    if (__builtin_cpu_supports("avx2")) {
        rows_dot4_4(M, ld, z, out, n, jlo, jhi);
        return;
    }
#endif
    rows_dot4_1(M, ld, z, out, n, jlo, jhi);
}

/*
 * The column range of each group of 4 rows of M (n x ld, ld % 4 == 0) for
 * rows_dot4: jlo[g] the first column with a nonzero in rows 4g .. 4g+3
 * rounded down to a multiple of 4, jhi[g] one past the last rounded up
 * (0, 0 for a group of zero rows).  Exact zeros only: a structure, never a
 * small value.  EPW_FULL_ROWS (a test build) takes every row over all ld
 * columns, the product as it was before the ranges.
 */
static void disc_col_ranges(const double *M, size_t ld, size_t n, size_t *jlo, size_t *jhi)
{
    size_t g, i, j;
    for (g = 0; 4 * g < n; g++) {
        size_t lo = ld, hi = 0;
#ifdef EPW_FULL_ROWS
        jlo[g] = 0;
        jhi[g] = ld;
        continue;
#endif
        for (i = 4 * g; i < n && i < 4 * g + 4; i++) {
            const double *a = M + i * ld;
            for (j = 0; j < lo && a[j] == 0.0; j++)
                ;
            if (j < lo)
                lo = j;
            for (j = ld; j > hi && a[j - 1] == 0.0; j--)
                ;
            if (j > hi)
                hi = j;
        }
        if (hi <= lo) {
            jlo[g] = jhi[g] = 0;
        } else {
            jlo[g] = lo & ~(size_t)3u;
            jhi[g] = pad4(hi);
        }
    }
}

/* y += a x over k4 values (k4 % 4 == 0) */
static void axpy4(double a, const double *restrict x, double *restrict y, size_t k4)
{
    size_t i;
    for (i = 0; i < k4; i += 4) {
        y[i] += a * x[i];
        y[i + 1] += a * x[i + 1];
        y[i + 2] += a * x[i + 2];
        y[i + 3] += a * x[i + 3];
    }
}

/*
 * C = A B for k x k matrices with row stride ld (ld % 4 == 0, the columns
 * k .. ld-1 zero); C must not overlap A or B; idx: room for k indices.
 * Blocks of 4 x 8 of C (and 4 x 4 for the last four columns where ld % 8 ==
 * 4) are accumulated in 32 (16) local sums over the inner dimension: 8 AVX2
 * registers of four doubles, enough independent additions to hide their
 * latency.  Inner indices l are skipped where row l of B is zero (the powers
 * of the augmented matrices have only their first n rows) or the 4 values of
 * A are (its zero rows, the zero/identity block of q' = q-dot in A): adding
 * exact zeros would not change the sums.
 * The products are most of a new discretisation (a matrix exponential: a
 * step size or a mount not seen before, issue 19), so where rows_dot4 gets an
 * AVX2 variant this does too.  Every sum c_ij is taken over l in the same
 * order whatever the blocking and the variant (ISO C: no contraction), so
 * all of them give the same bits as the 4 x 4 SSE2 kernel this replaced; the
 * AVX2 4 x 8 one makes a new discretisation of the example about 40 % cheaper
 * (17 against 28 ms, measured with benchmarks/bench_worst_step.py's model).
 */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) \
    && !defined(EPW_NO_CLONES)
__attribute__((target_clones("avx2", "default")))
#endif
static void matmul(size_t k, size_t ld, const double *restrict A, const double *restrict B,
                   double *restrict C, size_t *restrict idx)
{
    size_t i, j, r, t, nl = 0;
    size_t k4 = k & ~(size_t)3u;
    for (r = 0; r < k; r++) {
        const double *b = B + r * ld;
        for (j = 0; j < k; j++)
            if (b[j] != 0.0) {
                idx[nl++] = r;
                break;
            }
    }
    for (j = 0; j + 8 <= ld; j += 8) {      /* blocks of 4 x 8 (16 AVX2 registers) */
        for (i = 0; i < k4; i += 4) {
            const double *a0 = A + i * ld, *a1 = a0 + ld, *a2 = a1 + ld, *a3 = a2 + ld;
            double s0[8] = {0}, s1[8] = {0}, s2[8] = {0}, s3[8] = {0};
            size_t q;
            for (t = 0; t < nl; t++) {
                size_t l = idx[t];
                const double *b = B + l * ld + j;
                double x0 = a0[l], x1 = a1[l], x2 = a2[l], x3 = a3[l];
                if (x0 == 0.0 && x1 == 0.0 && x2 == 0.0 && x3 == 0.0)
                    continue;
                for (q = 0; q < 8; q++) {
                    s0[q] += x0 * b[q];
                    s1[q] += x1 * b[q];
                    s2[q] += x2 * b[q];
                    s3[q] += x3 * b[q];
                }
            }
            for (q = 0; q < 8; q++) {
                C[i * ld + j + q] = s0[q];
                C[(i + 1) * ld + j + q] = s1[q];
                C[(i + 2) * ld + j + q] = s2[q];
                C[(i + 3) * ld + j + q] = s3[q];
            }
        }
        for (i = k4; i < k; i++) {              /* the last k % 4 rows */
            const double *a0 = A + i * ld;
            double s0[8] = {0};
            size_t q;
            for (t = 0; t < nl; t++) {
                size_t l = idx[t];
                const double *b = B + l * ld + j;
                double x0 = a0[l];
                if (x0 == 0.0)
                    continue;
                for (q = 0; q < 8; q++)
                    s0[q] += x0 * b[q];
            }
            for (q = 0; q < 8; q++)
                C[i * ld + j + q] = s0[q];
        }
    }
    for (; j < ld; j += 4) {
        for (i = 0; i < k4; i += 4) {
            const double *a0 = A + i * ld, *a1 = a0 + ld, *a2 = a1 + ld, *a3 = a2 + ld;
            double c00 = 0.0, c01 = 0.0, c02 = 0.0, c03 = 0.0, c10 = 0.0, c11 = 0.0, c12 = 0.0;
            double c13 = 0.0, c20 = 0.0, c21 = 0.0, c22 = 0.0, c23 = 0.0, c30 = 0.0, c31 = 0.0;
            double c32 = 0.0, c33 = 0.0;
            double *c;
            for (t = 0; t < nl; t++) {
                size_t l = idx[t];
                const double *b = B + l * ld + j;
                double x0 = a0[l], x1 = a1[l], x2 = a2[l], x3 = a3[l], b0, b1, b2, b3;
                if (x0 == 0.0 && x1 == 0.0 && x2 == 0.0 && x3 == 0.0)
                    continue;
                b0 = b[0];
                b1 = b[1];
                b2 = b[2];
                b3 = b[3];
                c00 += x0 * b0;
                c01 += x0 * b1;
                c02 += x0 * b2;
                c03 += x0 * b3;
                c10 += x1 * b0;
                c11 += x1 * b1;
                c12 += x1 * b2;
                c13 += x1 * b3;
                c20 += x2 * b0;
                c21 += x2 * b1;
                c22 += x2 * b2;
                c23 += x2 * b3;
                c30 += x3 * b0;
                c31 += x3 * b1;
                c32 += x3 * b2;
                c33 += x3 * b3;
            }
            c = C + i * ld + j;
            c[0] = c00;
            c[1] = c01;
            c[2] = c02;
            c[3] = c03;
            c += ld;
            c[0] = c10;
            c[1] = c11;
            c[2] = c12;
            c[3] = c13;
            c += ld;
            c[0] = c20;
            c[1] = c21;
            c[2] = c22;
            c[3] = c23;
            c += ld;
            c[0] = c30;
            c[1] = c31;
            c[2] = c32;
            c[3] = c33;
        }
        for (i = k4; i < k; i++) {              /* the last k % 4 rows */
            const double *a0 = A + i * ld;
            double c0 = 0.0, c1 = 0.0, c2 = 0.0, c3 = 0.0;
            double *c = C + i * ld + j;
            for (t = 0; t < nl; t++) {
                size_t l = idx[t];
                const double *b = B + l * ld + j;
                double x0 = a0[l];
                if (x0 == 0.0)
                    continue;
                c0 += x0 * b[0];
                c1 += x0 * b[1];
                c2 += x0 * b[2];
                c3 += x0 * b[3];
            }
            c[0] = c0;
            c[1] = c1;
            c[2] = c2;
            c[3] = c3;
        }
    }
}

/* 1-norm (largest column sum of |M|) of a k x k matrix, work: ld values */
static double norm1(size_t k, size_t ld, const double *M, double *work)
{
    size_t i, j;
    double mx = 0.0;
    memset(work, 0, ld * sizeof(double));
    for (i = 0; i < k; i++) {
        const double *row = M + i * ld;
        for (j = 0; j < ld; j += 4) {
            work[j] += fabs(row[j]);
            work[j + 1] += fabs(row[j + 1]);
            work[j + 2] += fabs(row[j + 2]);
            work[j + 3] += fabs(row[j + 3]);
        }
    }
    for (j = 0; j < k; j++)
        if (work[j] > mx)
            mx = work[j];
    return mx;
}

/* out = v^T |M| (row vector times the entrywise absolute value) */
static void vec_abs_mat(size_t k, size_t ld, const double *M, const double *v, double *out)
{
    size_t i, j;
    memset(out, 0, ld * sizeof(double));
    for (i = 0; i < k; i++) {
        const double *row = M + i * ld;
        double a = v[i];
        for (j = 0; j < ld; j += 4) {
            out[j] += a * fabs(row[j]);
            out[j + 1] += a * fabs(row[j + 1]);
            out[j + 2] += a * fabs(row[j + 2]);
            out[j + 3] += a * fabs(row[j + 3]);
        }
    }
}

static double vec_max(const double *v, size_t k)
{
    double mx = 0.0;
    size_t i;
    for (i = 0; i < k; i++)
        if (v[i] > mx)
            mx = v[i];
    return mx;
}

/*
 * LU factorisation with partial pivoting of the k x k matrix M (stride ld,
 * row-major, in place: unit lower L below the diagonal, U on and above);
 * piv[i] is the row swapped with row i at step i.  Returns 0, or 1 when a
 * pivot is exactly zero (singular).
 */
static int lu_factor(size_t k, size_t ld, double *M, size_t *piv)
{
    size_t i, j, r;
    for (j = 0; j < k; j++) {
        size_t p = j;
        double big = fabs(M[j * ld + j]);
        for (r = j + 1; r < k; r++) {
            double v = fabs(M[r * ld + j]);
            if (v > big) {
                big = v;
                p = r;
            }
        }
        piv[j] = p;
        if (big == 0.0)
            return 1;
        if (p != j) {
            double *a = M + j * ld, *b = M + p * ld;
            for (i = 0; i < ld; i++) {
                double t = a[i];
                a[i] = b[i];
                b[i] = t;
            }
        }
        {
            const double *pr = M + j * ld;
            double d = pr[j];
            for (r = j + 1; r < k; r++) {
                double *row = M + r * ld;
                double l = row[j] / d;
                row[j] = l;
                if (l != 0.0)
                    for (i = j + 1; i < k; i++)
                        row[i] -= l * pr[i];
            }
        }
    }
    return 0;
}

/* X <- M^-1 X for the LU of lu_factor and nrhs right-hand sides stored as the
   columns of X (k rows, stride ldx; each row of X is updated as a whole, so
   the updates are four-wide over ldx, ldx % 4 == 0). */
static void lu_solve(size_t k, size_t ld, const double *LU, const size_t *piv, double *X,
                     size_t ldx)
{
    size_t i, j;
    for (i = 0; i < k; i++) {             /* the row swaps, in order */
        if (piv[i] != i) {
            double *a = X + i * ldx, *b = X + piv[i] * ldx;
            for (j = 0; j < ldx; j++) {
                double t = a[j];
                a[j] = b[j];
                b[j] = t;
            }
        }
    }
    for (i = 1; i < k; i++) {             /* L y = b (unit diagonal) */
        double *xi = X + i * ldx;
        for (j = 0; j < i; j++) {
            double l = LU[i * ld + j];
            if (l != 0.0)
                axpy4(-l, X + j * ldx, xi, ldx);
        }
    }
    for (i = k; i-- > 0;) {               /* U x = y */
        double *xi = X + i * ldx;
        double d = LU[i * ld + i];
        for (j = i + 1; j < k; j++) {
            double u = LU[i * ld + j];
            if (u != 0.0)
                axpy4(-u, X + j * ldx, xi, ldx);
        }
        for (j = 0; j < ldx; j++)
            xi[j] /= d;
    }
}

/* ======================================================================== */
/* the matrix exponential                                                   */
/* ======================================================================== */

/* workspace of expm_inplace: 8 matrices of k x ld, 2 vectors of ld and k indices */
static size_t expm_work_size(size_t k, size_t ld) { return 8 * k * ld + 2 * ld + k; }

/*
 * ell(A, m) of Al-Mohy & Higham 2009, eq. (5.5): the extra squarings that
 * keep the backward error of the degree-m approximant of this matrix below
 * the unit round-off, from ||abs(A)^(2m+1)||_1 (spun out as a vector) and
 * ||A||_1.  The constants c are u / |c_(2m+1)| (the paper's Table; those of
 * scipy.linalg.expm).
 */
static int expm_ell(double spun, double normA, double c, int two_m)
{
    double x;
    if (!(spun > 0.0) || !(normA > 0.0))
        return 0;
    x = ceil(log2(spun / normA / c) / two_m);
    if (!(x > 0.0))
        return 0;
    return x > 1000.0 ? 1000 : (int)x;
}

/* M <- a M scaled by a power of two (exact for normal numbers) */
static void scale(double *M, size_t count, double a)
{
    size_t i;
    for (i = 0; i < count; i++)
        M[i] *= a;
}

/*
 * exp(A) of the k x k matrix in w[0 .. k*ld) (stride ld, ld % 4 == 0,
 * columns k .. ld-1 zero), w of expm_work_size(k, ld) doubles.  Returns a
 * pointer into w holding the result (stride ld).  A non-finite A gives NaN
 * (as scipy's would propagate), never undefined behaviour.
 */
static double *expm_inplace(size_t k, size_t ld, double *w)
{
    /* Pade coefficients b_0 .. b_m of r_m = q_m^-1 p_m (Higham 2005, Table 2.3 / eq. 2.1) */
    static const double b3[4] = {120.0, 60.0, 12.0, 1.0};
    static const double b5[6] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
    static const double b7[8] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0,
                                 1512.0, 56.0, 1.0};
    static const double b9[10] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                                  30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0};
    static const double b13[14] = {64764752532480000.0, 32382376266240000.0,
                                   7771770303897600.0, 1187353796428800.0, 129060195264000.0,
                                   10559470521600.0, 670442572800.0, 33522128640.0,
                                   1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0};
    /* theta_m: the largest ||A||-like size for which r_m is accurate to the unit
       round-off (Al-Mohy & Higham 2009, Table 3.1 and Algorithm 5.1) */
    static const double theta[5] = {1.495585217958292e-2, 2.539398330063230e-1,
                                    9.504178996162932e-1, 2.097847961257068e0, 4.25};
    const double u = 1.1102230246251565e-16;       /* 2^-53 */
    const double cc[5] = {u * 100800.0, u * 10059033600.0, u * 4487938430976000.0,
                          u * 5914384781877411840000.0,
                          u * 113250775606021113483283660800000000.0};
    size_t kk = k * ld, i, j;
    double *A = w, *A2 = w + kk, *A4 = w + 2 * kk, *A6 = w + 3 * kk, *A8 = w + 4 * kk;
    double *T1 = w + 5 * kk, *T2 = w + 6 * kk, *T3 = w + 7 * kk;
    double *v0 = w + 8 * kk, *v1 = v0 + ld;
    size_t *idx = (size_t *)(void *)(v1 + ld);   /* k indices in the last k doubles */
    double normA, d4, d6, d8, d10, eta1, eta2, eta3, eta4, spun;
    int m, s = 0, lm, q;
    double *U, *V, *R;

    for (i = 0; i < kk; i++)
        if (!isfinite(A[i])) {
            for (j = 0; j < kk; j++)
                A[j] = NAN;
            return A;
        }
    if (k == 1) {
        A[0] = exp(A[0]);
        return A;
    }
    {   /* a diagonal matrix: the exponential of its diagonal (as scipy.linalg.expm) */
        int diag = 1;
        for (i = 0; i < k && diag; i++)
            for (j = 0; j < k; j++)
                if (i != j && A[i * ld + j] != 0.0) {
                    diag = 0;
                    break;
                }
        if (diag) {
            for (i = 0; i < k; i++)
                A[i * ld + i] = exp(A[i * ld + i]);
            return A;
        }
    }

    /* ||A||_1 and the powers A^2, A^4, A^6 */
    for (i = 0; i < k; i++)
        v0[i] = 1.0;
    for (i = k; i < ld; i++)
        v0[i] = 0.0;
    vec_abs_mat(k, ld, A, v0, v1);
    normA = vec_max(v1, k);
    matmul(k, ld, A, A, A2, idx);
    matmul(k, ld, A2, A2, A4, idx);
    matmul(k, ld, A4, A2, A6, idx);
    d4 = pow(norm1(k, ld, A4, v0), 0.25);
    d6 = pow(norm1(k, ld, A6, v0), 1.0 / 6.0);
    eta1 = fmax(d4, d6);

    /* v1 = (1^T |A|^(2m+1))^T, spun on as m grows */
#define SPIN(count)                                   \
    do {                                              \
        for (q = 0; q < (count); q++) {               \
            vec_abs_mat(k, ld, A, v1, v0);            \
            vec_abs_mat(k, ld, A, v0, v1);            \
        }                                             \
    } while (0)
    SPIN(3);                                          /* |A|^7 */
    lm = expm_ell(vec_max(v1, k), normA, cc[0], 6);
    if (eta1 < theta[0] && lm == 0) {
        m = 3;
        goto pade;
    }
    SPIN(2);                                          /* |A|^11 */
    lm = expm_ell(vec_max(v1, k), normA, cc[1], 10);
    if (eta1 < theta[1] && lm == 0) {
        m = 5;
        goto pade;
    }
    matmul(k, ld, A4, A4, A8, idx);
    d8 = pow(norm1(k, ld, A8, v0), 0.125);
    eta2 = fmax(d6, d8);
    SPIN(2);                                          /* |A|^15 */
    lm = expm_ell(vec_max(v1, k), normA, cc[2], 14);
    if (eta2 < theta[2] && lm == 0) {
        m = 7;
        goto pade;
    }
    SPIN(2);                                          /* |A|^19 */
    lm = expm_ell(vec_max(v1, k), normA, cc[3], 18);
    if (eta2 < theta[3] && lm == 0) {
        m = 9;
        goto pade;
    }
    matmul(k, ld, A6, A4, T1, idx);
    d10 = pow(norm1(k, ld, T1, v0), 0.1);
    eta3 = fmax(d8, d10);
    eta4 = fmin(eta2, eta3);
    {
        double x = ceil(log2(eta4 / theta[4]));
        s = (x > 0.0) ? (x > 1000.0 ? 1000 : (int)x) : 0;
    }
    if (s) {
        double a = pow(2.0, -s), a19 = pow(2.0, -19.0 * s);
        scale(A, kk, a);
        for (i = 0; i < ld; i++)
            v1[i] *= a19;
        normA *= a;
    }
    SPIN(4);                                          /* |2^-s A|^27 */
#undef SPIN
    spun = vec_max(v1, k);
    lm = expm_ell(spun, normA, cc[4], 26);
    if (lm)
        scale(A, kk, pow(2.0, -lm));
    s += lm;
    if (s) {   /* the powers of the scaled A: exact powers-of-two rescalings */
        scale(A2, kk, pow(2.0, -2.0 * s));
        scale(A4, kk, pow(2.0, -4.0 * s));
        scale(A6, kk, pow(2.0, -6.0 * s));
    }
    m = 13;

pade:
    /* U = A (odd part), V = even part; r_m = (V - U)^-1 (V + U) = I + 2 (V - U)^-1 U.
       The order of the sums is scipy's (pade_UV_calc). */
    U = T2;
    V = T3;
    if (m == 3) {
        for (i = 0; i < kk; i++)
            T1[i] = A2[i];
        for (i = 0; i < k; i++)
            T1[i * ld + i] += b3[1];
        matmul(k, ld, A, T1, U, idx);
        for (i = 0; i < kk; i++)
            V[i] = b3[2] * A2[i];
        for (i = 0; i < k; i++)
            V[i * ld + i] += b3[0];
    } else if (m == 5) {
        for (i = 0; i < kk; i++)
            T1[i] = A4[i] + b5[3] * A2[i];
        for (i = 0; i < k; i++)
            T1[i * ld + i] += b5[1];
        matmul(k, ld, A, T1, U, idx);
        for (i = 0; i < kk; i++)
            V[i] = b5[4] * A4[i] + b5[2] * A2[i];
        for (i = 0; i < k; i++)
            V[i * ld + i] += b5[0];
    } else if (m == 7) {
        for (i = 0; i < kk; i++)
            T1[i] = A6[i] + b7[5] * A4[i] + b7[3] * A2[i];
        for (i = 0; i < k; i++)
            T1[i * ld + i] += b7[1];
        for (i = 0; i < kk; i++)
            V[i] = b7[6] * A6[i] + b7[4] * A4[i] + b7[2] * A2[i];
        for (i = 0; i < k; i++)
            V[i * ld + i] += b7[0];
        matmul(k, ld, A, T1, U, idx);
    } else if (m == 9) {
        for (i = 0; i < kk; i++) {
            double t8 = A8[i], t2 = A2[i];
            T1[i] = t8 + b9[7] * A6[i] + b9[5] * A4[i] + b9[3] * t2;
            V[i] = b9[8] * t8 + b9[6] * A6[i] + b9[4] * A4[i] + b9[2] * t2;
        }
        for (i = 0; i < k; i++) {
            T1[i * ld + i] += b9[1];
            V[i * ld + i] += b9[0];
        }
        matmul(k, ld, A, T1, U, idx);
    } else {
        /* U = A (A6 (A6 + b11 A4 + b9 A2) + b7 A6 + b5 A4 + b3 A2 + b1 I)
           V =    A6 (b12 A6 + b10 A4 + b8 A2) + b6 A6 + b4 A4 + b2 A2 + b0 I */
        double *Nm = A8, *Q = T1, *Rv = A2, *Mw = A4;
        for (i = 0; i < kk; i++) {
            double t1 = A2[i], t2 = A4[i], t3 = A6[i];
            Nm[i] = b13[7] * t3 + b13[5] * t2 + b13[3] * t1;
            Q[i] = b13[12] * t3 + b13[10] * t2 + b13[8] * t1;
            Rv[i] = b13[6] * t3 + b13[4] * t2 + b13[2] * t1;
            Mw[i] = t3 + b13[11] * t2 + b13[9] * t1;
        }
        for (i = 0; i < k; i++) {
            Nm[i * ld + i] += b13[1];
            Rv[i * ld + i] += b13[0];
        }
        matmul(k, ld, A6, Q, V, idx);                 /* V = A6 Q + R */
        for (i = 0; i < kk; i++)
            V[i] += Rv[i];
        matmul(k, ld, A6, Mw, T1, idx);               /* U = A (A6 Mw + N) */
        for (i = 0; i < kk; i++)
            Nm[i] += T1[i];
        matmul(k, ld, A, Nm, U, idx);
    }
    /* (V - U) X = U, r = I + 2 X */
    for (i = 0; i < kk; i++)
        V[i] -= U[i];
    {
        size_t *piv = (size_t *)(void *)A8;     /* A8 is free now: k indices fit in k*ld doubles */
        double *LU = V;
        if (lu_factor(k, ld, LU, piv)) {
            for (i = 0; i < kk; i++)
                U[i] = NAN;
            return U;
        }
        lu_solve(k, ld, LU, piv, U, ld);
    }
    for (i = 0; i < kk; i++)
        U[i] *= 2.0;
    for (i = 0; i < k; i++)
        U[i * ld + i] += 1.0;
    R = U;
    /* undo the scaling: s squarings */
    {
        double *other = (R == T2) ? T3 : T2;
        for (q = 0; q < s; q++) {
            matmul(k, ld, R, R, other, idx);
            {
                double *t = R;
                R = other;
                other = t;
            }
        }
    }
    return R;
}

/* C = A B of an r x k and a k x c matrix (row strides lda, ldb, ldc), each
   entry summed over k in order: set-up work, not a step's */
static void gemm_plain(size_t r, size_t k, size_t c, const double *A, size_t lda, const double *B,
                       size_t ldb, double *C, size_t ldc)
{
    size_t i, j, q;
    for (i = 0; i < r; i++)
        for (j = 0; j < c; j++) {
            double acc = 0.0;
            for (q = 0; q < k; q++)
                acc += A[i * lda + q] * B[q * ldb + j];
            C[i * ldc + j] = acc;
        }
}

/* ======================================================================== */
/* the model                                                                */
/* ======================================================================== */

typedef struct {
    int type;
    unsigned vr;
    size_t i;
} var_ref;

struct epw_model {
    size_t n, nu, ny, nphys, P, R, nvars;
    size_t ldn;              /* row stride of length-n rows (multiple of 4) */
    double *A0;              /* n x ldn: A at the export mount */
    double *B;               /* n x nu */
    double *C0;              /* ny x ldn */
    double *D;               /* ny x nu */
    unsigned char *D_nz;     /* ny: the row of D has a nonzero */
    double *delays;          /* nu [s] */
    int *src;                /* nu: physical input of each channel */
    unsigned char *delayed;  /* nu: delay > 0 */
    int any_delayed;
    double tau_max;
    double *E;               /* n x R */
    double *FT;              /* R x ldn: the columns of F as rows */
    double *Ec;              /* ny x R */
    int *colp;               /* R: mount parameter of each column */
    double *p_exp;           /* P: the export (reference) mount */
    double *floor_;          /* P */
    double *mount_lo, *mount_hi;   /* P: ranges of the mount inputs (from the variables) */
    epw_var *vars;
    var_ref *refs;           /* sorted by (type, vr) */
    char *pool;              /* the strings, NUL-terminated */
    const char *description, *fingerprint;
    const char **phys_names, **mount_names;
    /* the modal form of A at the export mount (blob flag FLAG_MODAL; native_blob.py):
       s = [pairs (Re z, Im z) | real roots | integrators], x = Pm s */
    int modal;
    size_t npair, nreal, nint;
    double *mlam;            /* 2 npair: Re, Im of each pair's root [1/s] */
    double *mlamr;           /* nreal: the real roots [1/s] */
    double *Pm, *Pmi;        /* n x ldn each: x = Pm s, s = Pmi x */
    double *Bs;              /* n x nu: ds/dt's input matrix (the integrators' rows: B_J) */
    double *Rs;              /* nint x ldn: the integrators' rates from the modal coordinates */
    double *Cs;              /* ny x ldn: C Pm */
    double *FTs;             /* R x ldn: the columns of F as rows, times Pm (F^T x = FTs s) */
    double *Es;              /* n x R: Pmi E */
    uint32_t modal_crc;      /* CRC-32 of the modal form's bytes in the blob (a state in s names it) */
};

void epw_model_free(epw_model *m)
{
    if (!m)
        return;
    free(m->A0);
    free(m->B);
    free(m->C0);
    free(m->D);
    free(m->D_nz);
    free(m->delays);
    free(m->src);
    free(m->delayed);
    free(m->E);
    free(m->FT);
    free(m->Ec);
    free(m->colp);
    free(m->p_exp);
    free(m->floor_);
    free(m->mount_lo);
    free(m->mount_hi);
    free(m->vars);
    free(m->refs);
    free(m->pool);
    free((void *)m->phys_names);
    free((void *)m->mount_names);
    free(m->mlam);
    free(m->mlamr);
    free(m->Pm);
    free(m->Pmi);
    free(m->Bs);
    free(m->Rs);
    free(m->Cs);
    free(m->FTs);
    free(m->Es);
    free(m);
}

static int cmp_ref(const void *a, const void *b)
{
    const var_ref *x = (const var_ref *)a, *y = (const var_ref *)b;
    if (x->type != y->type)
        return x->type < y->type ? -1 : 1;
    if (x->vr != y->vr)
        return x->vr < y->vr ? -1 : 1;
    return 0;
}

static int cmp_name(const void *a, const void *b)
{
    const char *const *x = (const char *const *)a, *const *y = (const char *const *)b;
    return strcmp(*x, *y);
}

/* a checked reader over one section */
typedef struct {
    const unsigned char *p;
    size_t pos, end;
} rd_t;

static void *xcalloc(size_t count, size_t size)
{
    if (count == 0)
        count = 1;
    return calloc(count, size);
}

int epw_model_parse(const void *blob, size_t len, epw_model **out, char *msg, size_t msglen)
{
    const unsigned char *b = (const unsigned char *)blob;
    uint32_t version, hsize, n32, nu32, ny32, np32, P32, R32, nv32, flags, pcrc, hcrc;
    uint32_t mpair = 0, mreal = 0, mint = 0;
    uint64_t fb, ib, sb, pb, want_fb, want_ib;
    size_t n, nu, ny, nphys, P, R, nvars, i, j, ldn;
    epw_model *m = NULL;
    const unsigned char *fp, *ip;
    rd_t s;
    size_t pool_used = 0;
    const char **names = NULL;

    if (out)
        *out = NULL;
    if (!out || (!blob && len)) {
        set_msg(msg, msglen, "model blob: no blob or no output pointer");
        return EPW_ERROR;
    }
    if (len < BLOB_HEADER) {
        set_msg(msg, msglen, "model blob: %lu bytes, shorter than the %u-byte header",
                (unsigned long)len, BLOB_HEADER);
        return EPW_ERROR;
    }
    if (len > MAX_BLOB_BYTES) {
        set_msg(msg, msglen, "model blob: %lu bytes exceed the limit %lu", (unsigned long)len,
                (unsigned long)MAX_BLOB_BYTES);
        return EPW_ERROR;
    }
    if (memcmp(b, "EPWMODEL", 8) != 0) {
        set_msg(msg, msglen, "model blob: wrong magic (not an EnginePylonWing model blob)");
        return EPW_ERROR;
    }
    version = get_u32(b + 8);
    if (version != BLOB_VERSION) {
        set_msg(msg, msglen, "model blob: version %lu (this runtime reads version %u)",
                (unsigned long)version, BLOB_VERSION);
        return EPW_ERROR;
    }
    hcrc = get_u32(b + 84);
    if (crc32_bytes(b, 84) != hcrc) {
        set_msg(msg, msglen, "model blob: header checksum mismatch (the header is corrupted)");
        return EPW_ERROR;
    }
    hsize = get_u32(b + 12);
    for (i = 88; i < BLOB_HEADER; i++)
        if (b[i])
            break;
    if (hsize != BLOB_HEADER || i < BLOB_HEADER) {
        set_msg(msg, msglen, "model blob: header size %lu or reserved bytes not as specified",
                (unsigned long)hsize);
        return EPW_ERROR;
    }
    n32 = get_u32(b + 16);
    nu32 = get_u32(b + 20);
    ny32 = get_u32(b + 24);
    np32 = get_u32(b + 28);
    P32 = get_u32(b + 32);
    R32 = get_u32(b + 36);
    nv32 = get_u32(b + 40);
    flags = get_u32(b + 44);
    fb = get_u64(b + 48);
    ib = get_u64(b + 56);
    sb = get_u64(b + 64);
    pb = get_u64(b + 72);
    pcrc = get_u32(b + 80);
    {
        static const char *const dn[7] = {"n (states)", "nu (channels)", "ny (outputs)",
                                          "n_phys", "n_mount", "n_cols", "n_vars"};
        const uint32_t dv[7] = {n32, nu32, ny32, np32, P32, R32, nv32};
        const uint32_t lo[7] = {1, 0, 0, 0, 0, 0, 0};
        const uint32_t hi[7] = {MAX_STATES, MAX_CHANNELS, MAX_OUTPUTS, MAX_PHYS, MAX_MOUNT,
                                MAX_COLS, MAX_VARS};
        for (i = 0; i < 7; i++)
            if (dv[i] < lo[i] || dv[i] > hi[i]) {
                set_msg(msg, msglen, "model blob: %s = %lu (allowed: %lu .. %lu)", dn[i],
                        (unsigned long)dv[i], (unsigned long)lo[i], (unsigned long)hi[i]);
                return EPW_ERROR;
            }
    }
    n = n32;
    nu = nu32;
    ny = ny32;
    nphys = np32;
    P = P32;
    R = R32;
    nvars = nv32;
    if ((flags & ~(FLAG_TERMS | FLAG_MODAL)) || (!(flags & FLAG_TERMS) && (P || R))) {
        set_msg(msg, msglen, "model blob: flags 0x%lx do not match n_mount = %lu, n_cols = %lu",
                (unsigned long)flags, (unsigned long)P, (unsigned long)R);
        return EPW_ERROR;
    }
    want_fb = 8u * ((uint64_t)n * n + (uint64_t)n * nu + (uint64_t)ny * n + (uint64_t)ny * nu +
                    nu + 2u * (uint64_t)n * R + (uint64_t)ny * R + 2u * (uint64_t)P +
                    3u * (uint64_t)nvars);
    want_ib = 4u * ((uint64_t)nu + R + 4u * (uint64_t)nvars);
    if (flags & FLAG_MODAL) {
        /* the modal form's sizes close the integer section (n_pair, n_real, n_int) */
        const unsigned char *md;
        want_ib += 12u;
        if (ib != want_ib || fb > (uint64_t)len - BLOB_HEADER ||
            (uint64_t)len - BLOB_HEADER - fb < ib) {
            set_msg(msg, msglen, "model blob: the integer section of %llu bytes does not hold "
                    "the modal form's sizes (%llu bytes needed)", (unsigned long long)ib,
                    (unsigned long long)want_ib);
            return EPW_ERROR;
        }
        md = b + BLOB_HEADER + fb + ib - 12u;
        mpair = get_u32(md);
        mreal = get_u32(md + 4);
        mint = get_u32(md + 8);
        if ((uint64_t)2u * mpair + mreal + mint != n || mint >= n) {
            set_msg(msg, msglen, "model blob: modal form of %lu pairs, %lu real roots and %lu "
                    "integrators for %lu states (allowed: 2 pairs + real + integrators = n, "
                    "fewer integrators than states)", (unsigned long)mpair, (unsigned long)mreal,
                    (unsigned long)mint, (unsigned long)n);
            return EPW_ERROR;
        }
        want_fb += 8u * (2u * (uint64_t)mpair + mreal + 2u * (uint64_t)n * n +
                         (uint64_t)n * nu + (uint64_t)mint * (n - mint) + (uint64_t)ny * n);
    }
    if (fb != want_fb || ib != want_ib) {
        set_msg(msg, msglen, "model blob: float/integer sections of %llu/%llu bytes, the "
                "dimensions need %llu/%llu", (unsigned long long)fb, (unsigned long long)ib,
                (unsigned long long)want_fb, (unsigned long long)want_ib);
        return EPW_ERROR;
    }
    if (sb > MAX_BLOB_BYTES || pb != fb + ib + sb) {
        set_msg(msg, msglen, "model blob: payload length is not the sum of its sections");
        return EPW_ERROR;
    }
    if ((uint64_t)len != BLOB_HEADER + pb) {
        set_msg(msg, msglen, "model blob: %lu bytes, the header says %llu (truncated or with "
                "trailing bytes)", (unsigned long)len, (unsigned long long)(BLOB_HEADER + pb));
        return EPW_ERROR;
    }
    if (crc32_bytes(b + BLOB_HEADER, (size_t)pb) != pcrc) {
        set_msg(msg, msglen, "model blob: payload checksum mismatch (the blob is corrupted)");
        return EPW_ERROR;
    }

    m = (epw_model *)calloc(1, sizeof *m);
    if (!m)
        goto oom;
    m->n = n;
    m->nu = nu;
    m->ny = ny;
    m->nphys = nphys;
    m->P = P;
    m->R = R;
    m->nvars = nvars;
    m->ldn = ldn = pad4(n);
    m->A0 = (double *)xcalloc(n * ldn, sizeof(double));
    m->B = (double *)xcalloc(n * nu, sizeof(double));
    m->C0 = (double *)xcalloc(ny * ldn, sizeof(double));
    m->D = (double *)xcalloc(ny * nu, sizeof(double));
    m->D_nz = (unsigned char *)xcalloc(ny, 1);
    m->delays = (double *)xcalloc(nu, sizeof(double));
    m->src = (int *)xcalloc(nu, sizeof(int));
    m->delayed = (unsigned char *)xcalloc(nu, 1);
    m->E = (double *)xcalloc(n * R, sizeof(double));
    m->FT = (double *)xcalloc(R * ldn, sizeof(double));
    m->Ec = (double *)xcalloc(ny * R, sizeof(double));
    m->colp = (int *)xcalloc(R, sizeof(int));
    m->p_exp = (double *)xcalloc(P, sizeof(double));
    m->floor_ = (double *)xcalloc(P, sizeof(double));
    m->mount_lo = (double *)xcalloc(P, sizeof(double));
    m->mount_hi = (double *)xcalloc(P, sizeof(double));
    m->vars = (epw_var *)xcalloc(nvars, sizeof(epw_var));
    m->refs = (var_ref *)xcalloc(nvars, sizeof(var_ref));
    /* every string is at most its bytes plus a NUL: the string section bounds the pool */
    m->pool = (char *)xcalloc((size_t)sb + 1, 1);
    m->phys_names = (const char **)xcalloc(nphys, sizeof(char *));
    m->mount_names = (const char **)xcalloc(P, sizeof(char *));
    if (!m->A0 || !m->B || !m->C0 || !m->D || !m->D_nz || !m->delays || !m->src ||
        !m->delayed || !m->E || !m->FT || !m->Ec || !m->colp || !m->p_exp || !m->floor_ ||
        !m->mount_lo || !m->mount_hi || !m->vars || !m->refs || !m->pool || !m->phys_names ||
        !m->mount_names)
        goto oom;

    /* ---- float section ---- */
    fp = b + BLOB_HEADER;
#define RDF(dst, count, what, cond)                                                       \
    do {                                                                                  \
        size_t c_;                                                                        \
        for (c_ = 0; c_ < (count); c_++) {                                                \
            double v = get_f64(fp);                                                       \
            fp += 8;                                                                      \
            if (!(cond)) {                                                                \
                set_msg(msg, msglen, "model blob: %s[%lu] = %g is not allowed (%s)", what, \
                        (unsigned long)c_, v, #cond);                                     \
                goto fail;                                                                \
            }                                                                             \
            (dst) = v;                                                                    \
        }                                                                                 \
    } while (0)
    RDF(m->A0[(c_ / n) * ldn + c_ % n], n * n, "A", isfinite(v));
    RDF(m->B[c_], n * nu, "B", isfinite(v));
    RDF(m->C0[(c_ / n) * ldn + c_ % n], ny * n, "C", isfinite(v));
    RDF(m->D[c_], ny * nu, "D", isfinite(v));
    RDF(m->delays[c_], nu, "delays", isfinite(v) && v >= 0.0);
    RDF(m->E[c_], n * R, "E", isfinite(v));
    RDF(m->FT[(c_ % R) * ldn + c_ / R], n * R, "F", isfinite(v));
    RDF(m->Ec[c_], ny * R, "Ec", isfinite(v));
    RDF(m->p_exp[c_], P, "p_ref", isfinite(v));
    RDF(m->floor_[c_], P, "floor", isfinite(v) && v > 0.0);
    RDF(m->vars[c_].start, nvars, "start", isfinite(v));
    RDF(m->vars[c_].lo, nvars, "lo", !isnan(v));
    RDF(m->vars[c_].hi, nvars, "hi", !isnan(v));
    if (flags & FLAG_MODAL) {
        size_t nr_ = n - mint;
        m->modal_crc = crc32_bytes(fp, (size_t)(b + BLOB_HEADER + fb - fp));
        m->modal = 1;
        m->npair = mpair;
        m->nreal = mreal;
        m->nint = mint;
        m->mlam = (double *)xcalloc(2 * (size_t)mpair, sizeof(double));
        m->mlamr = (double *)xcalloc(mreal, sizeof(double));
        m->Pm = (double *)xcalloc(n * ldn, sizeof(double));
        m->Pmi = (double *)xcalloc(n * ldn, sizeof(double));
        m->Bs = (double *)xcalloc(n * nu, sizeof(double));
        m->Rs = (double *)xcalloc(mint * ldn, sizeof(double));
        m->Cs = (double *)xcalloc(ny * ldn, sizeof(double));
        if (!m->mlam || !m->mlamr || !m->Pm || !m->Pmi || !m->Bs || !m->Rs || !m->Cs)
            goto oom;
        RDF(m->mlam[2 * c_], mpair, "modal Re lambda", isfinite(v));
        RDF(m->mlam[2 * c_ + 1], mpair, "modal Im lambda", isfinite(v) && v > 0.0);
        RDF(m->mlamr[c_], mreal, "modal real lambda", isfinite(v));
        RDF(m->Pm[(c_ / n) * ldn + c_ % n], n * n, "modal Pm", isfinite(v));
        RDF(m->Pmi[(c_ / n) * ldn + c_ % n], n * n, "modal Pmi", isfinite(v));
        RDF(m->Bs[c_], n * nu, "modal Bs", isfinite(v));
        RDF(m->Rs[(c_ / (nr_ ? nr_ : 1)) * ldn + c_ % (nr_ ? nr_ : 1)], mint * nr_, "modal Rs",
            isfinite(v));
        RDF(m->Cs[(c_ / n) * ldn + c_ % n], ny * n, "modal Cs", isfinite(v));
        /* the mount terms in s: F^T Pm and Pmi E (the correction steps in s too) */
        m->FTs = (double *)xcalloc(R * ldn, sizeof(double));
        m->Es = (double *)xcalloc(n * R, sizeof(double));
        if (!m->FTs || !m->Es)
            goto oom;
        gemm_plain(R, n, n, m->FT, ldn, m->Pm, ldn, m->FTs, ldn);
        gemm_plain(n, n, R, m->Pmi, ldn, m->E, R, m->Es, R);
    }
#undef RDF
    /* ---- integer section ---- */
    ip = fp;
    for (i = 0; i < nu; i++) {
        int32_t v = (int32_t)get_u32(ip + 4 * i);
        if (v < 0 || (size_t)v >= nphys) {
            set_msg(msg, msglen, "model blob: src[%lu] = %ld (allowed: 0 .. %ld)",
                    (unsigned long)i, (long)v, (long)nphys - 1);
            goto fail;
        }
        m->src[i] = v;
    }
    ip += 4 * nu;
    for (i = 0; i < R; i++) {
        int32_t v = (int32_t)get_u32(ip + 4 * i);
        if (v < 0 || (size_t)v >= P) {
            set_msg(msg, msglen, "model blob: column_param[%lu] = %ld (allowed: 0 .. %ld)",
                    (unsigned long)i, (long)v, (long)P - 1);
            goto fail;
        }
        m->colp[i] = v;
    }
    ip += 4 * R;
    for (i = 0; i < nvars; i++) {
        epw_var *v = &m->vars[i];
        v->vr = (unsigned)get_u32(ip + 4 * i);
        v->kind = (int)(int32_t)get_u32(ip + 4 * (nvars + i));
        v->type = (int)(int32_t)get_u32(ip + 4 * (2 * nvars + i));
        v->index = (int)(int32_t)get_u32(ip + 4 * (3 * nvars + i));
    }
    ip += 16 * nvars;
    if (flags & FLAG_MODAL)
        ip += 12;          /* the modal form's sizes, read above */
    /* ---- string section ---- */
    s.p = ip;
    s.pos = 0;
    s.end = (size_t)sb;
    {
        size_t total = 1 + 1 + nphys + P + 2 * nvars, t;
        for (t = 0; t < total; t++) {
            uint32_t k;
            const char *what;
            size_t idx;
            size_t limit = MAX_STRING;
            int allow_none = 0;
            if (t == 0) {
                what = "description";
                idx = 0;
                limit = MAX_DESCRIPTION;
            } else if (t == 1) {
                what = "fingerprint";
                idx = 0;
            } else if (t < 2 + nphys) {
                what = "physical input name";
                idx = t - 2;
            } else if (t < 2 + nphys + P) {
                what = "mount name";
                idx = t - 2 - nphys;
            } else if (t < 2 + nphys + P + nvars) {
                what = "variable name";
                idx = t - 2 - nphys - P;
            } else {
                what = "string start of variable";
                idx = t - 2 - nphys - P - nvars;
                allow_none = 1;
            }
            if (s.end - s.pos < 4) {
                set_msg(msg, msglen, "model blob: the string section ends inside %s %lu", what,
                        (unsigned long)idx);
                goto fail;
            }
            k = get_u32(s.p + s.pos);
            s.pos += 4;
            if (k == NO_STRING && allow_none) {
                m->vars[idx].sstart = NULL;
                continue;
            }
            if (k > limit) {
                set_msg(msg, msglen, "model blob: %s %lu: length %lu exceeds the limit %lu",
                        what, (unsigned long)idx, (unsigned long)k, (unsigned long)limit);
                goto fail;
            }
            if (s.end - s.pos < k) {
                set_msg(msg, msglen, "model blob: the string section ends inside %s %lu", what,
                        (unsigned long)idx);
                goto fail;
            }
            if (memchr(s.p + s.pos, 0, k) || !utf8_ok(s.p + s.pos, k)) {
                set_msg(msg, msglen, "model blob: %s %lu is not UTF-8 without NUL", what,
                        (unsigned long)idx);
                goto fail;
            }
            {
                char *dst = m->pool + pool_used;
                memcpy(dst, s.p + s.pos, k);
                dst[k] = '\0';
                pool_used += (size_t)k + 1;
                s.pos += k;
                if (t == 0)
                    m->description = dst;
                else if (t == 1)
                    m->fingerprint = dst;
                else if (t < 2 + nphys)
                    m->phys_names[idx] = dst;
                else if (t < 2 + nphys + P)
                    m->mount_names[idx] = dst;
                else if (t < 2 + nphys + P + nvars)
                    m->vars[idx].name = dst;
                else
                    m->vars[idx].sstart = dst;
                if (t >= 2 && t < 2 + nphys + P + nvars && k == 0) {
                    set_msg(msg, msglen, "model blob: %s %lu is empty", what, (unsigned long)idx);
                    goto fail;
                }
            }
        }
        if (s.pos != s.end) {
            set_msg(msg, msglen, "model blob: %lu bytes left over at the end of the string "
                    "section", (unsigned long)(s.end - s.pos));
            goto fail;
        }
    }
    if (strlen(m->fingerprint) != 64 ||
        strspn(m->fingerprint, "0123456789abcdef") != 64) {
        set_msg(msg, msglen, "model blob: the fingerprint is not 64 lowercase hex digits");
        goto fail;
    }
    /* ---- the variables ---- */
    for (i = 0; i < P; i++) {
        m->mount_lo[i] = -INFINITY;
        m->mount_hi[i] = INFINITY;
    }
    for (i = 0; i < nvars; i++) {
        const epw_var *v = &m->vars[i];
        long limit = -1;
        if (v->kind < EPW_VAR_INPUT_PHYS || v->kind > EPW_VAR_CALCULATED) {
            set_msg(msg, msglen, "model blob: variable %lu (%s): kind %d (allowed: 1 .. 5)",
                    (unsigned long)i, v->name, v->kind);
            goto fail;
        }
        if (v->type < EPW_TYPE_REAL || v->type > EPW_TYPE_STRING) {
            set_msg(msg, msglen, "model blob: variable %lu (%s): type %d (allowed: 0 .. 3)",
                    (unsigned long)i, v->name, v->type);
            goto fail;
        }
        if (v->kind == EPW_VAR_INPUT_PHYS)
            limit = (long)nphys;
        else if (v->kind == EPW_VAR_INPUT_MOUNT)
            limit = (long)P;
        else if (v->kind == EPW_VAR_OUTPUT)
            limit = (long)ny;
        if (limit >= 0) {
            if (v->type != EPW_TYPE_REAL || v->index < 0 || (long)v->index >= limit) {
                set_msg(msg, msglen, "model blob: variable %lu (%s): a Real input or output "
                        "with index %d (allowed: 0 .. %ld)", (unsigned long)i, v->name,
                        v->index, limit - 1);
                goto fail;
            }
        } else if (v->index != -1) {
            set_msg(msg, msglen, "model blob: variable %lu (%s): index %d (parameters have -1)",
                    (unsigned long)i, v->name, v->index);
            goto fail;
        }
        if (v->lo > v->hi) {
            set_msg(msg, msglen, "model blob: variable %lu (%s): lo %g > hi %g",
                    (unsigned long)i, v->name, v->lo, v->hi);
            goto fail;
        }
        if ((v->type == EPW_TYPE_STRING) != (v->sstart != NULL)) {
            set_msg(msg, msglen, "model blob: variable %lu (%s): a String variable has a "
                    "string start value, others none", (unsigned long)i, v->name);
            goto fail;
        }
        if (v->kind == EPW_VAR_INPUT_MOUNT) {
            m->mount_lo[v->index] = v->lo;
            m->mount_hi[v->index] = v->hi;
        }
        m->refs[i].type = v->type;
        m->refs[i].vr = v->vr;
        m->refs[i].i = i;
    }
    if (nvars) {
        qsort(m->refs, nvars, sizeof(var_ref), cmp_ref);
        for (i = 1; i < nvars; i++)
            if (m->refs[i].type == m->refs[i - 1].type && m->refs[i].vr == m->refs[i - 1].vr) {
                set_msg(msg, msglen, "model blob: variables %s and %s share the value "
                        "reference %u", m->vars[m->refs[i - 1].i].name,
                        m->vars[m->refs[i].i].name, m->refs[i].vr);
                goto fail;
            }
        names = (const char **)malloc(nvars * sizeof(char *));
        if (!names)
            goto oom;
        for (i = 0; i < nvars; i++)
            names[i] = m->vars[i].name;
        qsort(names, nvars, sizeof(char *), cmp_name);
        for (i = 1; i < nvars; i++)
            if (strcmp(names[i], names[i - 1]) == 0) {
                set_msg(msg, msglen, "model blob: the variable name %s appears twice", names[i]);
                goto fail;
            }
        free(names);
        names = NULL;
    }
    /* ---- derived ---- */
    m->tau_max = 0.0;
    m->any_delayed = 0;
    for (j = 0; j < nu; j++) {
        m->delayed[j] = m->delays[j] > 0.0;
        m->any_delayed |= m->delayed[j];
        if (m->delays[j] > m->tau_max)
            m->tau_max = m->delays[j];
    }
    for (i = 0; i < ny; i++)
        for (j = 0; j < nu; j++)
            if (m->D[i * nu + j] != 0.0)
                m->D_nz[i] = 1;
    *out = m;
    set_msg(msg, msglen, "ok");
    return EPW_OK;

oom:
    set_msg(msg, msglen, "model blob: out of memory");
fail:
    free(names);
    epw_model_free(m);
    return EPW_ERROR;
}

size_t epw_model_n_states(const epw_model *m) { return m->n; }
size_t epw_model_n_phys(const epw_model *m) { return m->nphys; }
size_t epw_model_n_mount(const epw_model *m) { return m->P; }
size_t epw_model_n_outputs(const epw_model *m) { return m->ny; }
size_t epw_model_n_vars(const epw_model *m) { return m->nvars; }
const char *epw_model_description(const epw_model *m) { return m->description; }
const char *epw_model_fingerprint(const epw_model *m) { return m->fingerprint; }

const epw_var *epw_model_var(const epw_model *m, size_t i)
{
    return i < m->nvars ? &m->vars[i] : NULL;
}

const epw_var *epw_model_find(const epw_model *m, int type, unsigned vr)
{
    size_t lo = 0, hi = m->nvars;
    var_ref key;
    key.type = type;
    key.vr = vr;
    key.i = 0;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        int c = cmp_ref(&m->refs[mid], &key);
        if (c == 0)
            return &m->vars[m->refs[mid].i];
        if (c < 0)
            lo = mid + 1;
        else
            hi = mid;
    }
    return NULL;
}

const char *epw_model_physical_input(const epw_model *m, size_t i)
{
    return i < m->nphys ? m->phys_names[i] : NULL;
}

const char *epw_model_mount_name(const epw_model *m, size_t i)
{
    return i < m->P ? m->mount_names[i] : NULL;
}

/* ======================================================================== */
/* the input history (stepping.InputHistory)                                */
/* ======================================================================== */

typedef struct {
    size_t nsrc, N, cap, uni_from, prev_uni;
    double *W, *S;           /* nsrc x HISTORY_ROWS: held value, running integral at T */
    double *T, *H, *Hk;      /* HISTORY_ROWS: start, length, step key (NaN when merged) */
} hist_t;

static void hist_clear(hist_t *h)
{
    h->cap = HISTORY_CAP0;
    h->N = 0;
    h->uni_from = 0;
    h->prev_uni = 0;
}

/* number of the first N values of T that are <= x (numpy searchsorted, side "right") */
static size_t search_right(const double *T, size_t N, double x)
{
    size_t lo = 0, hi = N;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (T[mid] <= x)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

static void hist_lay_zero_rows(hist_t *h, double t0, double hh, size_t count)
{
    size_t k, i;
    if (count > HISTORY_ROWS / 4)
        count = HISTORY_ROWS / 4;
    if (count + 16 > h->cap) {
        size_t c = 1;
        while (c < count + 64)
            c <<= 1;
        h->cap = c < HISTORY_ROWS ? c : HISTORY_ROWS;
    }
    for (k = 0; k < count; k++) {
        h->T[k] = t0 - hh * (double)(count - k);
        h->H[k] = hh;
        h->Hk[k] = hh;
        for (i = 0; i < h->nsrc; i++) {
            h->W[i * HISTORY_ROWS + k] = 0.0;
            h->S[i * HISTORY_ROWS + k] = 0.0;
        }
    }
    h->N = count;
    h->uni_from = 0;
}

static void hist_shift(hist_t *h, size_t k)
{
    size_t L = h->N - k, i, j;
    for (i = 0; i < h->nsrc; i++) {
        double *W = h->W + i * HISTORY_ROWS, *S = h->S + i * HISTORY_ROWS, base;
        memmove(W, W + k, L * sizeof(double));
        memmove(S, S + k, L * sizeof(double));
        base = S[0];                          /* rebase the running integral */
        for (j = 0; j < L; j++)
            S[j] -= base;
    }
    memmove(h->T, h->T + k, L * sizeof(double));
    memmove(h->H, h->H + k, L * sizeof(double));
    memmove(h->Hk, h->Hk + k, L * sizeof(double));
    h->N = L;
    h->uni_from = h->uni_from > k ? h->uni_from - k : 0;
}

static void hist_make_room(hist_t *h, double keep_time, size_t keep_rows)
{
    size_t N = h->N, cap = h->cap, k, lo, hi, i, s;
    size_t kr = keep_rows > 2 ? keep_rows : 2;
    /* rows whose end T + H is <= keep_time (searchsorted of the ends, side "right") */
    lo = 0;
    hi = N;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (h->T[mid] + h->H[mid] <= keep_time)
            lo = mid + 1;
        else
            hi = mid;
    }
    k = lo;
    if (N >= kr) {
        if (k > N - kr)
            k = N - kr;
    } else {
        k = 0;
    }
    if (k >= cap / 4) {
        hist_shift(h, k);
        return;
    }
    if (cap < HISTORY_ROWS) {
        h->cap = 2 * cap < HISTORY_ROWS ? 2 * cap : HISTORY_ROWS;
        if (k)
            hist_shift(h, k);
        return;
    }
    if (k) {
        hist_shift(h, k);
        if (h->N < h->cap - h->cap / 8)
            return;
    }
    /* a dense history (steps much shorter than the delays): merge the older
       rows pairwise into their time averages */
    N = h->N;
    {
        size_t keep = kr < N / 2 ? kr : N / 2;
        size_t mrg = (N - keep) / 2 * 2, h2 = mrg / 2, L = N - mrg;
        for (i = 0; i < h2; i++) {
            double Ha = h->H[2 * i], Hb = h->H[2 * i + 1];
            for (s = 0; s < h->nsrc; s++) {
                double *W = h->W + s * HISTORY_ROWS, *S = h->S + s * HISTORY_ROWS;
                double wm = (W[2 * i] * Ha + W[2 * i + 1] * Hb) / (Ha + Hb);
                W[i] = wm;
                S[i] = S[2 * i];
            }
            h->T[i] = h->T[2 * i];
            h->H[i] = Ha + Hb;
            h->Hk[i] = NAN;
        }
        for (s = 0; s < h->nsrc; s++) {
            double *W = h->W + s * HISTORY_ROWS, *S = h->S + s * HISTORY_ROWS;
            memmove(W + h2, W + mrg, L * sizeof(double));
            memmove(S + h2, S + mrg, L * sizeof(double));
        }
        memmove(h->T + h2, h->T + mrg, L * sizeof(double));
        memmove(h->H + h2, h->H + mrg, L * sizeof(double));
        memmove(h->Hk + h2, h->Hk + mrg, L * sizeof(double));
        h->N = h2 + L;
        /* uni_from = max(uni_from - (m - h2), h2) */
        h->uni_from = (h->uni_from >= mrg) ? h->uni_from - (mrg - h2) : h2;
    }
}

/* append the row held over [t, t+hh); returns its index */
static size_t hist_push(hist_t *h, const double *w, double t, double hh, double hkey,
                        double keep_time, size_t keep_rows)
{
    size_t N, i;
    if (h->N >= h->cap)
        hist_make_room(h, keep_time, keep_rows);
    N = h->N;
    for (i = 0; i < h->nsrc; i++)
        h->W[i * HISTORY_ROWS + N] = w[i];
    if (N) {
        size_t k = N - 1;
        for (i = 0; i < h->nsrc; i++)
            h->S[i * HISTORY_ROWS + N] =
                h->S[i * HISTORY_ROWS + k] + h->W[i * HISTORY_ROWS + k] * h->H[k];
        h->prev_uni = h->uni_from;
        if (!(h->Hk[k] == hkey))
            h->uni_from = N;
    } else {
        for (i = 0; i < h->nsrc; i++)
            h->S[i * HISTORY_ROWS] = 0.0;
        h->prev_uni = h->uni_from;
        h->uni_from = 0;
    }
    h->T[N] = t;
    h->H[N] = hh;
    h->Hk[N] = hkey;
    h->N = N + 1;
    return N;
}

static void hist_pop(hist_t *h)
{
    h->N -= 1;
    h->uni_from = h->prev_uni;
}

/* the integral of source s from the first row's start to x (zero input before it) */
static double hist_integral(const hist_t *h, size_t s, double x)
{
    size_t k = search_right(h->T, h->N, x);
    double d;
    k = k ? k - 1 : 0;
    d = x - h->T[k];
    return h->S[s * HISTORY_ROWS + k] + h->W[s * HISTORY_ROWS + k] * (d > 0.0 ? d : 0.0);
}

/* ======================================================================== */
/* the core                                                                 */
/* ======================================================================== */

typedef struct {
    int used;
    unsigned long long stamp;    /* LRU clock */
    unsigned long long gen;      /* changes whenever the slot is refilled */
    int key_e;                   /* step_size_key(h) */
    double key_m;
    double h;                    /* the step size it was computed with */
    double *pref;                /* P: the reference mount it belongs to */
    double *MG;                  /* n x ldz: [Phi | Gamma] */
    size_t *jlo, *jhi;           /* (n + 3) / 4: the columns of MG's row groups (disc_col_ranges) */
    int has_psi;
    double *PsaT, *PsbT;         /* R x ldn: ((Psi0 - Psi1) E)^T, (Psi1 E)^T */
    long long *dm;               /* nu: whole steps of each delay */
    double *dr;                  /* nu: fractions */
    long long K, K_out, Kw;
    int windows;                 /* the uniform (window) path may be taken */
    int modal;                   /* MG and dg are the modal form's (see disc_modal) */
    double *dg;                  /* n: the modal form's diagonal part of Phi */
} disc_t;

struct epw_core {
    const epw_model *m;
    size_t n, nu, ldn, ldz;
    double t0, t;
    int started;
    unsigned long long n_steps, n_redisc, n_disc, n_psi;
    /* what the last step computed beyond a plain step (EPW_WORK_* bits) and
       the processor time it took [s] (issue 19: the FMI layer says it once) */
    int work;
    double work_s;
    double *zbuf[2];
    int zi;                      /* z = zbuf[zi] = [x; u-bar; 0], the next state goes to the other */
    /* the mount */
    double *p, *p_ref, *p_scale; /* P */
    double *dp_col;              /* R */
    size_t *act;                 /* R: the changed columns */
    size_t na;
    double *dp_a;                /* R */
    double rel;
    long long settle;
    /* the reference system A(p_ref), C(p_ref), and room for the next one */
    double *A_ref, *C_ref, *A_new, *C_new;
    double *rowbuf;              /* ldn */
    /* the correction's matrices for (slot, generation, act) */
    int corr_slot;
    unsigned long long corr_gen;
    int corr_ok;
    double *N0, *minv, *Mi, *Mw; /* R x R each */
    size_t *piv;                 /* R */
    int minv_state;              /* 0: to compute, 1: ok, 2: singular */
    double *g, *f, *tmp;         /* R, R, ldn */
    /* the discretisations */
    disc_t cache[CACHE_ENTRIES];
    unsigned long long clock, gens;
    int last_slot;
    unsigned long long last_gen;
    double last_h;
    double seed_h;               /* from a loaded state: the step size of its discretisation */
    hist_t hist;
    double *ubuf;                /* nu */
    int modal;                   /* x (zbuf) holds the modal coordinates s of the model's modal form */
};

/* max(K, K_out) (+ extra) as a row count: beyond HISTORY_ROWS + 1 every use
   (zero rows laid, rows kept) gives the same as the true value */
static size_t rows_needed(const disc_t *d, long long extra)
{
    long long v = (d->K > d->K_out ? d->K : d->K_out) + extra;
    return v > (long long)HISTORY_ROWS + 1 ? (size_t)HISTORY_ROWS + 1 : (size_t)v;
}

static void step_key(double h, int *e, double *mr)
{
    int ee;
    double mm = frexp(h, &ee);
    *e = ee;
    /* Python's round(): half to even, which nearbyint does in the default rounding mode */
    *mr = nearbyint(mm * (1.0 / KEY_REL));
}

static void disc_free(disc_t *d)
{
    free(d->pref);
    free(d->MG);
    free(d->jlo);
    free(d->jhi);
    free(d->PsaT);
    free(d->PsbT);
    free(d->dm);
    free(d->dr);
    free(d->dg);
    memset(d, 0, sizeof *d);
}

void epw_core_free(epw_core *c)
{
    size_t i;
    if (!c)
        return;
    for (i = 0; i < CACHE_ENTRIES; i++)
        disc_free(&c->cache[i]);
    free(c->zbuf[0]);
    free(c->zbuf[1]);
    free(c->p);
    free(c->p_ref);
    free(c->p_scale);
    free(c->dp_col);
    free(c->act);
    free(c->dp_a);
    free(c->A_ref);
    free(c->C_ref);
    free(c->A_new);
    free(c->C_new);
    free(c->rowbuf);
    free(c->N0);
    free(c->minv);
    free(c->Mi);
    free(c->Mw);
    free(c->piv);
    free(c->g);
    free(c->f);
    free(c->tmp);
    free(c->hist.W);
    free(c->hist.S);
    free(c->hist.T);
    free(c->hist.H);
    free(c->hist.Hk);
    free(c->ubuf);
    free(c);
}

/* A(q) = A0 + E diag(dq) F^T and C(q) = C0 + Ec diag(dq) F^T with
   dq = (q - p_export)[column_param], into A, C (as (E * dq) @ F.T in numpy:
   the products E_ic dq_c first, the sum over c, then A0 + it). */
static void assemble_reference(const epw_model *m, const double *q, double *A, double *C,
                               double *row, double *dq)
{
    size_t i, cc, j, ldn = m->ldn;
    for (cc = 0; cc < m->R; cc++)
        dq[cc] = q[m->colp[cc]] - m->p_exp[m->colp[cc]];
    for (i = 0; i < m->n; i++) {
        memset(row, 0, ldn * sizeof(double));
        for (cc = 0; cc < m->R; cc++) {
            double e = m->E[i * m->R + cc] * dq[cc];
            if (e != 0.0)
                axpy4(e, m->FT + cc * ldn, row, ldn);
        }
        for (j = 0; j < ldn; j++)
            A[i * ldn + j] = m->A0[i * ldn + j] + row[j];
    }
    for (i = 0; i < m->ny; i++) {
        memset(row, 0, ldn * sizeof(double));
        for (cc = 0; cc < m->R; cc++) {
            double e = m->Ec[i * m->R + cc] * dq[cc];
            if (e != 0.0)
                axpy4(e, m->FT + cc * ldn, row, ldn);
        }
        for (j = 0; j < ldn; j++)
            C[i * ldn + j] = m->C0[i * ldn + j] + row[j];
    }
}

/* DiscreteStepper._dp_changed: the changed columns and dp for p - p_ref */
static void dp_changed(epw_core *c)
{
    const epw_model *m = c->m;
    size_t cc, na = 0, i;
    int same = 1;
    for (cc = 0; cc < m->R; cc++) {
        double d = c->p[m->colp[cc]] - c->p_ref[m->colp[cc]];
        c->dp_col[cc] = d;
        if (d != 0.0) {
            if (na >= c->na || c->act[na] != cc)
                same = 0;
            c->act[na] = cc;
            c->dp_a[na] = d;
            na++;
        }
    }
    if (na != c->na)
        same = 0;
    if (!same)
        c->corr_ok = 0;
    c->na = na;
    c->settle = 0;
    c->minv_state = 0;
    c->rel = 0.0;
    if (na)
        for (i = 0; i < m->P; i++) {
            double r = fabs(c->p[i] - c->p_ref[i]) / c->p_scale[i];
            if (i == 0 || r > c->rel)
                c->rel = r;
        }
}

static void set_reference_scale(epw_core *c)
{
    size_t i;
    for (i = 0; i < c->m->P; i++) {
        double a = fabs(c->p_ref[i]);
        c->p_scale[i] = a > c->m->floor_[i] ? a : c->m->floor_[i];
    }
}

static void core_rest(epw_core *c, double t0)
{
    const epw_model *m = c->m;
    size_t i;
    int export_ref = 1;
    c->t0 = t0;
    c->t = t0;
    c->started = 0;
    c->n_steps = 0;
    c->n_redisc = 0;
    memset(c->zbuf[0], 0, c->ldz * sizeof(double));
    memset(c->zbuf[1], 0, c->ldz * sizeof(double));
    c->zi = 0;
    hist_clear(&c->hist);
    for (i = 0; i < m->P; i++)
        if (!(c->p_ref[i] == m->p_exp[i]))
            export_ref = 0;
    if (!export_ref)   /* back to the export's own matrices */
        memcpy(c->A_ref, m->A0, m->n * m->ldn * sizeof(double));
    if (!export_ref)
        memcpy(c->C_ref, m->C0, m->ny * m->ldn * sizeof(double));
    memcpy(c->p, m->p_exp, m->P * sizeof(double));
    memcpy(c->p_ref, m->p_exp, m->P * sizeof(double));
    set_reference_scale(c);
    c->na = 0;
    c->corr_ok = 0;
    dp_changed(c);
    c->last_slot = -1;
    c->last_h = 0.0;
    c->seed_h = 0.0;
    c->modal = m->modal;      /* at the export mount: the modal form, where the blob has it */
}

epw_core *epw_core_new(const epw_model *m, double t0)
{
    epw_core *c;
    size_t n, R, P;
    if (!m)
        return NULL;
    c = (epw_core *)calloc(1, sizeof *c);
    if (!c)
        return NULL;
    n = m->n;
    R = m->R;
    P = m->P;
    c->m = m;
    c->n = n;
    c->nu = m->nu;
    c->ldn = m->ldn;
    c->ldz = pad4(n + m->nu);
    c->zbuf[0] = (double *)xcalloc(c->ldz, sizeof(double));
    c->zbuf[1] = (double *)xcalloc(c->ldz, sizeof(double));
    c->p = (double *)xcalloc(P, sizeof(double));
    c->p_ref = (double *)xcalloc(P, sizeof(double));
    c->p_scale = (double *)xcalloc(P, sizeof(double));
    c->dp_col = (double *)xcalloc(R, sizeof(double));
    c->act = (size_t *)xcalloc(R, sizeof(size_t));
    c->dp_a = (double *)xcalloc(R, sizeof(double));
    c->A_ref = (double *)xcalloc(n * c->ldn, sizeof(double));
    c->C_ref = (double *)xcalloc(m->ny * c->ldn, sizeof(double));
    c->A_new = (double *)xcalloc(n * c->ldn, sizeof(double));
    c->C_new = (double *)xcalloc(m->ny * c->ldn, sizeof(double));
    c->rowbuf = (double *)xcalloc(c->ldn, sizeof(double));
    c->N0 = (double *)xcalloc(R * R, sizeof(double));
    c->minv = (double *)xcalloc(R * R, sizeof(double));
    c->Mi = (double *)xcalloc(R * pad4(R), sizeof(double));
    c->Mw = (double *)xcalloc(R * pad4(R), sizeof(double));
    c->piv = (size_t *)xcalloc(R, sizeof(size_t));
    c->g = (double *)xcalloc(R, sizeof(double));
    c->f = (double *)xcalloc(R, sizeof(double));
    c->tmp = (double *)xcalloc(c->ldn, sizeof(double));
    c->hist.nsrc = m->nphys;
    c->hist.W = (double *)xcalloc(m->nphys * HISTORY_ROWS, sizeof(double));
    c->hist.S = (double *)xcalloc(m->nphys * HISTORY_ROWS, sizeof(double));
    c->hist.T = (double *)xcalloc(HISTORY_ROWS, sizeof(double));
    c->hist.H = (double *)xcalloc(HISTORY_ROWS, sizeof(double));
    c->hist.Hk = (double *)xcalloc(HISTORY_ROWS, sizeof(double));
    c->ubuf = (double *)xcalloc(m->nu, sizeof(double));
    if (!c->zbuf[0] || !c->zbuf[1] || !c->p || !c->p_ref || !c->p_scale || !c->dp_col ||
        !c->act || !c->dp_a || !c->A_ref || !c->C_ref || !c->A_new || !c->C_new || !c->rowbuf ||
        !c->N0 || !c->minv || !c->Mi || !c->Mw || !c->piv || !c->g || !c->f || !c->tmp ||
        !c->hist.W || !c->hist.S || !c->hist.T || !c->hist.H || !c->hist.Hk || !c->ubuf) {
        epw_core_free(c);
        return NULL;
    }
    memcpy(c->A_ref, m->A0, n * c->ldn * sizeof(double));
    memcpy(c->C_ref, m->C0, m->ny * c->ldn * sizeof(double));
    memcpy(c->p_ref, m->p_exp, P * sizeof(double));   /* core_rest then sees the export mount */
    c->corr_slot = -1;
    core_rest(c, t0);
    return c;
}

void epw_core_reset(epw_core *c, double t0) { core_rest(c, t0); }

double epw_core_time(const epw_core *c) { return c->t; }
size_t epw_core_n_steps(const epw_core *c) { return (size_t)c->n_steps; }
size_t epw_core_n_rediscretisations(const epw_core *c) { return (size_t)c->n_redisc; }
size_t epw_core_n_discretisations(const epw_core *c) { return (size_t)c->n_disc; }
size_t epw_core_n_hold_integrals(const epw_core *c) { return (size_t)c->n_psi; }

int epw_core_last_work(const epw_core *c, double *seconds)
{
    if (seconds)
        *seconds = c->work ? c->work_s : 0.0;
    return c->work;
}

/* processor time since t0 [s]; 0 where the clock is not available */
static double seconds_since(clock_t t0)
{
    clock_t t1 = clock();
    if (t0 == (clock_t)-1 || t1 == (clock_t)-1)
        return 0.0;
    return (double)(t1 - t0) / (double)CLOCKS_PER_SEC;
}

void epw_core_get_x(const epw_core *c, double *x)
{
    const double *z = c->zbuf[c->zi];
    size_t i;
    if (!c->modal) {
        memcpy(x, z, c->n * sizeof(double));
        return;
    }
    for (i = 0; i < c->n; i++)          /* x = Pm s */
        x[i] = dot_n(c->m->Pm + i * c->m->ldn, z, c->n);
}

int epw_core_modal(const epw_core *c) { return c->modal; }

/* Step in the system's own coordinates from now on: x = Pm s (an exact
   re-discretisation at a new mount, or a step size where the modal form
   fails its check).  The product costs one dense step; the state then
   carries its round-off. */
static void leave_modal(epw_core *c)
{
    double *z = c->zbuf[c->zi];
    if (!c->modal)
        return;
    epw_core_get_x(c, c->tmp);
    memcpy(z, c->tmp, c->n * sizeof(double));
    c->modal = 0;
    c->last_slot = -1;        /* the modal discretisation is not this one's any more */
}

void epw_core_set_mount(epw_core *c, const double *p)
{
    size_t i;
    int changed = 0;
    for (i = 0; i < c->m->P; i++)
        if (p[i] != c->p[i]) {
            changed = 1;
            break;
        }
    if (!changed)
        return;
    memcpy(c->p, p, c->m->P * sizeof(double));
    dp_changed(c);
}

/* ---- discretisations ---- */

static int pref_equal(const double *a, const double *b, size_t P)
{
    size_t i;
    for (i = 0; i < P; i++)
        if (!(a[i] == b[i]))
            return 0;
    return 1;
}

/* [Phi | Gamma] of A (n x ldn) and the model's B over h into d->MG */
static int disc_zoh(const epw_model *m, const double *A, double h, double *MG, size_t ldz)
{
    size_t n = m->n, nu = m->nu, k = n + nu, ld = pad4(k), i, j;
    double *w = (double *)calloc(expm_work_size(k, ld), sizeof(double));
    double *res;
    if (!w)
        return -1;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++)
            w[i * ld + j] = A[i * m->ldn + j] * h;
        for (j = 0; j < nu; j++)
            w[i * ld + n + j] = m->B[i * nu + j] * h;
    }
    res = expm_inplace(k, ld, w);
    for (i = 0; i < n; i++)
        memcpy(MG + i * ldz, res + i * ld, ld * sizeof(double));
    free(w);
    return 0;
}

/* delays as whole steps m and fractions r (stepping.delay_split) and the
   window sizes of _Discrete */
static void disc_delays(const epw_model *m, disc_t *d)
{
    size_t j, nu = m->nu;
    long long mmax = 0, mmin = 0, pmax = 0;
    for (j = 0; j < nu; j++) {
        double q = m->delays[j] / d->h, mm, r;
        long long mi, pi;
        mm = floor(q + SNAP_TOL);
        if (!(mm < 1e15))          /* a step size far below the delays: no window anyway */
            mm = 1e15;
        r = q - mm;
        if (r < SNAP_TOL)
            r = 0.0;
        if (r > 1.0 - SNAP_TOL) {
            mm += 1.0;
            r = 0.0;
        }
        mi = (long long)mm;
        d->dm[j] = mi;
        d->dr[j] = r;
        pi = r > 0.0 ? mi + 1 : mi;
        if (j == 0 || mi > mmax)
            mmax = mi;
        if (j == 0 || mi < mmin)
            mmin = mi;
        if (j == 0 || pi > pmax)
            pmax = pi;
    }
    d->K = nu ? mmax + 2 : 2;
    d->K_out = nu ? pmax + 1 : 1;
    d->Kw = d->K - (nu ? mmin : 0);
    d->windows = nu > 0 && d->K <= (long long)(HISTORY_ROWS / 4);
}

/* ---- the modal form ---- */
/*
 * With the blob's modal form (FLAG_MODAL, at the export mount: native_blob.py
 * and discretise.integrator_split_form), s = [pairs | real roots |
 * integrators] and x = Pm s.  The integrators are the states whose column
 * of A is exactly zero (the plunge displacement: nothing depends on it), a
 * structure; the rest is A's eigenbasis, a complex pair's coordinate
 * z = Re z + i Im z with z' = lambda z + (w B) u.  Over a step of h with the
 * held u-bar (issue 10's zero-order hold, exactly):
 *
 *     z+   = e^{lambda h} z + h phi1(lambda h) (w B) u-bar,
 *     x_J+ = x_J + Re(r h phi1(lambda h) z) + (Re(r h^2 phi2(lambda h) (w B)) + h B_J) u-bar
 *            (summed over the modes; r the integrator's rate per mode, Rs),
 *
 * phi1(z) = (e^z - 1)/z, phi2(z) = (e^z - 1 - z)/z^2.  MG holds the product
 * part ([0 | Gamma_s] in the modal rows, the integrators' whole rows) and dg
 * the diagonal part (disc_modal_diag).  Issue 23 admits the form at 1e-8 of
 * each output's peak; it is checked against the dense exponential at each new
 * step size (modal_check) and left for the dense form where it misses.
 */
#define MODAL_CHECK_STEPS 256   /* steps of a random input in the check */
#define MODAL_CHECK_TOL 1e-9    /* largest |y_modal - y_dense| / peak |y_dense| of an output */

/*
 * e^{L h}, h phi1(L h) and h^2 phi2(L h) of a k x k block L (k = 2: a pair's
 * [[Re, -Im], [Im, Re]], the real form of lambda; k = 1: a real root) from one
 * exponential of [[L h, I h, 0], [0, 0, I h], [0, 0, 0]] (the dense
 * discretisation's own expm_inplace): arithmetic alone, so every platform's
 * binary computes the same bits (libm's exp, sin and cos differ between
 * glibc and the win64 runtime in their last bits).  E, G1, G2: k x k, row-major.
 */
static void block_phis(const double *L, size_t k, double h, double *E, double *G1, double *G2,
                       double *G3)
{
    double w[8 * 8 * 8 + 2 * 8 + 8], *res;
    size_t K = 4 * k, ld = 8, i, j;
    memset(w, 0, sizeof w);
    for (i = 0; i < k; i++) {
        for (j = 0; j < k; j++)
            w[i * ld + j] = L[i * k + j] * h;
        w[i * ld + k + i] = h;
        w[(k + i) * ld + 2 * k + i] = h;
        w[(2 * k + i) * ld + 3 * k + i] = h;
    }
    res = expm_inplace(K, ld, w);
    for (i = 0; i < k; i++)
        for (j = 0; j < k; j++) {
            E[i * k + j] = res[i * ld + j];
            G1[i * k + j] = res[i * ld + k + j];
            G2[i * k + j] = res[i * ld + 2 * k + j];
            G3[i * k + j] = res[i * ld + 3 * k + j];
        }
}

/* block nb of the modal form: its size, first row and real form L of its root(s) */
static size_t modal_block(const epw_model *m, size_t nb, size_t *r0, double *L)
{
    if (nb < m->npair) {
        double re = m->mlam[2 * nb], im = m->mlam[2 * nb + 1];
        *r0 = 2 * nb;
        L[0] = re;
        L[1] = -im;
        L[2] = im;
        L[3] = re;
        return 2;
    }
    *r0 = 2 * m->npair + (nb - m->npair);
    L[0] = m->mlamr[nb - m->npair];
    return 1;
}

/* MG (n x ldz) and dg (n) of the modal form for d->h (see above) */
static void disc_modal(const epw_model *m, disc_t *d, size_t ldz)
{
    size_t n = m->n, nu = m->nu, np = m->npair, nr = m->nreal, ni = m->nint, nrest = n - ni;
    size_t k, j, q, a, ldn = m->ldn, nb;
    double h = d->h, *MG = d->MG;
    memset(MG, 0, n * ldz * sizeof(double));
    /* the blocks: pairs (2 x 2), then real roots (1 x 1); r0 the block's first row */
    for (nb = 0; nb < np + nr; nb++) {
        size_t r0, kk;
        double L[4], E[4], G1[4], G2[4], G3[4];
        kk = modal_block(m, nb, &r0, L);
        block_phis(L, kk, h, E, G1, G2, G3);
        d->dg[r0] = E[0];                  /* a pair: Re and Im of e^{lambda h} */
        if (kk == 2)
            d->dg[r0 + 1] = E[2];
        for (a = 0; a < kk; a++)           /* Gamma_s = h phi1 Bs */
            for (j = 0; j < nu; j++) {
                double v = 0.0;
                for (k = 0; k < kk; k++)
                    v += G1[a * kk + k] * m->Bs[(r0 + k) * nu + j];
                MG[(r0 + a) * ldz + n + j] = v;
            }
        for (q = 0; q < ni; q++) {         /* the integrators: Rs h phi1 and Rs h^2 phi2 Bs */
            const double *rq = m->Rs + q * ldn + r0;
            double *row = MG + (nrest + q) * ldz;
            for (k = 0; k < kk; k++) {
                double v = 0.0;
                for (a = 0; a < kk; a++)
                    v += rq[a] * G1[a * kk + k];
                row[r0 + k] = v;
            }
            for (j = 0; j < nu; j++) {
                double v = 0.0;
                for (a = 0; a < kk; a++)
                    for (k = 0; k < kk; k++)
                        v += rq[a] * G2[a * kk + k] * m->Bs[(r0 + k) * nu + j];
                row[n + j] += v;
            }
        }
    }
    for (q = 0; q < ni; q++) {
        double *row = MG + (nrest + q) * ldz;
        row[nrest + q] = 1.0;
        d->dg[nrest + q] = 0.0;
        for (j = 0; j < nu; j++)
            row[n + j] += h * m->Bs[(nrest + q) * nu + j];
    }
}

/* zn += the diagonal part of the modal Phi times z (after zn = MG z) */
static void disc_modal_diag(const epw_model *m, const disc_t *d, const double *z, double *zn)
{
    size_t i, np = m->npair, r0 = 2 * np, r1 = r0 + m->nreal;
    const double *dg = d->dg;
    for (i = 0; i < np; i++) {
        double a = dg[2 * i], b = dg[2 * i + 1], zr = z[2 * i], zi = z[2 * i + 1];
        zn[2 * i] += a * zr - b * zi;
        zn[2 * i + 1] += b * zr + a * zi;
    }
    for (i = r0; i < r1; i++)
        zn[i] += dg[i] * z[i];
}

/* uniform in [-1, 1) from a xorshift64 generator (the check's input: any
   input that moves every mode will do; fixed, so the check is repeatable) */
static double check_uniform(uint64_t *st)
{
    uint64_t x = *st;
    x ^= x << 13;
    x ^= x >> 7;
    x ^= x << 17;
    *st = x;
    return (double)(x >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

/* Whether the modal form of d reproduces the dense exponential of A_ref at
   d->h to MODAL_CHECK_TOL of each output's peak over MODAL_CHECK_STEPS
   steps of a random input (discretise._modal_holds): 1 yes, 0 no, -1 out of
   memory.  The eigenvectors' round-off couples the modes a little every
   step; this measures what it does to the outputs. */
static int modal_check(epw_core *c, const disc_t *d)
{
    const epw_model *m = c->m;
    size_t n = m->n, nu = m->nu, ny = m->ny, ldz = c->ldz, ldn = m->ldn, g4 = (n + 3) / 4;
    size_t k, i, j;
    double *Md = (double *)calloc(n * ldz, sizeof(double));
    double *buf = (double *)calloc(4 * ldz + 2 * ny, sizeof(double));
    size_t *lo = (size_t *)calloc(2 * g4, sizeof(size_t));
    int ok = 1;
    uint64_t st = 0x9E3779B97F4A7C15ull;
    if (!Md || !buf || !lo || disc_zoh(m, c->A_ref, d->h, Md, ldz)) {
        free(Md);
        free(buf);
        free(lo);
        return -1;
    }
    {
        double *za = buf, *zb = buf + ldz, *sa = buf + 2 * ldz, *sb = buf + 3 * ldz;
        double *err = buf + 4 * ldz, *peak = err + ny, *t;
        disc_col_ranges(Md, ldz, n, lo, lo + g4);
        for (k = 0; k < MODAL_CHECK_STEPS; k++) {
            for (j = 0; j < nu; j++)
                za[n + j] = sa[n + j] = check_uniform(&st);
            rows_dot4(Md, ldz, za, zb, n, lo, lo + g4);
            rows_dot4(d->MG, ldz, sa, sb, n, d->jlo, d->jhi);
            disc_modal_diag(m, d, sa, sb);
            t = za;
            za = zb;
            zb = t;
            t = sa;
            sa = sb;
            sb = t;
            for (i = 0; i < ny; i++) {
                double yd = dot_n(m->C0 + i * ldn, za, n), ym = dot_n(m->Cs + i * ldn, sa, n);
                double e = fabs(ym - yd);
                if (!isfinite(yd) || !isfinite(ym))
                    ok = 0;
                if (e > err[i])
                    err[i] = e;
                if (fabs(yd) > peak[i])
                    peak[i] = fabs(yd);
            }
        }
        for (i = 0; i < ny; i++)
            if (!(err[i] <= MODAL_CHECK_TOL * peak[i]))
                ok = 0;
    }
    free(Md);
    free(buf);
    free(lo);
    return ok;
}

/* the discretisation of step h for the reference pref with matrix A (cached) */
static disc_t *disc_get(epw_core *c, double h, const double *pref, const double *A, int *oom)
{
    const epw_model *m = c->m;
    int e, s, pick = -1;
    double mr;
    disc_t *d;
    *oom = 0;
    step_key(h, &e, &mr);
    for (s = 0; s < CACHE_ENTRIES; s++) {
        d = &c->cache[s];
        if (d->used && d->key_e == e && d->key_m == mr && d->modal == c->modal &&
            pref_equal(d->pref, pref, m->P)) {
            d->stamp = ++c->clock;
            return d;
        }
    }
    for (s = 0; s < CACHE_ENTRIES; s++) {   /* an empty slot, else the least recently used */
        d = &c->cache[s];
        if (!d->used) {
            pick = s;
            break;
        }
        if (pick < 0 || d->stamp < c->cache[pick].stamp)
            pick = s;
    }
    d = &c->cache[pick];
    d->used = 0;
    if (!d->MG) {
        d->MG = (double *)xcalloc(m->n * c->ldz, sizeof(double));
        d->pref = (double *)xcalloc(m->P, sizeof(double));
        d->dm = (long long *)xcalloc(m->nu, sizeof(long long));
        d->dr = (double *)xcalloc(m->nu, sizeof(double));
        d->jlo = (size_t *)xcalloc((m->n + 3) / 4, sizeof(size_t));
        d->jhi = (size_t *)xcalloc((m->n + 3) / 4, sizeof(size_t));
        d->dg = (double *)xcalloc(m->n, sizeof(double));
        if (!d->MG || !d->pref || !d->dm || !d->dr || !d->jlo || !d->jhi || !d->dg) {
            disc_free(d);
            *oom = 1;
            return NULL;
        }
    }
    /* a state loaded from bytes names the step size its discretisation was made
       with: use it for that key, so that the continuation is bit for bit */
    d->h = h;
    if (c->seed_h > 0.0 && pref == c->p_ref) {
        int se;
        double sm;
        step_key(c->seed_h, &se, &sm);
        if (se == e && sm == mr)
            d->h = c->seed_h;
        c->seed_h = 0.0;
    }
    {
        clock_t t0 = clock();
        d->modal = 0;
        if (c->modal) {
            /* in modal coordinates the reference is the export mount: its modal form,
               if it passes the check at this step size (else the dense form, from now on) */
            int ok;
            d->modal = 1;
            disc_modal(m, d, c->ldz);
            disc_col_ranges(d->MG, c->ldz, m->n, d->jlo, d->jhi);
            ok = modal_check(c, d);
            if (ok < 0) {
                *oom = 1;
                return NULL;
            }
            if (!ok) {
                leave_modal(c);
                d->modal = 0;
            }
        }
        if (!d->modal) {
            if (disc_zoh(m, A, d->h, d->MG, c->ldz)) {
                *oom = 1;
                return NULL;
            }
            disc_col_ranges(d->MG, c->ldz, m->n, d->jlo, d->jhi);
        }
        c->work_s += seconds_since(t0);
    }
    memcpy(d->pref, pref, m->P * sizeof(double));
    d->key_e = e;
    d->key_m = mr;
    d->has_psi = 0;
    disc_delays(m, d);
    d->gen = ++c->gens;
    d->stamp = ++c->clock;
    d->used = 1;
    c->n_disc++;
    return d;
}

/*
 * The hold integrals of the modal form: Psi0 = h phi1(A h) and Psi1 =
 * h phi2(A h) of A in s, block by block (block_phis: h phi1, h^2 phi2,
 * h^3 phi3 of each root's block L).  A in s is [[Lambda, 0], [Rs, 0]], so an
 * integrator's row of f(A) = sum_k c_k A^k is [Rs g(Lambda), c_0] with g(L) =
 * sum_{k>=1} c_k L^(k-1): Psi0's is [Rs h^2 phi2, h] and Psi1's [Rs h^3 phi3 / h,
 * h / 2] (times Es = Pmi E).  Into d->PsaT, d->PsbT as disc_psi.
 */
static void disc_psi_modal(const epw_model *m, disc_t *d, size_t ldn)
{
    size_t n = m->n, R = m->R, np = m->npair, nr = m->nreal, ni = m->nint, nrest = n - ni;
    size_t nb, a, k, q, cc;
    double h = d->h;
    memset(d->PsaT, 0, R * ldn * sizeof(double));
    memset(d->PsbT, 0, R * ldn * sizeof(double));
    for (nb = 0; nb < np + nr; nb++) {
        size_t r0, kk;
        double L[4], E[4], G1[4], G2[4], G3[4];
        kk = modal_block(m, nb, &r0, L);
        block_phis(L, kk, h, E, G1, G2, G3);
        for (cc = 0; cc < R; cc++) {
            for (a = 0; a < kk; a++) {
                double p0 = 0.0, p1 = 0.0;
                for (k = 0; k < kk; k++) {
                    double e = m->Es[(r0 + k) * R + cc];
                    p0 += G1[a * kk + k] * e;
                    p1 += G2[a * kk + k] / h * e;
                }
                d->PsaT[cc * ldn + r0 + a] = p0 - p1;
                d->PsbT[cc * ldn + r0 + a] = p1;
            }
            for (q = 0; q < ni; q++) {
                const double *rq = m->Rs + q * ldn + r0;
                double p0 = 0.0, p1 = 0.0;
                for (a = 0; a < kk; a++)
                    for (k = 0; k < kk; k++) {
                        double e = m->Es[(r0 + k) * R + cc];
                        p0 += rq[a] * G2[a * kk + k] * e;
                        p1 += rq[a] * G3[a * kk + k] / h * e;
                    }
                /* summed over the blocks here, the integrator's own column below */
                d->PsaT[cc * ldn + nrest + q] += p0 - p1;
                d->PsbT[cc * ldn + nrest + q] += p1;
            }
        }
    }
    for (cc = 0; cc < R; cc++)
        for (q = 0; q < ni; q++) {
            double e = m->Es[(nrest + q) * R + cc];
            d->PsaT[cc * ldn + nrest + q] += h * e - 0.5 * h * e;
            d->PsbT[cc * ldn + nrest + q] += 0.5 * h * e;
        }
}

/* (Psi0 - Psi1) E and Psi1 E of d (the current reference A_ref; in s for a
   modal d), computed on first use */
static int disc_psi(epw_core *c, disc_t *d)
{
    const epw_model *m = c->m;
    size_t n = m->n, R = m->R, k = n + 2 * R, ld = pad4(k), i, cc, ldn = c->ldn;
    double *w, *res, h = d->h;
    clock_t t0;
    if (d->has_psi)
        return 0;
    if (!d->PsaT) {
        d->PsaT = (double *)xcalloc(R * ldn, sizeof(double));
        d->PsbT = (double *)xcalloc(R * ldn, sizeof(double));
        if (!d->PsaT || !d->PsbT) {
            free(d->PsaT);
            free(d->PsbT);
            d->PsaT = d->PsbT = NULL;
            return -1;
        }
    }
    if (d->modal) {
        t0 = clock();
        disc_psi_modal(m, d, ldn);
        d->has_psi = 1;
        c->n_psi++;
        c->work |= EPW_WORK_MOUNT;
        c->work_s += seconds_since(t0);
        return 0;
    }
    w = (double *)calloc(expm_work_size(k, ld), sizeof(double));
    if (!w)
        return -1;
    t0 = clock();
    /* expm([[A h, E h, 0], [0, 0, I], [0, 0, 0]]) = [[Phi, Psi0 E, Psi1 E], ...] */
    for (i = 0; i < n; i++) {
        for (cc = 0; cc < n; cc++)
            w[i * ld + cc] = c->A_ref[i * ldn + cc] * h;
        for (cc = 0; cc < R; cc++)
            w[i * ld + n + cc] = m->E[i * R + cc] * h;
    }
    for (cc = 0; cc < R; cc++)
        w[(n + cc) * ld + n + R + cc] = 1.0;
    res = expm_inplace(k, ld, w);
    for (cc = 0; cc < R; cc++)
        for (i = 0; i < n; i++) {
            double p0 = res[i * ld + n + cc], p1 = res[i * ld + n + R + cc];
            d->PsaT[cc * ldn + i] = p0 - p1;
            d->PsbT[cc * ldn + i] = p1;
        }
    free(w);
    d->has_psi = 1;
    c->n_psi++;
    c->work |= EPW_WORK_MOUNT;        /* hold integrals are needed for a mount change only */
    c->work_s += seconds_since(t0);
    return 0;
}

/* N0 = F_a Psi1 E_a for the changed columns and (I - diag(dp) N0)^-1 diag(dp)
   (DiscreteStepper._correction); returns -1 when out of memory */
static int correction_prepare(epw_core *c, disc_t *d)
{
    size_t na = c->na, a, b, ldn = c->ldn, n = c->n;
    int slot = (int)(d - c->cache);
    if (!(c->corr_ok && c->corr_slot == slot && c->corr_gen == d->gen)) {
        if (disc_psi(c, d))
            return -1;
        for (a = 0; a < na; a++)
            for (b = 0; b < na; b++)
                c->N0[a * na + b] = dot_n((d->modal ? c->m->FTs : c->m->FT) + c->act[a] * ldn,
                                          d->PsbT + c->act[b] * ldn, n);
        c->corr_ok = 1;
        c->corr_slot = slot;
        c->corr_gen = d->gen;
        c->minv_state = 0;
    }
    if (c->minv_state == 0) {
        if (na == 1) {           /* one column changed: a scalar */
            double x = c->dp_a[0] * c->N0[0];
            double mm = 1.0 - x;
            int ok = fabs(mm) > 1e-12 * (1.0 + fabs(x));
            if (ok)
                c->minv[0] = c->dp_a[0] / mm;
            c->minv_state = ok ? 1 : 2;
        } else {
            size_t ldr = pad4(na);
            double *Mi = c->Mi, *X = c->Mw, n1 = 0.0, n2 = 0.0;
            int ok = 1;
            memset(Mi, 0, na * ldr * sizeof(double));
            memset(X, 0, na * ldr * sizeof(double));
            for (a = 0; a < na; a++) {
                for (b = 0; b < na; b++)
                    Mi[a * ldr + b] = (a == b ? 1.0 : 0.0) - c->dp_a[a] * c->N0[a * na + b];
                X[a * ldr + a] = 1.0;
            }
            for (b = 0; b < na; b++) {   /* ||Mi||_1 before the factorisation overwrites it */
                double sum = 0.0;
                for (a = 0; a < na; a++)
                    sum += fabs(Mi[a * ldr + b]);
                if (sum > n1)
                    n1 = sum;
            }
            if (lu_factor(na, ldr, Mi, c->piv))
                ok = 0;
            else
                lu_solve(na, ldr, Mi, c->piv, X, ldr);
            if (ok) {
                for (b = 0; b < na; b++) {
                    double sum = 0.0;
                    for (a = 0; a < na; a++) {
                        double v = X[a * ldr + b];
                        if (!isfinite(v))
                            ok = 0;
                        sum += fabs(v);
                    }
                    if (sum > n2)
                        n2 = sum;
                }
                /* a cheap condition estimate (1-norms), as DiscreteStepper */
                if (!(n1 * n2 <= 1e12))
                    ok = 0;
            }
            if (ok)
                for (a = 0; a < na; a++)
                    for (b = 0; b < na; b++)
                        c->minv[a * na + b] = X[a * ldr + b] * c->dp_a[b];
            c->minv_state = ok ? 1 : 2;
        }
    }
    return 0;
}

int epw_core_prepare(epw_core *c, double h, char *msg, size_t msglen)
{
    int oom = 0;
    if (!(h > 0.0) || !isfinite(h)) {
        set_msg(msg, msglen, "step size h = %g is not allowed (allowed: finite, > 0 s)", h);
        return EPW_ERROR;
    }
    if (!disc_get(c, h, c->p_ref, c->A_ref, &oom)) {
        set_msg(msg, msglen, "out of memory for the discretisation at h = %g s", h);
        return EPW_ERROR;
    }
    return EPW_OK;
}

/* the physical inputs' time average over [a, a + h) of channel j (non-uniform path) */
static double channel_average(const epw_core *c, size_t j, double h)
{
    const epw_model *m = c->m;
    double a = c->t - m->delays[j];
    size_t s = (size_t)m->src[j];
    return (hist_integral(&c->hist, s, a + h) - hist_integral(&c->hist, s, a)) / h;
}

int epw_core_step(epw_core *c, const double *u_phys, double h, char *msg, size_t msglen)
{
    const epw_model *m = c->m;
    size_t n = c->n, nu = c->nu, ldz = c->ldz, i, a, j;
    int redisc = 0, oom = 0, laid = 0;
    disc_t *d;
    double *A_use, *z, *zn, keep_time, ss;
    size_t N, cap0 = 0, uni0 = 0, prev0 = 0;
    long long lo, settle_new = c->settle;
    unsigned long long disc0 = c->n_disc;

    c->work = 0;
    c->work_s = 0.0;
    if (!(h > 0.0) || !isfinite(h)) {
        set_msg(msg, msglen, "step size h = %g is not allowed (allowed: finite, > 0 s)", h);
        return EPW_ERROR;
    }
    if (c->na) {
        settle_new = c->settle + 1;
        if (settle_new > SETTLE_STEPS || c->rel > REL_CHANGE_MAX)
            redisc = 1;
    }
again:
    if (redisc) {
        /* the exact system at the current p becomes the reference (committed
           with the step, so that a refused step leaves everything as it was
           but the coordinates: the modal form is the export mount's, so the
           state leaves it here, x = Pm s, for good) */
        leave_modal(c);
        assemble_reference(m, c->p, c->A_new, c->C_new, c->rowbuf, c->g);
        A_use = c->A_new;
        d = disc_get(c, h, c->p, A_use, &oom);
    } else if (h == c->last_h && c->last_slot >= 0 && c->cache[c->last_slot].used &&
               c->cache[c->last_slot].gen == c->last_gen) {
        A_use = c->A_ref;
        d = &c->cache[c->last_slot];
    } else {
        A_use = c->A_ref;
        d = disc_get(c, h, c->p_ref, A_use, &oom);
    }
    if (!d) {
        set_msg(msg, msglen, "out of memory for the discretisation at h = %g s", h);
        return EPW_ERROR;
    }
    /* a discretisation computed now: for the new mount, or for a step size new
       at this reference mount (disc_get timed it) */
    if (c->n_disc != disc0)
        c->work |= redisc ? EPW_WORK_MOUNT : EPW_WORK_STEP_SIZE;
    if (!c->started) {
        cap0 = c->hist.cap;
        hist_lay_zero_rows(&c->hist, c->t0, d->h, rows_needed(d, 0));
        laid = 1;
    }
    uni0 = c->hist.uni_from;
    prev0 = c->hist.prev_uni;
    keep_time = c->t - m->tau_max - 2.0 * h;
    N = hist_push(&c->hist, u_phys, c->t, h, d->h, keep_time, rows_needed(d, 1));

    z = c->zbuf[c->zi];
    zn = c->zbuf[1 - c->zi];
    lo = (long long)N - d->K + 1;
    /* the channels' averages over the step */
    if (nu && d->windows && lo >= (long long)c->hist.uni_from && lo >= 0) {
        /* a run of equal steps: the delayed held signal over the step is the
           window formula of _Discrete (G = Gamma S) */
        const hist_t *hs = &c->hist;
        for (j = 0; j < nu; j++) {
            const double *W = hs->W + (size_t)m->src[j] * HISTORY_ROWS;
            size_t r0 = N - (size_t)d->dm[j];
            double r = d->dr[j];
            z[n + j] = (1.0 - r) * W[r0] + r * W[r0 - 1];
        }
    } else {
        for (j = 0; j < nu; j++)
            z[n + j] = channel_average(c, j, h);
    }
    /* x_{k+1} = Phi x_k + Gamma u-bar: one product [Phi | Gamma] [x; u-bar] */
    rows_dot4(d->MG, ldz, z, zn, n, d->jlo, d->jhi);
    if (d->modal)
        disc_modal_diag(m, d, z, zn);
    /* the mount correction over the changed columns */
    if (!redisc && c->na) {
        const double *FT = d->modal ? m->FTs : m->FT;    /* F^T x = FTs s */
        size_t ldn = c->ldn, na = c->na;
        if (correction_prepare(c, d)) {
            oom = 1;
            goto undo;
        }
        if (c->minv_state == 2) {   /* the implicit system is singular: be exact instead */
            hist_pop(&c->hist);
            c->hist.uni_from = uni0;
            c->hist.prev_uni = prev0;
            if (laid) {
                c->hist.N = 0;
                c->hist.cap = cap0;
                c->hist.uni_from = 0;
            }
            redisc = 1;
            goto again;
        }
        for (a = 0; a < na; a++)                 /* f_k = dp F_a x_k */
            c->f[a] = c->dp_a[a] * dot_n(FT + c->act[a] * ldn, z, n);
        memset(c->tmp, 0, ldn * sizeof(double));
        for (a = 0; a < na; a++)
            axpy4(c->f[a], d->PsaT + c->act[a] * ldn, c->tmp, ldn);
        for (i = 0; i < n; i++)                  /* r = Phi x + Gamma u + (Psi0 - Psi1) E_a f_k */
            zn[i] += c->tmp[i];
        for (a = 0; a < na; a++)
            c->g[a] = dot_n(FT + c->act[a] * ldn, zn, n);
        for (a = 0; a < na; a++)                 /* f_{k+1} */
            c->f[a] = dot_n(c->minv + a * na, c->g, na);
        memset(c->tmp, 0, ldn * sizeof(double));
        for (a = 0; a < na; a++)
            axpy4(c->f[a], d->PsbT + c->act[a] * ldn, c->tmp, ldn);
        for (i = 0; i < n; i++)
            zn[i] += c->tmp[i];
    }
    ss = 0.0;
    for (i = 0; i < n; i++)
        ss += zn[i] * zn[i];
    if (!isfinite(ss)) {
        set_msg(msg, msglen, "the step at t = %.17g s would make the state non-finite (the "
                "response grows without bound)", c->t);
        hist_pop(&c->hist);
        c->hist.uni_from = uni0;
        c->hist.prev_uni = prev0;
        if (laid) {
            c->hist.N = 0;
            c->hist.cap = cap0;
            c->hist.uni_from = 0;
        }
        return EPW_DISCARD;
    }
    /* commit */
    if (redisc) {
        double *t;
        t = c->A_ref;
        c->A_ref = c->A_new;
        c->A_new = t;
        t = c->C_ref;
        c->C_ref = c->C_new;
        c->C_new = t;
        memcpy(c->p_ref, c->p, m->P * sizeof(double));
        set_reference_scale(c);
        c->n_redisc++;
        c->seed_h = 0.0;
        dp_changed(c);            /* no changed column now: settle 0 */
    } else {
        c->settle = settle_new;
    }
    c->started = 1;
    c->zi = 1 - c->zi;
    c->t += h;
    c->n_steps++;
    c->last_h = h;
    c->last_slot = (int)(d - c->cache);
    c->last_gen = d->gen;
    return EPW_OK;

undo:
    hist_pop(&c->hist);
    c->hist.uni_from = uni0;
    c->hist.prev_uni = prev0;
    if (laid) {
        c->hist.N = 0;
        c->hist.cap = cap0;
        c->hist.uni_from = 0;
    }
    (void)oom;
    set_msg(msg, msglen, "out of memory for the mount correction at h = %g s", h);
    return EPW_ERROR;
}

/* u(t): every channel's value at the current time (DiscreteStepper._channels_at_t) */
static void channels_at_t(const epw_core *c, const double *u_phys, double *u)
{
    const epw_model *m = c->m;
    const hist_t *hs = &c->hist;
    size_t j;
    if (!c->started || !m->any_delayed || hs->N == 0) {
        for (j = 0; j < m->nu; j++)
            u[j] = m->delayed[j] ? 0.0 : u_phys[m->src[j]];
        return;
    }
    {
        double snap = SNAP_TOL * hs->H[hs->N - 1];
        for (j = 0; j < m->nu; j++) {
            double tq = c->t - m->delays[j] + snap;
            int now = tq >= c->t;
            if (m->delayed[j] && !now) {
                size_t k = search_right(hs->T, hs->N, tq);
                u[j] = k ? hs->W[(size_t)m->src[j] * HISTORY_ROWS + k - 1] : 0.0;
            } else {
                u[j] = u_phys[m->src[j]];
            }
        }
    }
}

void epw_core_outputs(epw_core *c, const double *u_phys, const int *rows, size_t nrows, double *y)
{
    const epw_model *m = c->m;
    const double *x = c->zbuf[c->zi];
    size_t i, a, j, na = c->na, n = c->n, ldn = c->ldn, R = m->R;
    int need_u = 0;
    for (i = 0; i < nrows; i++)
        if (rows[i] >= 0 && (size_t)rows[i] < m->ny && m->D_nz[rows[i]])
            need_u = 1;
    if (need_u)
        channels_at_t(c, u_phys, c->ubuf);
    for (a = 0; a < na; a++)   /* dp F_a x for C(p) = C(p_ref) + Ec diag(dp) F^T */
        c->g[a] = c->dp_a[a] * dot_n((c->modal ? m->FTs : m->FT) + c->act[a] * ldn, x, n);
    for (i = 0; i < nrows; i++) {
        size_t r;
        double v;
        if (rows[i] < 0 || (size_t)rows[i] >= m->ny) {
            y[i] = NAN;
            continue;
        }
        r = (size_t)rows[i];
        v = dot_n((c->modal ? m->Cs : c->C_ref) + r * ldn, x, n);
        if (na) {
            double sum = 0.0;
            for (a = 0; a < na; a++)
                sum += m->Ec[r * R + c->act[a]] * c->g[a];
            v += sum;
        }
        if (m->D_nz[r]) {
            double sum = 0.0;
            for (j = 0; j < m->nu; j++)
                sum += m->D[r * m->nu + j] * c->ubuf[j];
            v += sum;
        }
        y[i] = v;
    }
}

/* ======================================================================== */
/* the state                                                                */
/* ======================================================================== */
/*
 * Layout (version 2: version 1 with the modal bit), little-endian, no padding:
 *
 *     0   8  magic "EPWSTATE"
 *     8   4  version
 *    12   4  header size (160)
 *    16  64  the model's fingerprint (64 hex digits)
 *    80   4  n (states)          84   4  n_phys           88   4  n_mount
 *    92   4  N (history rows)    96   4  history capacity (InputHistory.cap)
 *   100   4  uni_from           104   4  flags (bit 0: started; bit 1: x holds the
 *                                                 modal coordinates s, x = Pm s)
 *                                                                 108   4  settle
 *   112   8  n_steps            120   8  n_rediscretisations
 *   128   8  t0 [s]             136   8  t [s]            144   8  h of the discretisation
 *                                                                 in use (0: none)
 *   152   8  total size in bytes
 *   160      x (n), p (n_mount), p_ref (n_mount), T (N), H (N), Hk (N),
 *            W (n_phys x N), S (n_phys x N): float64
 *   end-8 4  with flags bit 1 only: the modal form's CRC-32 (epw_model.modal_crc)
 *   end-4 4  CRC-32 (zlib) of every byte before it
 */

size_t epw_core_state_size(const epw_core *c)
{
    const epw_model *m = c->m;
    return STATE_HEADER + 8 * (m->n + 2 * m->P + 3 * c->hist.N + 2 * m->nphys * c->hist.N) +
           (c->modal ? 4 : 0) + 4;
}

int epw_core_state_save(const epw_core *c, void *buf, size_t len)
{
    const epw_model *m = c->m;
    const hist_t *hs = &c->hist;
    size_t need = epw_core_state_size(c), i, s;
    unsigned char *p = (unsigned char *)buf, *q;
    const double *x = c->zbuf[c->zi];
    double hcur = 0.0;
    if (!buf || len < need)
        return EPW_ERROR;
    if (c->last_slot >= 0 && c->cache[c->last_slot].used &&
        c->cache[c->last_slot].gen == c->last_gen)
        hcur = c->cache[c->last_slot].h;
    else if (c->seed_h > 0.0)
        hcur = c->seed_h;
    memset(p, 0, STATE_HEADER);
    memcpy(p, "EPWSTATE", 8);
    put_u32(p + 8, STATE_VERSION);
    put_u32(p + 12, STATE_HEADER);
    memcpy(p + 16, m->fingerprint, 64);
    put_u32(p + 80, (uint32_t)m->n);
    put_u32(p + 84, (uint32_t)m->nphys);
    put_u32(p + 88, (uint32_t)m->P);
    put_u32(p + 92, (uint32_t)hs->N);
    put_u32(p + 96, (uint32_t)hs->cap);
    put_u32(p + 100, (uint32_t)hs->uni_from);
    put_u32(p + 104, (uint32_t)((c->started ? 1 : 0) | (c->modal ? 2 : 0)));
    put_u32(p + 108, (uint32_t)c->settle);
    put_u64(p + 112, c->n_steps);
    put_u64(p + 120, c->n_redisc);
    put_f64(p + 128, c->t0);
    put_f64(p + 136, c->t);
    put_f64(p + 144, hcur);
    put_u64(p + 152, (uint64_t)need);
    q = p + STATE_HEADER;
#define PUTV(ptr, count)                  \
    do {                                  \
        size_t k_;                        \
        for (k_ = 0; k_ < (count); k_++) { \
            put_f64(q, (ptr)[k_]);        \
            q += 8;                       \
        }                                 \
    } while (0)
    PUTV(x, m->n);
    PUTV(c->p, m->P);
    PUTV(c->p_ref, m->P);
    PUTV(hs->T, hs->N);
    PUTV(hs->H, hs->N);
    PUTV(hs->Hk, hs->N);
    for (s = 0; s < m->nphys; s++)
        PUTV(hs->W + s * HISTORY_ROWS, hs->N);
    for (s = 0; s < m->nphys; s++)
        PUTV(hs->S + s * HISTORY_ROWS, hs->N);
#undef PUTV
    if (c->modal) {           /* the modal form x is in: the same bits on load, or refused */
        put_u32(q, m->modal_crc);
        q += 4;
    }
    i = (size_t)(q - p);
    put_u32(q, crc32_bytes(p, i));
    return EPW_OK;
}

int epw_core_state_load(epw_core *c, const void *buf, size_t len, char *msg, size_t msglen)
{
    const epw_model *m = c->m;
    const unsigned char *p = (const unsigned char *)buf, *q;
    uint32_t n32, np32, P32, N32, cap32, uni32, st32, settle32;
    size_t N, i, s, need, nphys = m->nphys, P = m->P;
    double t0, t, hcur;
#define FAIL(...)                              \
    do {                                       \
        set_msg(msg, msglen, __VA_ARGS__);     \
        return EPW_ERROR;                      \
    } while (0)
    if (!buf)
        FAIL("state: no buffer");
    if (len < STATE_HEADER + 4)
        FAIL("state: %lu bytes, shorter than the %u-byte header", (unsigned long)len,
             STATE_HEADER + 4);
    if (memcmp(p, "EPWSTATE", 8) != 0)
        FAIL("state: wrong magic (not a state of the native EnginePylonWing core)");
    if (get_u32(p + 8) != STATE_VERSION)
        FAIL("state: version %lu (this runtime reads version %u)",
             (unsigned long)get_u32(p + 8), STATE_VERSION);
    if (get_u32(p + 12) != STATE_HEADER)
        FAIL("state: header size %lu (expected %u)", (unsigned long)get_u32(p + 12),
             STATE_HEADER);
    if (get_u64(p + 152) != (uint64_t)len)
        FAIL("state: %lu bytes, the state says %llu (truncated or with trailing bytes)",
             (unsigned long)len, (unsigned long long)get_u64(p + 152));
    if (crc32_bytes(p, len - 4) != get_u32(p + len - 4))
        FAIL("state: checksum mismatch (the state is corrupted)");
    if (memcmp(p + 16, m->fingerprint, 64) != 0)
        FAIL("state: saved with another model (fingerprint %.16s..., this model %.16s...)",
             (const char *)(p + 16), m->fingerprint);
    n32 = get_u32(p + 80);
    np32 = get_u32(p + 84);
    P32 = get_u32(p + 88);
    N32 = get_u32(p + 92);
    cap32 = get_u32(p + 96);
    uni32 = get_u32(p + 100);
    st32 = get_u32(p + 104);
    settle32 = get_u32(p + 108);
    if (n32 != m->n || np32 != nphys || P32 != P)
        FAIL("state: dimensions %lu states, %lu inputs, %lu mount parameters (this model: %lu, "
             "%lu, %lu)", (unsigned long)n32, (unsigned long)np32, (unsigned long)P32,
             (unsigned long)m->n, (unsigned long)nphys, (unsigned long)P);
    N = N32;
    if (N > HISTORY_ROWS)
        FAIL("state: %lu history rows (allowed: 0 .. %u)", (unsigned long)N, HISTORY_ROWS);
    need = STATE_HEADER + 8 * (m->n + 2 * P + 3 * N + 2 * nphys * N) + ((st32 & 2) ? 4 : 0) + 4;
    if (need != len)
        FAIL("state: %lu bytes, its dimensions need %lu", (unsigned long)len,
             (unsigned long)need);
    {
        int pow2 = 0;
        uint32_t cp;
        for (cp = HISTORY_CAP0; cp <= HISTORY_ROWS; cp <<= 1)
            if (cp == cap32)
                pow2 = 1;
        if (!pow2 || cap32 < N)
            FAIL("state: history capacity %lu (allowed: a power of two %u .. %u, >= %lu rows)",
                 (unsigned long)cap32, HISTORY_CAP0, HISTORY_ROWS, (unsigned long)N);
    }
    if (uni32 > N)
        FAIL("state: uni_from = %lu (allowed: 0 .. %lu)", (unsigned long)uni32,
             (unsigned long)N);
    if (st32 > 3 || ((st32 & 1) == 0 && N != 0) || ((st32 & 1) == 1 && N == 0))
        FAIL("state: flags %lu (bit 0 started, bit 1 modal) with %lu history rows",
             (unsigned long)st32, (unsigned long)N);
    if (st32 & 2) {
        /* modal coordinates: of this model's modal form, at its export mount */
        const unsigned char *pq = p + STATE_HEADER + 8 * m->n;
        if (!m->modal)
            FAIL("state: in modal coordinates, and this model has no modal form");
        if (get_u32(p + len - 8) != m->modal_crc)
            FAIL("state: in the modal coordinates of another export of this model (its modal "
                 "form differs in its last bits, as another machine computes it)");
        for (i = 0; i < P; i++)
            if (!(get_f64(pq + 8 * (P + i)) == m->p_exp[i]))
                FAIL("state: in modal coordinates with a reference mount other than the "
                     "export's (p_ref %s)", m->mount_names[i]);
    }
    if (settle32 > SETTLE_STEPS)
        FAIL("state: settle = %lu (allowed: 0 .. %d)", (unsigned long)settle32, SETTLE_STEPS);
    t0 = get_f64(p + 128);
    t = get_f64(p + 136);
    hcur = get_f64(p + 144);
    if (!isfinite(t0) || !isfinite(t))
        FAIL("state: t0 = %g, t = %g (allowed: finite)", t0, t);
    if (!(hcur == 0.0 || (isfinite(hcur) && hcur > 0.0)))
        FAIL("state: step size %g (allowed: 0 or finite > 0)", hcur);
    q = p + STATE_HEADER;
    for (i = 0; i < m->n; i++)
        if (!isfinite(get_f64(q + 8 * i)))
            FAIL("state: x[%lu] is not finite", (unsigned long)i);
    q += 8 * m->n;
    for (i = 0; i < 2 * P; i++) {
        double v = get_f64(q + 8 * i);
        size_t k = i % P;
        if (!isfinite(v) || v < m->mount_lo[k] || v > m->mount_hi[k])
            FAIL("state: %s %s = %g is not allowed (allowed: finite, %g .. %g)",
                 i < P ? "p" : "p_ref", m->mount_names[k], v, m->mount_lo[k], m->mount_hi[k]);
    }
    q += 16 * P;
    {
        const unsigned char *T = q, *H = q + 8 * N, *Hk = q + 16 * N;
        const unsigned char *W = q + 24 * N, *S = W + 8 * nphys * N;
        for (i = 0; i < N; i++) {
            double ti = get_f64(T + 8 * i), hi = get_f64(H + 8 * i), ki = get_f64(Hk + 8 * i);
            if (!isfinite(ti) || !isfinite(hi) || !(hi > 0.0))
                FAIL("state: history row %lu: T = %g, H = %g (allowed: finite, H > 0)",
                     (unsigned long)i, ti, hi);
            if (!(isnan(ki) || (isfinite(ki) && ki > 0.0)))
                FAIL("state: history row %lu: step key %g (allowed: NaN or > 0)",
                     (unsigned long)i, ki);
            if (i) {   /* contiguous steps (InputHistory.check_state) */
                double tp = get_f64(T + 8 * (i - 1)), hp = get_f64(H + 8 * (i - 1));
                if (fabs(ti - (tp + hp)) > 1e-9 * fmax(1.0, fabs(ti)))
                    FAIL("state: history rows %lu, %lu are not contiguous steps",
                         (unsigned long)(i - 1), (unsigned long)i);
            }
        }
        for (s = 0; s < nphys; s++)
            for (i = 0; i < N; i++) {
                double wi = get_f64(W + 8 * (s * N + i)), si = get_f64(S + 8 * (s * N + i));
                if (!isfinite(wi) || !isfinite(si))
                    FAIL("state: history of input %lu, row %lu is not finite",
                         (unsigned long)s, (unsigned long)i);
                if (i) {
                    double wp = get_f64(W + 8 * (s * N + i - 1));
                    double sp = get_f64(S + 8 * (s * N + i - 1));
                    double hp = get_f64(H + 8 * (i - 1));
                    if (fabs(si - (sp + wp * hp)) > 1e-9 * (1.0 + fabs(si)))
                        FAIL("state: history of input %lu: the running integral does not "
                             "match the held values at row %lu", (unsigned long)s,
                             (unsigned long)i);
                }
            }
    }
#undef FAIL
    /* everything checked: apply */
    q = p + STATE_HEADER + 8 * m->n;
    {
        int same_ref = 1;
        for (i = 0; i < P; i++)
            if (!(get_f64(q + 8 * (P + i)) == c->p_ref[i]))
                same_ref = 0;
        if (!same_ref) {
            for (i = 0; i < P; i++)
                c->p_ref[i] = get_f64(q + 8 * (P + i));
            assemble_reference(m, c->p_ref, c->A_ref, c->C_ref, c->rowbuf, c->g);
            set_reference_scale(c);
        }
        for (i = 0; i < P; i++)
            c->p[i] = get_f64(q + 8 * i);
        dp_changed(c);
        c->settle = (long long)settle32;
    }
    q = p + STATE_HEADER;
    {
        double *x = c->zbuf[c->zi];
        memset(c->zbuf[0], 0, c->ldz * sizeof(double));
        memset(c->zbuf[1], 0, c->ldz * sizeof(double));
        for (i = 0; i < m->n; i++)
            x[i] = get_f64(q + 8 * i);
    }
    q += 8 * (m->n + 2 * P);
    {
        hist_t *hs = &c->hist;
        for (i = 0; i < N; i++) {
            hs->T[i] = get_f64(q + 8 * i);
            hs->H[i] = get_f64(q + 8 * (N + i));
            hs->Hk[i] = get_f64(q + 8 * (2 * N + i));
        }
        q += 24 * N;
        for (s = 0; s < nphys; s++)
            for (i = 0; i < N; i++)
                hs->W[s * HISTORY_ROWS + i] = get_f64(q + 8 * (s * N + i));
        q += 8 * nphys * N;
        for (s = 0; s < nphys; s++)
            for (i = 0; i < N; i++)
                hs->S[s * HISTORY_ROWS + i] = get_f64(q + 8 * (s * N + i));
        hs->N = N;
        hs->cap = cap32;
        hs->uni_from = uni32;
        hs->prev_uni = uni32;
    }
    c->t0 = t0;
    c->t = t;
    c->started = (int)(st32 & 1);
    c->modal = (int)((st32 >> 1) & 1);
    c->n_steps = get_u64(p + 112);
    c->n_redisc = get_u64(p + 120);
    c->last_slot = -1;
    c->last_h = 0.0;
    c->seed_h = hcur;
    set_msg(msg, msglen, "ok");
    return EPW_OK;
}

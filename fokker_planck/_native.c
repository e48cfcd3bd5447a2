/* Compiled kernels of fokker_planck: loops that numpy runs as hundreds of small array
 * operations (each a few microseconds, more on its first call in a fresh process).
 *
 *   grid_synthesis   Σ_k x_k B_k on a Gauss grid (fokker_planck.basis._grid_synthesis)
 *   ladder           the coefficients of the generator's ladder form (fokker_planck.operators.FokkerPlanckOperator.ladder_coefficients)
 *   generator_block  the Galerkin entries of the generator on a set of basis functions, for a
 *                    quadratic ω (fokker_planck.operators.block_entries + steady._summed_blocks)
 *   layout           (l, m, part) of the real layout (fokker_planck.basis._layout_arrays)
 *   gauss_nodes      the Gauss–Legendre nodes (fokker_planck.basis.gauss_legendre_nodes)
 *   gibbs_sum        the polynomial-rule Gibbs normaliser of a quadratic h (fokker_planck.measures._polynomial_normaliser)
 *   gibbs_values     the Gibbs density of a quadratic h at points (fokker_planck.measures.GibbsDensity)
 *   random_signs     the fixed signs of the rounding-sensitivity check (fokker_planck.steady.random_signs)
 *   band_order       the (m, l, part) ordering of the band LU and its bandwidths (fokker_planck.steady._factor)
 *
 * The mathematics, the layout and the conventions are those of the Python functions named
 * above (their docstrings state them; fokker_planck/conventions.py names the conventions).
 * The Python versions stay: they are the reference the tests compare these with, and the path
 * taken when this module is not built.  Arrays are passed as buffers (no numpy C API), checked
 * for size and contiguity by the Python callers (fokker_planck/native.py).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <complex.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define SQRT2 1.41421356237309504880

/* ---------------------------------------------------------------- buffers */
typedef struct {
    Py_buffer view;
    int held;
} buf_t;

/* The buffer of obj, C-contiguous, of the kind 'f' (float64), 'i' (int64) or 'c' (complex128), with at
 * least count items; else a ValueError naming the argument (and -1). */
static int get_buf(PyObject *obj, buf_t *b, char kind, Py_ssize_t count, int writable, const char *name) {
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0)
        return -1;
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (*f == '@' || *f == '=' || (*f == '<' && *(const unsigned char *)&(uint16_t){1})) f++; /* native (little-endian) order */
    int ok;
    Py_ssize_t itemsize = kind == 'c' ? 16 : 8;
    if (kind == 'f') ok = strcmp(f, "d") == 0;
    else if (kind == 'i') ok = (strcmp(f, "l") == 0 || strcmp(f, "q") == 0) && b->view.itemsize == 8;
    else ok = strcmp(f, "Zd") == 0;
    if (!ok || b->view.itemsize != itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: expected %s items, got format '%s' of %zd bytes", name,
                     kind == 'f' ? "float64" : (kind == 'i' ? "int64" : "complex128"), b->view.format ? b->view.format : "B", b->view.itemsize);
        return -1;
    }
    if (count < 0 || count > PY_SSIZE_T_MAX / itemsize || b->view.len < count * itemsize) {
        PyErr_Format(PyExc_ValueError, "%s: expected at least %zd items, got %zd", name, count, b->view.len / itemsize);
        return -1;
    }
    return 0;
}

/* 0 <= L <= MAX_DEGREE, else a ValueError naming what (and -1): (L + 1)² and the tables stay far from overflow */
#define MAX_DEGREE (1 << 20)
static int check_degree(Py_ssize_t L, const char *what) {
    if (L < 0 || L > MAX_DEGREE) {
        PyErr_Format(PyExc_ValueError, "%s: degree %zd outside 0..%d", what, L, MAX_DEGREE);
        return -1;
    }
    return 0;
}

static void release(buf_t *b, int n) {
    for (int i = 0; i < n; i++)
        if (b[i].held) PyBuffer_Release(&b[i].view);
}

/* ---------------------------------------------------------------- layout */
/* The real layout of degree <= L (basis._layout_arrays): m-major, cosine then sine. */
static inline int64_t cos_index(int64_t L, int64_t l, int64_t m) { return m * (L + 1) - m * (m - 1) / 2 + (l - m); }
static inline int64_t sin_index(int64_t L, int64_t l, int64_t m) {
    return (L + 1) * (L + 2) / 2 + cos_index(L, l, m) - (L + 1);
}

/* ---------------------------------------------------------------- grid synthesis */
#define SYNTH_CHUNK 16

/* out[j, p] += Σ_{k < kc} FK[k, j] CK[k, p], adding the terms one after another in k: the same
 * operations in the same order as a running sum over the terms (m, part), with out read and
 * written once per chunk of terms rather than once per term. */
static void synth_accumulate(double *out, Py_ssize_t nlat, Py_ssize_t nphi, const double *FK, const double *CK, int kc) {
    if (!kc) return;
    Py_ssize_t j = 0;
    for (; j + 2 <= nlat; j += 2) { /* two rows at a time: independent sums, each longitude factor read once */
        double *r0 = out + j * nphi, *r1 = r0 + nphi;
        Py_ssize_t p = 0;
        for (; p + 8 <= nphi; p += 8) {
            double a0[8], a1[8];
            for (int q = 0; q < 8; q++) { a0[q] = r0[p + q]; a1[q] = r1[p + q]; }
            for (int k = 0; k < kc; k++) {
                double f0 = FK[k * nlat + j], f1 = FK[k * nlat + j + 1];
                const double *c = CK + k * nphi + p;
                for (int q = 0; q < 8; q++) { a0[q] += f0 * c[q]; a1[q] += f1 * c[q]; }
            }
            for (int q = 0; q < 8; q++) { r0[p + q] = a0[q]; r1[p + q] = a1[q]; }
        }
        for (; p < nphi; p++) {
            double a0 = r0[p], a1 = r1[p];
            for (int k = 0; k < kc; k++) {
                a0 += FK[k * nlat + j] * CK[k * nphi + p];
                a1 += FK[k * nlat + j + 1] * CK[k * nphi + p];
            }
            r0[p] = a0;
            r1[p] = a1;
        }
    }
    for (; j < nlat; j++) {
        double *row = out + j * nphi;
        for (Py_ssize_t p = 0; p < nphi; p++) {
            double a = row[p];
            for (int k = 0; k < kc; k++) a += FK[k * nlat + j] * CK[k * nphi + p];
            row[p] = a;
        }
    }
}

/* grid_synthesis(x, L, cos_theta, nphi, out): out (nlat, nphi) = Σ_k x_k B_k (basis._grid_synthesis). */
static PyObject *grid_synthesis(PyObject *self, PyObject *args) {
    PyObject *ox, *oct, *oout;
    Py_ssize_t L, nphi;
    if (!PyArg_ParseTuple(args, "OnOnO", &ox, &L, &oct, &nphi, &oout)) return NULL;
    if (check_degree(L, "grid_synthesis") < 0) return NULL;
    if (nphi < 1 || nphi > MAX_DEGREE * 8) { PyErr_Format(PyExc_ValueError, "grid_synthesis: nphi = %zd outside 1..%d", nphi, MAX_DEGREE * 8); return NULL; }
    buf_t b[3];
    memset(b, 0, sizeof b);
    Py_ssize_t size = (L + 1) * (L + 1);
    if (get_buf(ox, &b[0], 'f', size, 0, "x") < 0 || get_buf(oct, &b[1], 'f', 1, 0, "cos_theta") < 0) {
        release(b, 3);
        return NULL;
    }
    Py_ssize_t nlat = b[1].view.len / 8;
    if (nlat > PY_SSIZE_T_MAX / 8 / nphi) { release(b, 3); PyErr_SetString(PyExc_ValueError, "grid_synthesis: grid too large"); return NULL; }
    if (get_buf(oout, &b[2], 'f', nlat * nphi, 1, "out") < 0) {
        release(b, 3);
        return NULL;
    }
    const double *x = b[0].view.buf, *ct = b[1].view.buf;
    double *out = b[2].view.buf;
    /* FK, CK: the latitude and longitude factors of up to `chunk` terms (m, part), added to out together; at most
     * SYNTH_CHUNK, and fewer when the grid is degenerate (one latitude, or one longitude), so that they take no more
     * memory than out itself (the sums do not depend on the chunk: each entry adds its terms in the same order) */
    Py_ssize_t chunk = nlat * nphi / (nlat + nphi);
    chunk = chunk < 1 ? 1 : (chunk > SYNTH_CHUNK ? SYNTH_CHUNK : chunk);
    double *st = malloc(sizeof(double) * nlat * (3 + chunk)), *pmm = st + nlat, *y2 = st + 2 * nlat, *FK = st + 3 * nlat;
    double *cl = malloc(sizeof(double) * (3 * L + 7)), *al = cl + L + 1, *bl = al + L + 3;
    double *ctab = malloc(sizeof(double) * nphi * (2 + chunk)), *stab = ctab + nphi, *CK = ctab + 2 * nphi;
    int kc = 0;
    Py_ssize_t tables_m = -1; /* the m of the Clenshaw tables al, bl */
    if (!st || !cl || !ctab) {
        free(st); free(cl); free(ctab);
        release(b, 3);
        return PyErr_NoMemory();
    }
    memset(out, 0, sizeof(double) * nlat * nphi);
    for (Py_ssize_t j = 0; j < nlat; j++) {
        double s = 1.0 - ct[j] * ct[j];
        st[j] = sqrt(s > 0.0 ? s : 0.0);
        pmm[j] = 1.0 / sqrt(4.0 * M_PI); /* P̄_0^0 */
    }
    for (Py_ssize_t k = 0; k < nphi; k++) { /* cos and sin of the exact angles 2πk/nphi */
        double ang = (2.0 * M_PI / nphi) * (double)k;
        ctab[k] = cos(ang);
        stab[k] = sin(ang);
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t m = 0; m <= L; m++) {
        if (m > 0) { /* P̄_m^m = -√((2m+1)/(2m)) sin ϑ P̄_{m-1}^{m-1} */
            double d = -sqrt((2.0 * m + 1.0) / (2.0 * m));
            for (Py_ssize_t j = 0; j < nlat; j++) pmm[j] *= d * st[j];
        }
        for (int part = 0; part < (m > 0 ? 2 : 1); part++) {
            int any = 0;
            for (Py_ssize_t l = m; l <= L; l++) {
                double v = x[part ? sin_index(L, l, m) : cos_index(L, l, m)];
                cl[l] = m > 0 ? SQRT2 * v : v;
                any |= v != 0.0;
            }
            if (!any) continue;
            /* Clenshaw from l = L down: y_l = c_l + α_{l+1} y_{l+1} + β_{l+2} y_{l+2}, with
             * α_l = a_lm cos ϑ, β_l = -a_lm b_lm (l >= m + 2), α_{m+1} = √(2m+3) cos ϑ, zero beyond L
             * (basis._clenshaw_tables) */
            for (Py_ssize_t k = m + 1; k <= L + 2 && tables_m != m; k++) { /* (once per m) */
                if (k > L) { al[k] = bl[k] = 0.0; continue; }
                if (k == m + 1) { al[k] = sqrt(2.0 * m + 3.0); bl[k] = 0.0; continue; }
                double a = sqrt((4.0 * k * k - 1.0) / ((double)(k * k - m * m)));
                double q = (double)((k - 1) * (k - 1) - m * m);
                al[k] = a;
                bl[k] = -a * sqrt((q > 0.0 ? q : 0.0) / (4.0 * (k - 1) * (k - 1) - 1.0));
            }
            tables_m = m;
            /* all latitudes at once (F: y_{l+1}, y2: y_{l+2}), each by the same operations in the same order */
            double *F = FK + kc * nlat, *cp = CK + kc * nphi;
            for (Py_ssize_t j = 0; j < nlat; j++) F[j] = y2[j] = 0.0;
            for (Py_ssize_t l = L; l >= m; l--) {
                double c0 = cl[l], a1 = al[l + 1], b2 = bl[l + 2];
                for (Py_ssize_t j = 0; j < nlat; j++) {
                    double y = c0 + a1 * ct[j] * F[j] + b2 * y2[j];
                    y2[j] = F[j];
                    F[j] = y;
                }
            }
            for (Py_ssize_t j = 0; j < nlat; j++) F[j] *= pmm[j];
            const double *trig = part ? stab : ctab; /* the angles 2π((m p) mod nphi)/nphi */
            for (Py_ssize_t p = 0, i = 0, step = m % nphi; p < nphi; p++) { /* i = (m p) mod nphi */
                cp[p] = trig[i];
                i += step;
                if (i >= nphi) i -= nphi;
            }
            if (++kc == chunk) {
                synth_accumulate(out, nlat, nphi, FK, CK, kc);
                kc = 0;
            }
        }
    }
    synth_accumulate(out, nlat, nphi, FK, CK, kc);
    Py_END_ALLOW_THREADS
    free(st); free(cl); free(ctab);
    release(b, 3);
    Py_RETURN_NONE;
}

/* ---------------------------------------------------------------- generator entries */
/* Matrix elements of the complex basis Y_lm (orthonormal, Condon–Shortley), zero unless |m| <= l
 * (operators._band_tables): ν₊, ν₋, ν₃ to degree l ± 1, J₊, J₋ and m within degree l. */
static inline int valid(int64_t l, int64_t m) { return l >= 0 && (m < 0 ? -m : m) <= l; }
static inline double rt(double num, double den) { return num > 0.0 ? sqrt(num / den) : 0.0; }

/* coefficient of ν_p Y_lm on Y_{l+s, m+dm_p}, s = ±1; dm = (+1, -1, 0) for p = 0, 1, 2 */
static double nu_coef(int p, int s, int64_t l0, int64_t m0) {
    if (!valid(l0, m0)) return 0.0;
    double l = (double)l0, m = (double)m0, up = (2 * l + 1) * (2 * l + 3), dn = (2 * l - 1) * (2 * l + 1);
    if (dn < 0) dn = -dn;
    double lpm = l + m, lmm = l - m;
    switch (p * 2 + (s < 0)) {
    case 0: return -rt((lpm + 1) * (lpm + 2), up);
    case 1: return rt(lmm * (lmm - 1), dn);
    case 2: return rt((lmm + 1) * (lmm + 2), up);
    case 3: return -rt(lpm * (lpm - 1), dn);
    case 4: return rt((l + 1) * (l + 1) - m * m, up);
    default: return rt(l * l - m * m, dn);
    }
}
static const int NU_DM[3] = {1, -1, 0};

/* coefficient of G_k Y_lm on Y_{l, m+dm_k}: G = (J₊, J₋, m), dm = (+1, -1, 0) */
static double g_coef(int k, int64_t l0, int64_t m0) {
    if (!valid(l0, m0)) return 0.0;
    double l = (double)l0, m = (double)m0;
    if (k == 0) { double v = (l - m) * (l + m + 1); return v > 0 ? sqrt(v) : 0.0; }
    if (k == 1) { double v = (l + m) * (l - m + 1); return v > 0 ? sqrt(v) : 0.0; }
    return m;
}

/* the stencil of an image: (δl, δm) in [-2, 2] × [-3, 3] */
#define SDL 5
#define SDM 7
#define AT(s, dl, dm) (s)[((dl) + 2) * SDM + ((dm) + 3)]

/* The tables of the coefficients above over 0 <= l <= L + 1, -6 <= m <= L + 3 (all a source of
 * degree <= L and its intermediate images read): ν_p to l ± 1 as nu[(2p + (s < 0)), l, m + 6], G_k as g[k, l, m + 6]. */
typedef struct {
    int64_t L, W;
    double *nu, *g;
} tables_t;

static int tables_make(tables_t *t, int64_t L) {
    t->L = L;
    t->W = L + 10;
    int64_t nl = L + 2, W = t->W;
    t->nu = malloc(sizeof(double) * 9 * nl * W);
    if (!t->nu) return -1;
    t->g = t->nu + 6 * nl * W;
    for (int64_t l = 0; l < nl; l++)
        for (int64_t m = -6; m < W - 6; m++) {
            for (int p = 0; p < 3; p++)
                for (int si = 0; si < 2; si++) t->nu[((2 * p + si) * nl + l) * W + m + 6] = nu_coef(p, si ? -1 : 1, l, m);
            for (int k = 0; k < 3; k++) t->g[(k * nl + l) * W + m + 6] = g_coef(k, l, m);
        }
    return 0;
}

static inline double NU(const tables_t *t, int p, int s, int64_t l, int64_t m) {
    if (l < 0 || l > t->L + 1) return 0.0;
    return t->nu[((2 * p + (s < 0)) * (t->L + 2) + l) * t->W + m + 6];
}
static inline double G(const tables_t *t, int k, int64_t l, int64_t m) {
    if (l < 0 || l > t->L + 1) return 0.0;
    return t->g[(k * (t->L + 2) + l) * t->W + m + 6];
}

/* the image of Y_lm (complex, l <= L, m >= -3) under Σ_k G_k Ω_k + Σ_pq D_pq G_p G_q as a stencil, with
 * Ω_k = b0_k + Σ_p b1_kp ν_p + Σ_(p<=q) b2_kpq ν_p ν_q (operators._quadratic_drift_bands); the targets
 * of degree above L are left out (the truncation drops them). */
static void image(const tables_t *t, int64_t l, int64_t m, const double complex *b0, const double complex *b1,
                  const double complex *b2, const double complex *D, double complex *out) {
    double complex Om[3][SDL * SDM];
    memset(Om, 0, sizeof Om);
    for (int i = 0; i < SDL * SDM; i++) out[i] = 0.0;
    for (int k = 0; k < 3; k++) AT(Om[k], 0, 0) = b0[k];
    double nuq[3][2];
    for (int p = 0; p < 3; p++)
        for (int si = 0; si < 2; si++) {
            int s = si ? -1 : 1;
            double c = nuq[p][si] = NU(t, p, s, l, m);
            if (c == 0.0) continue;
            for (int k = 0; k < 3; k++)
                if (b1[k * 3 + p] != 0.0) AT(Om[k], s, NU_DM[p]) += b1[k * 3 + p] * c;
        }
    for (int p = 0; p < 3; p++)
        for (int q = p; q < 3; q++) {
            const double complex *c = b2 + p * 3 + q; /* c[9 k] = b2_kpq */
            if (c[0] == 0.0 && c[9] == 0.0 && c[18] == 0.0) continue;
            for (int sqi = 0; sqi < 2; sqi++) {
                int sq = sqi ? -1 : 1;
                double u = nuq[q][sqi];
                if (u == 0.0) continue;
                for (int sp = -1; sp <= 1; sp += 2) {
                    double w = u * NU(t, p, sp, l + sq, m + NU_DM[q]);
                    if (w == 0.0) continue;
                    for (int k = 0; k < 3; k++)
                        if (c[9 * k] != 0.0) AT(Om[k], sq + sp, NU_DM[q] + NU_DM[p]) += c[9 * k] * w;
                }
            }
        }
    for (int dl = -2; dl <= 2; dl++) {
        if (l + dl > t->L) break;
        for (int dm = -2; dm <= 2; dm++)
            for (int k = 0; k < 3; k++) {
                double complex w = AT(Om[k], dl, dm);
                if (w != 0.0) AT(out, dl, dm + NU_DM[k]) += w * G(t, k, l + dl, m + dm);
            }
    }
    if (D)
        for (int q = 0; q < 3; q++) {
            double gq = G(t, q, l, m);
            if (gq == 0.0) continue;
            for (int p = 0; p < 3; p++) {
                double complex c = D[p * 3 + q];
                if (c != 0.0) AT(out, 0, NU_DM[q] + NU_DM[p]) += c * gq * G(t, p, l, m + NU_DM[q]);
            }
        }
}

/* ladder(c, w0, W1, W2, S, out): generator_block's 48 coefficients (b0, b1, b2, D) from ω_j = w0_j +
 * c W1_ja n_a + c² W2_jab n_a n_b (w0 (3), W1 (3, 3), W2 (3, 3, 3) float64) and the noise covariance
 * S (3, 3), into out (48 complex128): operators._omega_ladder_coefficients and
 * FokkerPlanckOperator.ladder_coefficients, the same sums in the same order over the same nonzero terms,
 * with Python's complex arithmetic (below), so the same bits, signed zeros and non-finite values too. */
static inline double complex cx(double re, double im) {
    double complex z;
    ((double *)&z)[0] = re;
    ((double *)&z)[1] = im;
    return z;
}
/* Python's complex product (CPython's _Py_c_prod: no recovery of infinities, unlike C's) */
static inline double complex py_mul(double complex a, double complex b) {
    double ar = creal(a), ai = cimag(a), br = creal(b), bi = cimag(b);
    return cx(ar * br - ai * bi, ar * bi + ai * br);
}
/* a float times a complex in Python: the float made complex(r, 0.0) first */
static inline double complex py_rmul(double r, double complex z) { return py_mul(cx(r, 0.0), z); }
static inline double complex py_add(double complex a, double complex b) { return cx(creal(a) + creal(b), cimag(a) + cimag(b)); }

static PyObject *ladder(PyObject *self, PyObject *args) {
    double c;
    PyObject *o[5];
    if (!PyArg_ParseTuple(args, "dOOOOO", &c, &o[0], &o[1], &o[2], &o[3], &o[4])) return NULL;
    buf_t b[5];
    memset(b, 0, sizeof b);
    static const Py_ssize_t counts[4] = {3, 9, 27, 9};
    static const char *names[4] = {"w0", "W1", "W2", "S"};
    for (int i = 0; i < 4; i++)
        if (get_buf(o[i], &b[i], 'f', counts[i], 0, names[i]) < 0) { release(b, 5); return NULL; }
    if (get_buf(o[4], &b[4], 'c', 48, 1, "out") < 0) { release(b, 5); return NULL; }
    const double *w0 = b[0].view.buf, *W1 = b[1].view.buf, *W2 = b[2].view.buf, *S = b[3].view.buf;
    double complex *out = b[4].view.buf, *b0 = out, *b1 = out + 3, *b2 = out + 12, *D = out + 39;
    /* L_j = Σ_p V_jp G_p (operators._GENERATORS_OF_LADDER), U = -Vᵀ; n_a = Σ_p T_ap ν_p (_NU_OF_N), entry
     * for entry as Python holds them (T_21 = -0.5j is complex(-0.0, -0.5)) */
    const double complex V[3][3] = {{cx(0.0, 0.5), cx(0.0, 0.5), cx(0.0, 0.0)}, {cx(0.5, 0.0), cx(-0.5, 0.0), cx(0.0, 0.0)},
                                    {cx(0.0, 0.0), cx(0.0, 0.0), cx(0.0, 1.0)}};
    const double complex T[3][3] = {{cx(0.5, 0.0), cx(0.5, 0.0), cx(0.0, 0.0)}, {cx(-0.0, -0.5), cx(0.0, 0.5), cx(0.0, 0.0)},
                                    {cx(0.0, 0.0), cx(0.0, 0.0), cx(1.0, 0.0)}};
    double complex U[3][3];
    for (int k = 0; k < 3; k++)
        for (int j = 0; j < 3; j++) U[k][j] = cx(-creal(V[j][k]), -cimag(V[j][k]));
    for (int i = 0; i < 48; i++) out[i] = cx(0.0, 0.0);
    for (int k = 0; k < 3; k++) {
        for (int j = 0; j < 3; j++)
            if (U[k][j] != 0 && w0[j] != 0) b0[k] = py_add(b0[k], py_rmul(w0[j], U[k][j]));
        for (int a = 0; a < 3; a++) {
            double complex uw = cx(0.0, 0.0); /* (U W1)_ka */
            for (int j = 0; j < 3; j++)
                if (U[k][j] != 0 && W1[3 * j + a] != 0) uw = py_add(uw, py_rmul(W1[3 * j + a], U[k][j]));
            for (int p = 0; p < 3; p++)
                if (T[a][p] != 0) b1[3 * k + p] = py_add(b1[3 * k + p], py_mul(uw, T[a][p]));
        }
        for (int p = 0; p < 3; p++) b1[3 * k + p] = py_rmul(c, b1[3 * k + p]);
    }
    for (int j = 0; j < 3; j++)
        for (int a = 0; a < 3; a++)
            for (int bb = 0; bb < 3; bb++) {
                double w = W2[9 * j + 3 * a + bb];
                if (w == 0) continue;
                for (int k = 0; k < 3; k++) {
                    if (U[k][j] == 0) continue;
                    double complex u = py_rmul(w, py_rmul(c * c, U[k][j])); /* c * c * U_kj * w */
                    for (int p = 0; p < 3; p++) {
                        if (T[a][p] == 0) continue;
                        for (int q = 0; q < 3; q++)
                            if (T[bb][q] != 0) b2[9 * k + 3 * p + q] = py_add(b2[9 * k + 3 * p + q], py_mul(py_mul(u, T[a][p]), T[bb][q]));
                    }
                }
            }
    for (int k = 0; k < 3; k++) /* ν_p ν_q = ν_q ν_p: the terms p > q onto p < q */
        for (int p = 0; p < 3; p++)
            for (int q = p + 1; q < 3; q++) b2[9 * k + 3 * p + q] = py_add(b2[9 * k + 3 * p + q], b2[9 * k + 3 * q + p]);
    double complex SV[3][3]; /* the diffusion ½ VᵀSV */
    for (int j = 0; j < 3; j++)
        for (int q = 0; q < 3; q++)
            SV[j][q] = py_add(py_add(py_rmul(S[3 * j], V[0][q]), py_rmul(S[3 * j + 1], V[1][q])), py_rmul(S[3 * j + 2], V[2][q]));
    for (int p = 0; p < 3; p++)
        for (int q = 0; q < 3; q++)
            D[3 * p + q] = py_rmul(0.5, py_add(py_add(py_mul(V[0][p], SV[0][q]), py_mul(V[1][p], SV[1][q])), py_mul(V[2][p], SV[2][q])));
    release(b, 5);
    Py_RETURN_NONE;
}

/* generator_block(L, coef, mode, sigma, col_l, col_m, col_part, position, nl) -> (rows, cols, vals, cuts)
 *
 * The entries of the generator (degree <= L) between the nb basis functions of the columns
 * (col_l, col_m, col_part), at their positions 0..nb-1 (position: (L+1)² ints, the position of
 * each real index or -1): duplicates summed, sums below 1e-15 of the largest dropped
 * (steady._sum_duplicates), ordered by (group, row, column) with group = 2 (row >= nl) + (column >= nl);
 * cuts: the first entry of groups 1, 2, 3; rows and columns of each group shifted to its own indices
 * (those >= nl less nl); rows, cols (int64) and vals (float64) as bytes.  coef: 3 + 9 + 27 + 9
 * complex numbers b0, b1, b2 (p <= q read), D (the complex diffusion ½ VᵀSV, mode 1), or, mode 0,
 * the isotropic -½σ²l(l+1). */
static PyObject *generator_block(PyObject *self, PyObject *args) {
    Py_ssize_t L, nl;
    int mode;
    double sigma;
    PyObject *ocoef, *ol, *om, *op, *opos;
    if (!PyArg_ParseTuple(args, "nOidOOOOn", &L, &ocoef, &mode, &sigma, &ol, &om, &op, &opos, &nl)) return NULL;
    if (check_degree(L, "generator_block") < 0) return NULL;
    buf_t b[5];
    memset(b, 0, sizeof b);
    Py_ssize_t size = (L + 1) * (L + 1);
    if (get_buf(ocoef, &b[0], 'c', 48, 0, "coef") < 0 || get_buf(ol, &b[1], 'i', 0, 0, "col_l") < 0) { release(b, 5); return NULL; }
    Py_ssize_t nb = b[1].view.len / 8;
    if (get_buf(om, &b[2], 'i', nb, 0, "col_m") < 0 || get_buf(op, &b[3], 'i', nb, 0, "col_part") < 0 ||
        get_buf(opos, &b[4], 'i', size, 0, "position") < 0) { release(b, 5); return NULL; }
    if (nl < 0 || nl > nb) { release(b, 5); PyErr_Format(PyExc_ValueError, "generator_block: nl = %zd outside 0..%zd", nl, nb); return NULL; }
    { /* labels and positions inside their ranges: nothing below reads or writes out of bounds */
        const int64_t *l = b[1].view.buf, *m = b[2].view.buf, *part = b[3].view.buf, *pos = b[4].view.buf;
        for (Py_ssize_t j = 0; j < nb; j++)
            if (!(0 <= m[j] && m[j] <= l[j] && l[j] <= L && (part[j] == 0 || (part[j] == 1 && m[j] > 0)))) {
                PyErr_Format(PyExc_ValueError, "generator_block: column %zd is (l, m, part) = (%lld, %lld, %lld), not a basis function of degree <= %zd",
                             j, (long long)l[j], (long long)m[j], (long long)part[j], L);
                release(b, 5);
                return NULL;
            }
        for (Py_ssize_t k = 0; k < size; k++)
            if (pos[k] < -1 || pos[k] >= nb) {
                PyErr_Format(PyExc_ValueError, "generator_block: position[%zd] = %lld outside -1..%zd", k, (long long)pos[k], nb - 1);
                release(b, 5);
                return NULL;
            }
    }
    const double complex *coef = b[0].view.buf;
    const int64_t *cl = b[1].view.buf, *cm = b[2].view.buf, *cpart = b[3].view.buf, *pos = b[4].view.buf;
    const double complex *b0 = coef, *b1 = coef + 3, *b2 = coef + 12, *D = mode == 1 ? coef + 39 : NULL;
    Py_ssize_t cap = 16 * nb + 16;
    double *acc = calloc(nb + 1, sizeof(double));
    int64_t *mark = malloc(sizeof(int64_t) * (nb + 1)), *touched = malloc(sizeof(int64_t) * (nb + 1));
    int64_t *trow = malloc(sizeof(int64_t) * cap), *tcol = malloc(sizeof(int64_t) * cap);
    double *tval = malloc(sizeof(double) * cap);
    int64_t *count = calloc(4 * nb + 1, sizeof(int64_t));
    tables_t tab = {0, 0, NULL, NULL};
    int failed = tables_make(&tab, L) < 0 || !acc || !mark || !touched || !trow || !tcol || !tval || !count;
    Py_ssize_t n = 0, kept = 0;
    double big = 0.0;
    double complex S[SDL * SDM];
    if (!failed) {
        for (Py_ssize_t i = 0; i < nb; i++) mark[i] = -1;
        for (Py_ssize_t j = 0; j < nb && !failed; j++) { /* column j: (l, M, part) */
            int64_t l = cl[j], M = cm[j], part = cpart[j];
            Py_ssize_t nt = 0;
            for (int side = 0; side < (M > 0 && M <= 3 ? 2 : 1); side++) { /* complex sources m = M and m = -M */
                int64_t ms = side ? -M : M;
                image(&tab, l, ms, b0, b1, b2, D, S);
                double g = ms == 0 ? 1.0 : 1.0 / SQRT2;
                double par = (ms % 2 == 0) ? 1.0 : -1.0;
                double s = (ms >= 0 ? 1.0 : par) * g, t = (ms > 0 ? -1.0 : par) * g;
                for (int dl = -2; dl <= 2; dl++)
                    for (int dm = -3; dm <= 3; dm++) {
                        double complex v = AT(S, dl, dm);
                        int64_t lt = l + dl, mt = ms + dm;
                        if (v == 0.0 || lt > L || mt < 0 || mt > lt) continue;
                        double a = creal(v), bi = cimag(v), f = mt == 0 ? 1.0 : SQRT2;
                        int64_t rc = pos[cos_index(L, lt, mt)], rs = mt > 0 ? pos[sin_index(L, lt, mt)] : -1;
                        double vc, vs; /* the entries in the rows C' and S' (operators._bands_to_entries) */
                        if (part == 0) { vc = f * s * a; vs = -SQRT2 * s * bi; }
                        else { vc = -f * t * bi; vs = -SQRT2 * t * a; }
                        if (rc >= 0 && vc != 0.0) { if (mark[rc] != j) { mark[rc] = j; touched[nt++] = rc; } acc[rc] += vc; }
                        if (rs >= 0 && vs != 0.0) { if (mark[rs] != j) { mark[rs] = j; touched[nt++] = rs; } acc[rs] += vs; }
                    }
            }
            if (mode == 0 && l > 0) {
                if (mark[j] != j) { mark[j] = j; touched[nt++] = j; }
                acc[j] += -0.5 * sigma * sigma * (double)l * (double)(l + 1);
            }
            if (n + nt > cap) { /* grow the temporaries */
                Py_ssize_t c2 = 2 * cap + nt;
                int64_t *r2 = realloc(trow, sizeof(int64_t) * c2);
                if (r2) trow = r2;
                int64_t *k2 = realloc(tcol, sizeof(int64_t) * c2);
                if (k2) tcol = k2;
                double *v2 = realloc(tval, sizeof(double) * c2);
                if (v2) tval = v2;
                if (!r2 || !k2 || !v2) { failed = 1; break; }
                cap = c2;
            }
            for (Py_ssize_t i = 0; i < nt; i++) {
                int64_t r = touched[i];
                trow[n] = r; tcol[n] = j; tval[n] = acc[r];
                double av = fabs(acc[r]);
                if (av > big) big = av;
                acc[r] = 0.0;
                n++;
            }
        }
    }
    PyObject *orows = NULL, *ocols = NULL, *ovals = NULL, *result = NULL;
    if (!failed) {
        double cut = 1e-15 * (big > 1.0 ? big : 1.0);
        /* counting sort by key (group, row), stable: columns stay increasing within a key */
        for (Py_ssize_t i = 0; i < n; i++) {
            if (!(fabs(tval[i]) >= cut)) { trow[i] = -1; continue; }
            count[(2 * (trow[i] >= nl) + (tcol[i] >= nl)) * nb + trow[i] + 1]++;
            kept++;
        }
        for (Py_ssize_t k = 0; k < 4 * nb; k++) count[k + 1] += count[k];
        Py_ssize_t c1 = count[nb], c2 = count[2 * nb], c3 = count[3 * nb];
        orows = PyBytes_FromStringAndSize(NULL, kept * 8);
        ocols = PyBytes_FromStringAndSize(NULL, kept * 8);
        ovals = PyBytes_FromStringAndSize(NULL, kept * 8);
        if (orows && ocols && ovals) {
            int64_t *rows = (int64_t *)PyBytes_AS_STRING(orows), *cols = (int64_t *)PyBytes_AS_STRING(ocols);
            double *vals = (double *)PyBytes_AS_STRING(ovals);
            for (Py_ssize_t i = 0; i < n; i++) {
                if (trow[i] < 0) continue;
                int64_t at = count[(2 * (trow[i] >= nl) + (tcol[i] >= nl)) * nb + trow[i]]++;
                rows[at] = trow[i] >= nl ? trow[i] - nl : trow[i]; /* each block in its own indices */
                cols[at] = tcol[i] >= nl ? tcol[i] - nl : tcol[i];
                vals[at] = tval[i];
            }
            result = Py_BuildValue("NNN(nnn)", orows, ocols, ovals, c1, c2, c3);
        } else {
            Py_XDECREF(orows); Py_XDECREF(ocols); Py_XDECREF(ovals);
        }
    } else {
        PyErr_NoMemory();
    }
    free(tab.nu); free(acc); free(mark); free(touched); free(trow); free(tcol); free(tval); free(count);
    release(b, 5);
    return result;
}

/* random_signs(n, draws, out): out (n, draws) float64, entry (i, d) = 1 - 2·(bit 63 of SplitMix64's
 * finaliser of the Weyl sequence at the counter k = d·n + i + 1), as steady.random_signs (in uint64:
 * the same integers, modulo 2⁶⁴) */
static PyObject *random_signs(PyObject *self, PyObject *args) {
    Py_ssize_t n, draws;
    PyObject *o;
    if (!PyArg_ParseTuple(args, "nnO", &n, &draws, &o)) return NULL;
    if (n < 0 || draws < 0 || (draws > 0 && n > PY_SSIZE_T_MAX / 8 / draws)) {
        PyErr_Format(PyExc_ValueError, "random_signs: n = %zd, draws = %zd: expected sizes >= 0 of a buffer that fits", n, draws);
        return NULL;
    }
    buf_t b[1];
    memset(b, 0, sizeof b);
    if (get_buf(o, &b[0], 'f', n * draws, 1, "out") < 0) { release(b, 1); return NULL; }
    double *out = b[0].view.buf;
    for (Py_ssize_t d = 0; d < draws; d++)
        for (Py_ssize_t i = 0; i < n; i++) {
            uint64_t z = ((uint64_t)d * (uint64_t)n + (uint64_t)i + 1u) * UINT64_C(0x9E3779B97F4A7C15);
            z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
            z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
            z ^= z >> 31;
            out[i * draws + d] = 1.0 - 2.0 * (double)(z >> 63);
        }
    release(b, 1);
    Py_RETURN_NONE;
}

/* layout(L, l, m, part): (l, m, part) of every index of the real layout of degree <= L
 * (basis._layout_arrays: m-major, cosine then sine), into three int64 buffers of (L+1)² */
static PyObject *layout(PyObject *self, PyObject *args) {
    Py_ssize_t L;
    PyObject *o[3];
    if (!PyArg_ParseTuple(args, "nOOO", &L, &o[0], &o[1], &o[2])) return NULL;
    if (check_degree(L, "layout") < 0) return NULL;
    buf_t b[3];
    memset(b, 0, sizeof b);
    for (int i = 0; i < 3; i++)
        if (get_buf(o[i], &b[i], 'i', (L + 1) * (L + 1), 1, "layout output") < 0) { release(b, 3); return NULL; }
    int64_t *l = b[0].view.buf, *m = b[1].view.buf, *part = b[2].view.buf;
    Py_ssize_t k = 0;
    for (int p = 0; p < 2; p++)
        for (Py_ssize_t mm = p; mm <= L; mm++)
            for (Py_ssize_t ll = mm; ll <= L; ll++) { l[k] = ll; m[k] = mm; part[k] = p; k++; }
    release(b, 3);
    Py_RETURN_NONE;
}

/* P_n(x) and P_{n-1}(x) by the three-term recurrence */
static void legendre_pair(long double x, Py_ssize_t n, long double *pn, long double *pn1) {
    long double p0 = 1.0L, p1 = x;
    for (Py_ssize_t j = 1; j < n; j++) {
        long double p2 = ((2.0L * j + 1.0L) * x * p1 - (long double)j * p0) / (j + 1.0L);
        p0 = p1;
        p1 = p2;
    }
    *pn = p1;
    *pn1 = p0;
}

/* gauss_nodes(n, nodes): the n Gauss–Legendre nodes cos ϑ_j, descending (basis.gauss_legendre_nodes):
 * Newton's iteration on P_n(cos ϑ) in ϑ from Tricomi's guess on the northern half, P_n and P_{n-1} by
 * the three-term recurrence, in extended precision (long double) until a step is below 1e-18 ϑ
 * (quadratic convergence: the next one is below its round-off) or stops shrinking, then rounded
 * (within an ulp of SHTns' nodes: long double cannot settle a near tie, as at n = 54).  The southern half
 * by symmetry. */
static PyObject *gauss_nodes(PyObject *self, PyObject *args) {
    Py_ssize_t n;
    PyObject *onodes;
    if (!PyArg_ParseTuple(args, "nO", &n, &onodes)) return NULL;
    buf_t b[1];
    memset(b, 0, sizeof b);
    if (n < 2 || n % 2 || n > MAX_DEGREE) { PyErr_Format(PyExc_ValueError, "gauss_nodes: n must be even, 2..%d, got %zd", MAX_DEGREE, n); return NULL; }
    if (get_buf(onodes, &b[0], 'f', n, 1, "nodes") < 0) { release(b, 1); return NULL; }
    double *x_out = b[0].view.buf;
    const long double pi = 3.141592653589793238462643383279502884L;
    for (Py_ssize_t k = 1; k <= n / 2; k++) {
        long double th = pi * (4.0L * k - 1.0L) / (4.0L * n + 2.0L), pn, pn1, last = INFINITY;
        th = th + (n - 1.0L) / (8.0L * (long double)n * n * n) / tanl(th);
        for (int it = 0; it < 60; it++) {
            long double x = cosl(th);
            legendre_pair(x, n, &pn, &pn1);
            long double step = pn * sinl(th) / (n * (pn1 - x * pn)); /* dP_n/dϑ = -n (P_{n-1} - x P_n) / sin ϑ */
            if (!(fabsl(step) < last)) break; /* at the round-off floor: the steps stopped shrinking */
            th += step;
            last = fabsl(step);
            if (last <= 1e-18L * th) break; /* relative: the nodes near the poles have small ϑ */
        }
        x_out[k - 1] = (double)cosl(th);
        x_out[n - k] = -x_out[k - 1];
    }
    release(b, 1);
    Py_RETURN_NONE;
}

/* h = ½ p·Ap + b·p */
static inline double quadratic_h(const double *A, const double *b, const double *p) {
    double h = 0.0;
    for (int a = 0; a < 3; a++) h += p[a] * (0.5 * (A[3 * a] * p[0] + A[3 * a + 1] * p[1] + A[3 * a + 2] * p[2]) + b[a]);
    return h;
}

/* gibbs_values(A, b, beta, h_shift, log_z, points, out): out = exp(-β(h(p) - h_shift) - log Z) at the
 * points (N, 3) (measures.GibbsDensity.__call__ for h = ½Π·AΠ + b·Π) */
static PyObject *gibbs_values(PyObject *self, PyObject *args) {
    PyObject *oA, *ob, *opts, *oout;
    double beta, shift, log_z;
    if (!PyArg_ParseTuple(args, "OOdddOO", &oA, &ob, &beta, &shift, &log_z, &opts, &oout)) return NULL;
    buf_t bf[4];
    memset(bf, 0, sizeof bf);
    if (get_buf(oA, &bf[0], 'f', 9, 0, "A") < 0 || get_buf(ob, &bf[1], 'f', 3, 0, "b") < 0 || get_buf(opts, &bf[2], 'f', 0, 0, "points") < 0) {
        release(bf, 4);
        return NULL;
    }
    Py_ssize_t N = bf[2].view.len / 24;
    if (bf[2].view.len != 24 * N) { release(bf, 4); PyErr_SetString(PyExc_ValueError, "gibbs_values: points must hold (N, 3) floats"); return NULL; }
    if (get_buf(oout, &bf[3], 'f', N, 1, "out") < 0) { release(bf, 4); return NULL; }
    const double *A = bf[0].view.buf, *b = bf[1].view.buf, *pts = bf[2].view.buf;
    double *out = bf[3].view.buf;
    for (Py_ssize_t i = 0; i < N; i++) out[i] = exp(-beta * (quadratic_h(A, b, pts + 3 * i) - shift) - log_z);
    release(bf, 4);
    Py_RETURN_NONE;
}

/* gibbs_sum(A, b, beta, h_lo, radius, D) -> Σ w exp(-β(h(p) - h_lo)) over the nodes p and weights w of
 * measures._polynomial_rule(D, radius) (Clenshaw–Curtis in z = cos ϑ, D + 1 nodes, times the trapezoid
 * rule in φ, D + 1 nodes; exact for spherical polynomials of degree <= D), h = ½ p·Ap + b·p. */
static PyObject *gibbs_sum(PyObject *self, PyObject *args) {
    PyObject *oA, *ob;
    double beta, h_lo, c;
    Py_ssize_t D;
    if (!PyArg_ParseTuple(args, "OOdddn", &oA, &ob, &beta, &h_lo, &c, &D)) return NULL;
    buf_t bf[2];
    memset(bf, 0, sizeof bf);
    if (D < 1 || D > 4096) { PyErr_Format(PyExc_ValueError, "gibbs_sum: D must be 1..4096 (the normaliser needs <= 127), got %zd", D); return NULL; }
    if (get_buf(oA, &bf[0], 'f', 9, 0, "A") < 0 || get_buf(ob, &bf[1], 'f', 3, 0, "b") < 0) { release(bf, 2); return NULL; }
    const double *A = bf[0].view.buf, *b = bf[1].view.buf;
    double *cp = malloc(sizeof(double) * 2 * (D + 1)), *sp = cp + D + 1;
    if (!cp) { release(bf, 2); return PyErr_NoMemory(); }
    for (Py_ssize_t i = 0; i <= D; i++) {
        double phi = (2.0 * M_PI / (D + 1)) * (double)i;
        cp[i] = cos(phi);
        sp[i] = sin(phi);
    }
    double total = 0.0;
    for (Py_ssize_t k = 0; k <= D; k++) {
        double th = (double)k * (M_PI / D), wz = 1.0;
        for (Py_ssize_t j = 1; j <= D / 2; j++) wz -= (2 * j == D ? 1.0 : 2.0) / (4.0 * j * j - 1.0) * cos(2.0 * j * th);
        wz *= ((k == 0 || k == D) ? 1.0 : 2.0) / D;
        double z = c * cos(th), st = c * sin(th), row = 0.0;
        for (Py_ssize_t i = 0; i <= D; i++) {
            double p[3] = {st * cp[i], st * sp[i], z};
            row += exp(-beta * (quadratic_h(A, b, p) - h_lo));
        }
        total += wz * row;
    }
    free(cp);
    release(bf, 2);
    return PyFloat_FromDouble(total * (2.0 * M_PI / (D + 1)) * c * c);
}

/* band_order(rows, cols, l, m, part, perm, inv) -> (kl, ku): the ordering of steady._factor — perm sorts
 * the unknowns by (m, l, part) as numpy.lexsort((part, l, m)) (the labels are distinct), inv its inverse —
 * and the lower and upper bandwidths of the entries (rows, cols) in it (labels: l, m >= 0, part 0 or 1). */
static PyObject *band_order(PyObject *self, PyObject *args) {
    PyObject *o[7];
    if (!PyArg_ParseTuple(args, "OOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6])) return NULL;
    buf_t b[7];
    memset(b, 0, sizeof b);
    if (get_buf(o[0], &b[0], 'i', 0, 0, "rows") < 0 || get_buf(o[2], &b[2], 'i', 0, 0, "l") < 0) { release(b, 7); return NULL; }
    Py_ssize_t nnz = b[0].view.len / 8, n = b[2].view.len / 8;
    if (get_buf(o[1], &b[1], 'i', nnz, 0, "cols") < 0 || get_buf(o[3], &b[3], 'i', n, 0, "m") < 0 || get_buf(o[4], &b[4], 'i', n, 0, "part") < 0 ||
        get_buf(o[5], &b[5], 'i', n, 1, "perm") < 0 || get_buf(o[6], &b[6], 'i', n, 1, "inv") < 0) { release(b, 7); return NULL; }
    const int64_t *rows = b[0].view.buf, *cols = b[1].view.buf, *l = b[2].view.buf, *m = b[3].view.buf, *part = b[4].view.buf;
    int64_t *perm = b[5].view.buf, *inv = b[6].view.buf;
    int64_t L = 0, M = 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (l[i] < 0 || m[i] < 0 || part[i] < 0 || part[i] > 1) {
            PyErr_Format(PyExc_ValueError, "band_order: unknown %zd has labels (l, m, part) = (%lld, %lld, %lld)", i, (long long)l[i], (long long)m[i], (long long)part[i]);
            release(b, 7);
            return NULL;
        }
        if (l[i] > L) L = l[i];
        if (m[i] > M) M = m[i];
    }
    for (Py_ssize_t k = 0; k < nnz; k++)
        if (rows[k] < 0 || rows[k] >= n || cols[k] < 0 || cols[k] >= n) {
            PyErr_Format(PyExc_ValueError, "band_order: entry %zd at (%lld, %lld) outside the %zd unknowns", k, (long long)rows[k], (long long)cols[k], n);
            release(b, 7);
            return NULL;
        }
    if ((double)(M + 1) * (double)(L + 1) > 1e9) { release(b, 7); PyErr_SetString(PyExc_ValueError, "band_order: labels too large"); return NULL; }
    Py_ssize_t nkey = 2 * (M + 1) * (L + 1);
    int64_t *slot = malloc(sizeof(int64_t) * nkey);
    if (!slot) { release(b, 7); return PyErr_NoMemory(); }
    for (Py_ssize_t k = 0; k < nkey; k++) slot[k] = -1;
    for (Py_ssize_t i = 0; i < n; i++) {
        int64_t key = (m[i] * (L + 1) + l[i]) * 2 + part[i];
        if (slot[key] >= 0) {
            PyErr_Format(PyExc_ValueError, "band_order: unknowns %lld and %zd have the same labels", (long long)slot[key], i);
            free(slot);
            release(b, 7);
            return NULL;
        }
        slot[key] = i;
    }
    Py_ssize_t at = 0;
    for (Py_ssize_t k = 0; k < nkey; k++)
        if (slot[k] >= 0) { perm[at] = slot[k]; inv[slot[k]] = at; at++; }
    free(slot);
    int64_t kl = 0, ku = 0;
    for (Py_ssize_t k = 0; k < nnz; k++) {
        int64_t d = inv[rows[k]] - inv[cols[k]];
        if (d > kl) kl = d;
        if (-d > ku) ku = -d;
    }
    release(b, 7);
    return Py_BuildValue("(LL)", (long long)kl, (long long)ku);
}

static PyMethodDef methods[] = {
    {"grid_synthesis", grid_synthesis, METH_VARARGS, "grid_synthesis(x, L, cos_theta, nphi, out): see fokker_planck.basis._grid_synthesis"},
    {"generator_block", generator_block, METH_VARARGS, "generator_block(...) -> (rows, cols, vals, cuts): see fokker_planck.native.generator_blocks"},
    {"ladder", ladder, METH_VARARGS, "ladder(c, w0, W1, W2, S, out): see fokker_planck.native.ladder_coefficients"},
    {"random_signs", random_signs, METH_VARARGS, "random_signs(n, draws, out): see fokker_planck.steady.random_signs"},
    {"layout", layout, METH_VARARGS, "layout(L, l, m, part): see fokker_planck.basis._layout_arrays"},
    {"band_order", band_order, METH_VARARGS, "band_order(rows, cols, l, m, part, perm, inv) -> (kl, ku): see fokker_planck.steady._factor"},
    {"gibbs_values", gibbs_values, METH_VARARGS, "gibbs_values(A, b, beta, h_shift, log_z, points, out): see fokker_planck.measures.GibbsDensity"},
    {"gibbs_sum", gibbs_sum, METH_VARARGS, "gibbs_sum(A, b, beta, h_lo, radius, D) -> float: see fokker_planck.measures._polynomial_normaliser"},
    {"gauss_nodes", gauss_nodes, METH_VARARGS, "gauss_nodes(n, nodes): see fokker_planck.basis.gauss_legendre_nodes"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_native", "Compiled kernels of fokker_planck (see fokker_planck/native.py).", -1, methods};

/* the interface version fokker_planck/native.py expects (raised with every change of a signature or meaning) */
#define NATIVE_API 3

PyMODINIT_FUNC PyInit__native(void) {
    PyObject *mod = PyModule_Create(&module);
    if (mod && PyModule_AddIntConstant(mod, "API", NATIVE_API) < 0) { Py_DECREF(mod); return NULL; }
    return mod;
}

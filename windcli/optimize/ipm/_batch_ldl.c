/* The hot loops of windcli.optimize.ipm.linalg.BatchLDL, compiled (optional extension).
 *
 * Every function does the arithmetic of the numpy path in BatchLDL (windcli/optimize/ipm/
 * linalg.py) in the same order, so that the floats are the same bit for bit: products as
 * numpy evaluates them left to right ((a*b)*c), the padded sums as t_0 + (t_1 + ... + t_w-1)
 * with the inner sum from +0.0 left to right (what ndarray.sum over an outer axis does), the sums wider
 * than the padding as np.add.reduceat does (t_0 + numpy's pairwise sum of the rest), and the
 * sparse products as scipy's csr_matvecs (y = 0, then y += a * x entry by entry). It must be
 * compiled without -ffast-math and with -ffp-contract=off (no fused multiply-add), see setup.py.
 *
 * Arrays are slot-major, C-contiguous (rows, k): element (r, c) at r * k + c; the k columns
 * are the blocks. The plain Python C API and the buffer protocol only (no numpy headers).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

typedef int64_t idx_t;

/* ------------------------------------------------------------------ buffers */
typedef struct {
    Py_buffer view;
    int held;
} buf_t;

static int get_buf(PyObject *obj, buf_t *b, char kind, int writable, const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, flags) != 0) {
        PyErr_Format(PyExc_TypeError, "%s: a C-contiguous%s buffer is needed", name,
                     writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    const char *f = b->view.format ? b->view.format : "B";
    if (f[0] == '<' || f[0] == '=' || f[0] == '@') f++;
    int ok = b->view.itemsize == 8 && f[1] == '\0' &&
             (kind == 'd' ? f[0] == 'd' : (f[0] == 'l' || f[0] == 'q'));
    if (!ok) {
        PyErr_Format(PyExc_TypeError, "%s: %s items are needed", name,
                     kind == 'd' ? "float64" : "int64");
        return -1;
    }
    return 0;
}

static void release(buf_t *bufs, int n) {
    for (int i = 0; i < n; i++)
        if (bufs[i].held) PyBuffer_Release(&bufs[i].view);
}

#define LEN(b) ((Py_ssize_t)((b).view.len / 8))
#define DPTR(b) ((double *)(b).view.buf)
#define IPTR(b) ((const idx_t *)(b).view.buf)

static int check_range(const idx_t *a, Py_ssize_t n, idx_t lo, idx_t hi, const char *name) {
    for (Py_ssize_t i = 0; i < n; i++) {
        if (a[i] < lo || a[i] >= hi) {
            PyErr_Format(PyExc_IndexError, "%s[%zd] = %lld out of [%lld, %lld)", name, i,
                         (long long)a[i], (long long)lo, (long long)hi);
            return -1;
        }
    }
    return 0;
}

/* A CSR row pointer of ``rows`` rows over ``nnz`` entries: starts at 0, ends at nnz, never
 * decreases ("<fn>: bad indptr" otherwise). */
static int check_indptr(const idx_t *ip, Py_ssize_t rows, Py_ssize_t nnz, const char *fn) {
    int bad = ip[0] != 0 || ip[rows] != nnz;
    for (Py_ssize_t i = 0; !bad && i < rows; i++) bad = ip[i + 1] < ip[i];
    if (bad) PyErr_Format(PyExc_ValueError, "%s: bad indptr", fn);
    return bad ? -1 : 0;
}

/* Whether the ng group starts st of n_terms terms are bad for np.add.reduceat's groups (width
 * 0): not starting at 0, or a group empty (the starts not increasing, the last at n_terms). */
static int bad_starts(const idx_t *st, idx_t ng, idx_t n_terms) {
    int bad = ng < 1 || st[0] != 0;
    for (idx_t g = 0; !bad && g < ng; g++) {
        idx_t end = g + 1 < ng ? st[g + 1] : n_terms;
        bad = st[g] >= end;
    }
    return bad;
}

/* ------------------------------------------------------------------ numpy's sums */
/* numpy's pairwise sum (numpy/_core/src/umath/loops_utils.h.src, PW_BLOCKSIZE 128) of the n
 * values a[0], a[stride], ...: what np.add.reduceat adds to a group's first term. */
static double pairwise_sum(const double *a, Py_ssize_t n, Py_ssize_t stride) {
    if (n < 8) {
        double res = -0.0;
        for (Py_ssize_t i = 0; i < n; i++) res += a[i * stride];
        return res;
    } else if (n <= 128) {
        double r[8], res;
        Py_ssize_t i;
        for (int j = 0; j < 8; j++) r[j] = a[j * stride];
        for (i = 8; i < n - (n % 8); i += 8)
            for (int j = 0; j < 8; j++) r[j] += a[(i + j) * stride];
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; i++) res += a[i * stride];
        return res;
    } else {
        Py_ssize_t n2 = n / 2;
        n2 -= n2 % 8;
        return pairwise_sum(a, n2, stride) + pairwise_sum(a + n2 * stride, n - n2, stride);
    }
}

/* The terms of one level, computed where they are summed (a group's terms at a time, in a
 * small buffer, instead of the level's whole array of terms): the same values, as every term
 * reads rows that no group of its level writes (earlier columns of the elimination tree).
 *   factorisation: term e = (s[pp[e]] * s[q[e]]) * s[kk[e]];
 *   solves:        term e = lv[e] * y[idx[e]]. */
typedef struct {
    const double *base;                  /* s or y */
    const double *lv;                    /* solves: the level's L values; NULL: factorisation */
    const idx_t *pp, *q, *kk;            /* factorisation */
    const idx_t *idx;                    /* solves */
    Py_ssize_t k;                        /* the columns (blocks) computed */
    Py_ssize_t ldb, ldl;                 /* row strides of base (and of the rows written:
                                            the same array) and of lv; k, but for a refined
                                            solve of some of the factor's blocks (lv's rows
                                            of all of them, refine_blocks) */
} terms_t;

static inline void term(const terms_t *T, Py_ssize_t e, double *restrict out) {
    const Py_ssize_t k = T->k, ld = T->ldb;
    if (T->lv == NULL) {
        const double *restrict a = T->base + (Py_ssize_t)T->pp[e] * ld;
        const double *restrict b = T->base + (Py_ssize_t)T->q[e] * ld;
        const double *restrict c = T->base + (Py_ssize_t)T->kk[e] * ld;
        for (Py_ssize_t i = 0; i < k; i++) out[i] = (a[i] * b[i]) * c[i];
    } else {
        const double *restrict l = T->lv + e * T->ldl;
        const double *restrict y = T->base + (Py_ssize_t)T->idx[e] * ld;
        for (Py_ssize_t i = 0; i < k; i++) out[i] = l[i] * y[i];
    }
}

/* out[g] -= sum of group g of the level's terms t (rows of k values), as BatchLDL sums them:
 *   width 0: group g is terms starts[g] .. starts[g+1]-1 (the last to n_terms-1), summed as
 *            np.add.reduceat(t, starts, axis=0);
 *   width 1: one term per group (term g);
 *   width w: term g is the first, terms ng + g*(w-1) + r (r = 0..w-2) the rest, summed as
 *            t[:ng] + t[ng:].reshape(ng, w-1, k).sum(axis=1) (that sum: +0.0, then the rest
 *            added in order).
 * ``out`` row g is at out_rows[g] (or out0 + g when out_rows is NULL). buf: room for a
 * group's terms (n_terms rows of k), acc: k values. */
static void subtract_groups(double *out, const idx_t *out_rows, idx_t out0, const terms_t *T,
                            Py_ssize_t n_terms, const idx_t *starts, Py_ssize_t ng,
                            idx_t width, Py_ssize_t k, double *restrict buf,
                            double *restrict acc) {
    for (Py_ssize_t g = 0; g < ng; g++) {
        double *restrict o = out + (Py_ssize_t)(out_rows ? out_rows[g] : out0 + g) * T->ldb;
        if (width == 0) {
            Py_ssize_t a = (Py_ssize_t)starts[g];
            Py_ssize_t b = g + 1 < ng ? (Py_ssize_t)starts[g + 1] : n_terms;
            for (Py_ssize_t e = a; e < b; e++) term(T, e, buf + (e - a) * k);
            if (b - a > 1) {
                for (Py_ssize_t c = 0; c < k; c++)
                    o[c] = o[c] - (buf[c] + pairwise_sum(buf + k + c, b - a - 1, k));
            } else {
                for (Py_ssize_t c = 0; c < k; c++) o[c] = o[c] - buf[c];
            }
        } else if (width == 1) {
            term(T, g, buf);
            for (Py_ssize_t c = 0; c < k; c++) o[c] = o[c] - buf[c];
        } else {
            term(T, g, buf);
            /* ndarray.sum over an axis starts from +0.0 (-0.0 terms give +0.0, as there) */
            for (Py_ssize_t c = 0; c < k; c++) acc[c] = 0.0;
            for (idx_t r = 0; r < width - 1; r++) {
                double *restrict row = buf + k;
                term(T, ng + g * (width - 1) + r, row);
                for (Py_ssize_t c = 0; c < k; c++) acc[c] = acc[c] + row[c];
            }
            for (Py_ssize_t c = 0; c < k; c++) o[c] = o[c] - (buf[c] + acc[c]);
        }
    }
}

/* subtract_groups' buffers: t (max_terms + 1 rows of k) and acc (k values); -1 with
 * MemoryError set and nothing held when they cannot be had. */
static int scratch(Py_ssize_t max_terms, Py_ssize_t k, double **t, double **acc) {
    *t = (double *)PyMem_RawMalloc((size_t)(max_terms + 1) * (size_t)k * sizeof(double));
    *acc = (double *)PyMem_RawMalloc((size_t)k * sizeof(double));
    if (*t && *acc) return 0;
    PyMem_RawFree(*t);
    PyMem_RawFree(*acc);
    *t = *acc = NULL;
    PyErr_NoMemory();
    return -1;
}

/* ------------------------------------------------------------------ csr_matvecs */
/* y (rows, k) = A x as scipy.sparse's csr_matvecs computes it: y = 0, then y += a * x[j] for
 * the entries of each row in stored order. */
static int csr_matvecs_body(buf_t *b, double d, Py_ssize_t k) {
    (void)d;
    if (k <= 0 || LEN(b[3]) % k || LEN(b[4]) % k || LEN(b[0]) != LEN(b[4]) / k + 1 ||
        LEN(b[1]) != LEN(b[2])) {
        PyErr_SetString(PyExc_ValueError, "csr_matvecs: inconsistent shapes");
        return -1;
    }
    Py_ssize_t rows = LEN(b[4]) / k, xrows = LEN(b[3]) / k;
    const idx_t *ip = IPTR(b[0]), *ix = IPTR(b[1]);
    const double *ad = DPTR(b[2]), *x = DPTR(b[3]);
    double *y = DPTR(b[4]);
    if (check_indptr(ip, rows, LEN(b[1]), "csr_matvecs") != 0) return -1;
    if (check_range(ix, LEN(b[1]), 0, xrows, "indices") != 0) return -1;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < rows; i++) {
        double *yi = y + i * k;
        for (Py_ssize_t c = 0; c < k; c++) yi[c] = 0.0;
        for (idx_t jj = ip[i]; jj < ip[i + 1]; jj++) {
            const double a = ad[jj];
            const double *xj = x + (Py_ssize_t)ix[jj] * k;
            for (Py_ssize_t c = 0; c < k; c++) yi[c] += a * xj[c];
        }
    }
    Py_END_ALLOW_THREADS
    return 0;
}

/* ------------------------------------------------------------------ refinement residual */
/* res = b - K sol, K's triplets ``vals`` (n_triplets, k) at level-order columns pc: as
 *   res = b - kmat @ (vals * sol[pc]);  res[lower] -= delta_c * sol[lower]
 * (kmat: CSR (N, n_triplets); lower: 1 for the (2,2) block's rows, 0 elsewhere). */
static int kkt_residual_body(buf_t *b, double delta_c, Py_ssize_t k) {
    double *acc = NULL;
    Py_ssize_t n = LEN(b[4]), nt = LEN(b[3]);
    if (k <= 0 || LEN(b[5]) != nt * k || LEN(b[6]) != n * k || LEN(b[7]) != n * k ||
        LEN(b[0]) != n + 1 || LEN(b[1]) != LEN(b[2])) {
        PyErr_SetString(PyExc_ValueError, "kkt_residual: inconsistent shapes");
        return -1;
    }
    const idx_t *ip = IPTR(b[0]), *ix = IPTR(b[1]), *pc = IPTR(b[3]), *lower = IPTR(b[4]);
    const double *ad = DPTR(b[2]), *vals = DPTR(b[5]), *sol = DPTR(b[6]);
    double *res = DPTR(b[7]);
    if (check_indptr(ip, n, LEN(b[1]), "kkt_residual") != 0) return -1;
    if (check_range(ix, LEN(b[1]), 0, nt, "indices") != 0 ||
        check_range(pc, nt, 0, n, "pc") != 0)
        return -1;
    acc = (double *)PyMem_RawMalloc((size_t)k * sizeof(double));
    if (!acc) {
        PyErr_NoMemory();
        return -1;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        for (Py_ssize_t c = 0; c < k; c++) acc[c] = 0.0;
        for (idx_t jj = ip[i]; jj < ip[i + 1]; jj++) {
            const double a = ad[jj];
            const idx_t t = ix[jj];
            const double *v = vals + (Py_ssize_t)t * k;
            const double *s = sol + (Py_ssize_t)pc[t] * k;
            for (Py_ssize_t c = 0; c < k; c++) acc[c] += a * (v[c] * s[c]);
        }
        double *r = res + i * k;  /* holds b on entry */
        for (Py_ssize_t c = 0; c < k; c++) r[c] = r[c] - acc[c];
        if (lower[i]) {
            const double *s = sol + i * k;
            for (Py_ssize_t c = 0; c < k; c++) r[c] = r[c] - delta_c * s[c];
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(acc);
    return 0;
}

/* ------------------------------------------------------------------ factorisation */
/* The numeric factorisation's levels on s (n_slots + 1, k), in place. meta (n_levels, 7):
 * pp_off, pp_len, st_off, n_groups, width, ls_off, ls_len; per level
 *   t = s[pp] * s[q] * s[kk];  s[uniq] -= (the groups of t);  s[ls] /= s[lj]
 * (pp, q, kk at pp_off; starts and uniq at st_off; ls and lj at ls_off). */
static int factorise_body(buf_t *b, double d, Py_ssize_t k) {
    (void)d;
    double *t = NULL, *acc = NULL;
    if (k <= 0 || LEN(b[0]) % k || LEN(b[1]) % 7 || LEN(b[3]) != LEN(b[2]) ||
        LEN(b[4]) != LEN(b[2]) || LEN(b[6]) != LEN(b[5]) || LEN(b[8]) != LEN(b[7])) {
        PyErr_SetString(PyExc_ValueError, "factorise: inconsistent shapes");
        return -1;
    }
    Py_ssize_t rows = LEN(b[0]) / k, n_levels = LEN(b[1]) / 7, max_terms = 0;
    const idx_t *meta = IPTR(b[1]), *pp = IPTR(b[2]), *q = IPTR(b[3]), *kk = IPTR(b[4]);
    const idx_t *st = IPTR(b[5]), *uq = IPTR(b[6]), *ls = IPTR(b[7]), *lj = IPTR(b[8]);
    double *s = DPTR(b[0]);
    if (check_range(pp, LEN(b[2]), 0, rows, "pp") || check_range(q, LEN(b[3]), 0, rows, "q") ||
        check_range(kk, LEN(b[4]), 0, rows, "kk") ||
        check_range(uq, LEN(b[6]), 0, rows, "uniq") ||
        check_range(ls, LEN(b[7]), 0, rows, "ls") || check_range(lj, LEN(b[8]), 0, rows, "lj"))
        return -1;
    for (Py_ssize_t l = 0; l < n_levels; l++) {
        const idx_t *m = meta + 7 * l;
        idx_t pp_len = m[1], ng = m[3], w = m[4];
        int bad = m[0] < 0 || pp_len < 0 || m[0] + pp_len > LEN(b[2]) || m[2] < 0 || ng < 0 ||
                  m[2] + ng > LEN(b[5]) || m[5] < 0 || m[6] < 0 ||
                  m[5] + m[6] > LEN(b[7]) || w < 0;
        if (!bad && pp_len > 0)
            bad = w == 0 ? bad_starts(st + m[2], ng, pp_len) : pp_len != ng * w;
        if (bad) {
            PyErr_Format(PyExc_ValueError, "factorise: bad level %zd", l);
            return -1;
        }
        if (pp_len > max_terms) max_terms = pp_len;
    }
    if (scratch(max_terms, k, &t, &acc) != 0) return -1;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t l = 0; l < n_levels; l++) {
        const idx_t *m = meta + 7 * l;
        idx_t off = m[0], nterm = m[1], so = m[2], ng = m[3], w = m[4];
        if (nterm > 0) {
            terms_t T = {s, NULL, pp + off, q + off, kk + off, NULL, k, k, k};
            subtract_groups(s, uq + so, 0, &T, (Py_ssize_t)nterm, st + so, (Py_ssize_t)ng, w,
                            k, t, acc);
        }
        for (idx_t e = 0; e < m[6]; e++) {
            double *x = s + (Py_ssize_t)ls[m[5] + e] * k;
            const double *dj = s + (Py_ssize_t)lj[m[5] + e] * k;
            for (Py_ssize_t c = 0; c < k; c++) x[c] = x[c] / dj[c];
        }
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(t);
    PyMem_RawFree(acc);
    return 0;
}

/* ------------------------------------------------------------------ solves */
/* One sweep of triangular levels on y (N + 1, k), in place: meta (n_levels, 7) of
 * lo, hi, idx_off, st_off, a, c, w; per level (in the order given, or reversed)
 *   t = lv[a:c] * y[idx];  y[lo:hi] -= (the groups of t). */
static int run_levels(double *y, Py_ssize_t yrows, const double *lv, Py_ssize_t lv_rows,
                      const idx_t *meta, Py_ssize_t n_levels, const idx_t *idx,
                      Py_ssize_t n_idx, const idx_t *st, Py_ssize_t n_st, int reverse,
                      Py_ssize_t k, Py_ssize_t ldl, double *t, double *acc, int check) {
    for (Py_ssize_t i = 0; i < n_levels; i++) {
        Py_ssize_t l = reverse ? n_levels - 1 - i : i;
        const idx_t *m = meta + 7 * l;
        idx_t lo = m[0], hi = m[1], io = m[2], so = m[3], a = m[4], c = m[5], w = m[6];
        idx_t nterm = c - a, ng = hi - lo;
        if (check) {
            int bad = lo < 0 || hi > yrows - 1 || ng < 1 || io < 0 || a < 0 || nterm < 1 ||
                      c > lv_rows || io + nterm > n_idx || w < 0;
            if (!bad && w == 0) {
                bad = so < 0 || so + ng > n_st || bad_starts(st + so, ng, nterm);
            } else if (!bad) {
                bad = nterm != ng * w;
            }
            for (idx_t e = 0; !bad && e < nterm; e++)
                bad = idx[io + e] < 0 || idx[io + e] >= yrows;
            if (bad) return (int)l + 1;
            continue;
        }
        terms_t T = {y, lv + (Py_ssize_t)a * ldl, NULL, NULL, NULL, idx + io, k, k, ldl};
        subtract_groups(y, NULL, lo, &T, (Py_ssize_t)nterm, st + so, (Py_ssize_t)ng, w, k, t, acc);
    }
    return 0;
}

/* (L D L^T)^-1 b in level order, as BatchLDL._solve_reg: y (N + 1, k) holds b in its first N
 * rows and 0 in the last (the padding's row); the forward levels with lf, y[:N] /= dr, the
 * backward levels (reversed) with lb. */
static int solve_body(buf_t *b, double d, Py_ssize_t k) {
    (void)d;
    double *t = NULL, *acc = NULL;
    if (k <= 0 || LEN(b[0]) % k || LEN(b[1]) % k || LEN(b[2]) % k || LEN(b[4]) % 7 ||
        LEN(b[7]) % 7 || LEN(b[3]) != LEN(b[0]) - k) {
        PyErr_SetString(PyExc_ValueError, "solve: inconsistent shapes");
        return -1;
    }
    Py_ssize_t yrows = LEN(b[0]) / k, nf = LEN(b[4]) / 7, nb = LEN(b[7]) / 7;
    const idx_t *fm = IPTR(b[4]), *bm = IPTR(b[7]);
    Py_ssize_t max_terms = 0;
    for (Py_ssize_t l = 0; l < nf; l++)
        if (fm[7 * l + 5] - fm[7 * l + 4] > max_terms) max_terms = fm[7 * l + 5] - fm[7 * l + 4];
    for (Py_ssize_t l = 0; l < nb; l++)
        if (bm[7 * l + 5] - bm[7 * l + 4] > max_terms) max_terms = bm[7 * l + 5] - bm[7 * l + 4];
    int badf = run_levels(NULL, yrows, NULL, LEN(b[1]) / k, fm, nf, IPTR(b[5]), LEN(b[5]),
                          IPTR(b[6]), LEN(b[6]), 0, k, k, NULL, NULL, 1);
    int badb = run_levels(NULL, yrows, NULL, LEN(b[2]) / k, bm, nb, IPTR(b[8]), LEN(b[8]),
                          IPTR(b[9]), LEN(b[9]), 0, k, k, NULL, NULL, 1);
    if (badf || badb) {
        PyErr_Format(PyExc_ValueError, "solve: bad %s level %d", badf ? "forward" : "backward",
                     (badf ? badf : badb) - 1);
        return -1;
    }
    if (scratch(max_terms, k, &t, &acc) != 0) return -1;
    double *y = DPTR(b[0]);
    const double *dr = DPTR(b[3]);
    Py_ssize_t n = (yrows - 1) * k;
    Py_BEGIN_ALLOW_THREADS
    run_levels(y, yrows, DPTR(b[1]), LEN(b[1]) / k, fm, nf, IPTR(b[5]), LEN(b[5]), IPTR(b[6]),
               LEN(b[6]), 0, k, k, t, acc, 0);
    for (Py_ssize_t e = 0; e < n; e++) y[e] = y[e] / dr[e];
    run_levels(y, yrows, DPTR(b[2]), LEN(b[2]) / k, bm, nb, IPTR(b[8]), LEN(b[8]), IPTR(b[9]),
               LEN(b[9]), 1, k, k, t, acc, 0);
    Py_END_ALLOW_THREADS
    PyMem_RawFree(t);
    PyMem_RawFree(acc);
    return 0;
}

/* ------------------------------------------------------------------ refined solves */
/* The refined solve of refined_solve_cols (below) in the rows of kt values of ``work``: the
 * factor's values lf, lb, dr and vals in rows of ``ld`` values (the kt blocks their first kt
 * columns). Each block is refined while its own residual asks for it: a block that needs no
 * step keeps its solution (the numpy path: np.where(need, ...)), so that a block's floats do
 * not depend on which other blocks are solved with it. */
static void refine_blocks(double *work, Py_ssize_t kt, Py_ssize_t ld, Py_ssize_t n,
                          Py_ssize_t max_terms, Py_ssize_t steps, double dc, const double *rhs,
                          const double *lf, Py_ssize_t lfr, const double *lb, Py_ssize_t lbr,
                          const double *dr, const double *vals, const double *ka,
                          const idx_t *kip, const idx_t *kix, const idx_t *pc,
                          const idx_t *perm_r, const idx_t *inv_r, const idx_t *lower,
                          const idx_t *fm, Py_ssize_t nf, const idx_t *fi, Py_ssize_t nfi,
                          const idx_t *fs, Py_ssize_t nfs, const idx_t *bm, Py_ssize_t nbk,
                          const idx_t *bi, Py_ssize_t nbi, const idx_t *bs, Py_ssize_t nbs,
                          double *out) {
    double *bb = work, *sol = bb + n * kt, *y = sol + (n + 1) * kt, *norm = y + (n + 1) * kt;
    double *need = norm + kt, *t = need + kt, *acc = t + (max_terms + 1) * kt;
    for (Py_ssize_t i = 0; i < n; i++)
        for (Py_ssize_t c = 0; c < kt; c++) bb[i * kt + c] = rhs[c * n + perm_r[i]];
    for (Py_ssize_t c = 0; c < kt; c++) {
        double mx = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            double v = fabs(bb[i * kt + c]);
            if (isnan(v) || isnan(mx)) mx = v + mx; /* NaN stays */
            else if (v > mx) mx = v;
        }
        norm[c] = isnan(mx) ? mx : (mx > 1e-300 ? mx : 1e-300);
    }
    /* the regularised solve: solve_body on sol */
    memcpy(sol, bb, (size_t)(n * kt) * sizeof(double));
    for (Py_ssize_t c = 0; c < kt; c++) sol[n * kt + c] = 0.0;
    run_levels(sol, n + 1, lf, lfr, fm, nf, fi, nfi, fs, nfs, 0, kt, ld, t, acc, 0);
    for (Py_ssize_t i = 0; i < n; i++)
        for (Py_ssize_t c = 0; c < kt; c++) sol[i * kt + c] = sol[i * kt + c] / dr[i * ld + c];
    run_levels(sol, n + 1, lb, lbr, bm, nbk, bi, nbi, bs, nbs, 1, kt, ld, t, acc, 0);
    for (Py_ssize_t it = 0; it < steps; it++) {
        /* res = b - K sol into y (kkt_residual_body) */
        for (Py_ssize_t i = 0; i < n; i++) {
            for (Py_ssize_t c = 0; c < kt; c++) acc[c] = 0.0;
            for (idx_t jj = kip[i]; jj < kip[i + 1]; jj++) {
                const double a = ka[jj];
                const idx_t tt = kix[jj];
                const double *v = vals + (Py_ssize_t)tt * ld;
                const double *sv = sol + (Py_ssize_t)pc[tt] * kt;
                for (Py_ssize_t c = 0; c < kt; c++) acc[c] += a * (v[c] * sv[c]);
            }
            double *r = y + i * kt;
            const double *bi_ = bb + i * kt;
            for (Py_ssize_t c = 0; c < kt; c++) r[c] = bi_[c] - acc[c];
            if (lower[i]) {
                const double *sv = sol + i * kt;
                for (Py_ssize_t c = 0; c < kt; c++) r[c] = r[c] - dc * sv[c];
            }
        }
        /* need per block: 1.0 or 0.0 */
        int any = 0;
        for (Py_ssize_t c = 0; c < kt; c++) {
            double mx = 0.0;
            for (Py_ssize_t i = 0; i < n; i++) {
                double v = fabs(y[i * kt + c]);
                if (isnan(v) || isnan(mx)) mx = v + mx;
                else if (v > mx) mx = v;
            }
            need[c] = mx > 1e-15 * norm[c] ? 1.0 : 0.0;
            any |= need[c] != 0.0;
        }
        if (!any) break;
        for (Py_ssize_t i = 0; i < n; i++)
            for (Py_ssize_t c = 0; c < kt; c++)
                if (need[c] == 0.0) y[i * kt + c] = 0.0;
        for (Py_ssize_t c = 0; c < kt; c++) y[n * kt + c] = 0.0;
        run_levels(y, n + 1, lf, lfr, fm, nf, fi, nfi, fs, nfs, 0, kt, ld, t, acc, 0);
        for (Py_ssize_t i = 0; i < n; i++)
            for (Py_ssize_t c = 0; c < kt; c++) y[i * kt + c] = y[i * kt + c] / dr[i * ld + c];
        run_levels(y, n + 1, lb, lbr, bm, nbk, bi, nbi, bs, nbs, 1, kt, ld, t, acc, 0);
        for (Py_ssize_t i = 0; i < n; i++)
            for (Py_ssize_t c = 0; c < kt; c++)
                if (need[c] != 0.0) sol[i * kt + c] = sol[i * kt + c] + y[i * kt + c];
    }
    for (Py_ssize_t c = 0; c < kt; c++)
        for (Py_ssize_t j = 0; j < n; j++) out[c * n + j] = sol[inv_r[j] * kt + c];
}

/* refined_solve_cols(rhs, out, lf, lb, dr, vals, fwd_meta, fwd_idx, fwd_st, bwd_meta, bwd_idx,
 * bwd_st, perm_r, inv_r, k_indptr, k_indices, k_data, pc_r, lower, cols, delta_c, steps, k,
 * kf): BatchLDL.solve of k blocks in one call, the factor's columns ``cols`` of the kf of lf,
 * lb, dr and vals (no gathers in numpy), the numpy path's operations in its order: b = rhs
 * in level order (N, k); norm = max(max |b|, 1e-300) per block (NaN where b has one); sol =
 * the regularised solve of b (solve_body); then up to ``steps`` times: res = b - K sol
 * (kkt_residual_body), need = max |res| > 1e-15 norm per block, none: stop; res of the blocks
 * that do not need it set to 0; sol = sol + the regularised solve of res where a block needs
 * it (np.where(need, ...)); out = sol back in natural order (k, N). A block's floats
 * do not depend on the other blocks (refine_blocks). */
static PyObject *refined_solve_cols(PyObject *mod, PyObject *args) {
    (void)mod;
    enum { NB = 20 };
    if (PyTuple_GET_SIZE(args) != NB + 4) {
        PyErr_SetString(PyExc_TypeError, "refined_solve_cols() takes exactly 24 arguments");
        return NULL;
    }
    double dc = PyFloat_AsDouble(PyTuple_GET_ITEM(args, NB));
    if (dc == -1.0 && PyErr_Occurred()) return NULL;
    Py_ssize_t steps = PyNumber_AsSsize_t(PyTuple_GET_ITEM(args, NB + 1), PyExc_OverflowError);
    if (steps == -1 && PyErr_Occurred()) return NULL;
    Py_ssize_t k = PyNumber_AsSsize_t(PyTuple_GET_ITEM(args, NB + 2), PyExc_OverflowError);
    if (k == -1 && PyErr_Occurred()) return NULL;
    Py_ssize_t kf = PyNumber_AsSsize_t(PyTuple_GET_ITEM(args, NB + 3), PyExc_OverflowError);
    if (kf == -1 && PyErr_Occurred()) return NULL;
    static const char *const names[NB] = {
        "out",      "rhs",     "lf",       "lb",        "dr",     "vals",   "fwd_meta",
        "fwd_idx",  "fwd_st",  "bwd_meta", "bwd_idx",   "bwd_st", "perm_r", "inv_r",
        "k_indptr", "k_indices", "k_data", "pc_r",      "lower",  "cols"};
    /* b[] in names' order: out first (writable), then the rest as the arguments come */
    static const int arg_of[NB] = {1, 0, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19};
    static const char kinds[NB + 1] = "ddddddiiiiiiiiiidiii";
    buf_t b[NB];
    memset(b, 0, sizeof b);
    PyObject *ret = NULL;
    double *work = NULL;
    for (int i = 0; i < NB; i++)
        if (get_buf(PyTuple_GET_ITEM(args, arg_of[i]), &b[i], kinds[i], i == 0, names[i]) != 0)
            goto done;
    Py_ssize_t n = LEN(b[12]);
    if (k <= 0 || kf <= 0 || n <= 0 || LEN(b[0]) != n * k || LEN(b[1]) != n * k ||
        LEN(b[2]) % kf || LEN(b[3]) % kf || LEN(b[4]) != n * kf || LEN(b[5]) % kf ||
        LEN(b[6]) % 7 || LEN(b[9]) % 7 || LEN(b[13]) != n || LEN(b[14]) != n + 1 ||
        LEN(b[15]) != LEN(b[16]) || LEN(b[17]) != LEN(b[5]) / kf || LEN(b[18]) != n ||
        LEN(b[19]) != k) {
        PyErr_SetString(PyExc_ValueError, "refined_solve_cols: inconsistent shapes");
        goto done;
    }
    if (check_range(IPTR(b[19]), k, 0, kf, "cols")) goto done;
    Py_ssize_t nt = LEN(b[17]), nf = LEN(b[6]) / 7, nbk = LEN(b[9]) / 7, max_terms = 0;
    const idx_t *fm = IPTR(b[6]), *bm = IPTR(b[9]);
    for (Py_ssize_t l = 0; l < nf; l++)
        if (fm[7 * l + 5] - fm[7 * l + 4] > max_terms) max_terms = fm[7 * l + 5] - fm[7 * l + 4];
    for (Py_ssize_t l = 0; l < nbk; l++)
        if (bm[7 * l + 5] - bm[7 * l + 4] > max_terms) max_terms = bm[7 * l + 5] - bm[7 * l + 4];
    int badf = run_levels(NULL, n + 1, NULL, LEN(b[2]) / kf, fm, nf, IPTR(b[7]), LEN(b[7]),
                          IPTR(b[8]), LEN(b[8]), 0, k, kf, NULL, NULL, 1);
    int badb = run_levels(NULL, n + 1, NULL, LEN(b[3]) / kf, bm, nbk, IPTR(b[10]), LEN(b[10]),
                          IPTR(b[11]), LEN(b[11]), 0, k, kf, NULL, NULL, 1);
    if (badf || badb) {
        PyErr_Format(PyExc_ValueError, "refined_solve_cols: bad %s level %d",
                     badf ? "forward" : "backward", (badf ? badf : badb) - 1);
        goto done;
    }
    const idx_t *kip = IPTR(b[14]), *kix = IPTR(b[15]), *pc = IPTR(b[17]);
    if (check_range(IPTR(b[12]), n, 0, n, "perm_r") || check_range(IPTR(b[13]), n, 0, n, "inv_r") ||
        check_indptr(kip, n, LEN(b[15]), "refined_solve_cols") ||
        check_range(kix, LEN(b[15]), 0, nt, "k_indices") || check_range(pc, nt, 0, n, "pc_r"))
        goto done;
    /* b, sol (n + 1 rows), y (n + 1 rows), norm, need, the levels' terms and accumulator,
     * each row of k values; unless ``cols`` is every column in order, the factor's values at
     * cols (lf, lb, dr, vals: gathered here rather than by numpy's fancy indexing, which cost
     * about a quarter of a refined solve of 100 of 144 blocks on the 74-turbine ROWP) */
    const idx_t *cols = IPTR(b[19]);
    int all = k == kf;
    for (Py_ssize_t c = 0; all && c < k; c++) all = cols[c] == c;
    Py_ssize_t lfr = LEN(b[2]) / kf, lbr = LEN(b[3]) / kf;
    size_t rows = (size_t)(3 * n + 2 + 1 + 1 + max_terms + 1 + 1);
    if (!all) rows += (size_t)(lfr + lbr + n + nt);
    work = (double *)PyMem_RawMalloc(rows * (size_t)k * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    const double *rhs = DPTR(b[1]), *lf = DPTR(b[2]), *lb = DPTR(b[3]), *dr = DPTR(b[4]);
    const double *vals = DPTR(b[5]), *ka = DPTR(b[16]);
    const idx_t *perm_r = IPTR(b[12]), *inv_r = IPTR(b[13]), *lower = IPTR(b[18]);
    double *out = DPTR(b[0]);
    Py_BEGIN_ALLOW_THREADS
    if (!all) {
        double *g = work + (size_t)(3 * n + 2 + 1 + 1 + max_terms + 1 + 1) * (size_t)k;
        const double *src[4] = {lf, lb, dr, vals};
        const Py_ssize_t nrow[4] = {lfr, lbr, n, nt};
        for (int a = 0; a < 4; a++) {
            double *dst = g;
            for (Py_ssize_t e = 0; e < nrow[a]; e++)
                for (Py_ssize_t c = 0; c < k; c++) dst[e * k + c] = src[a][e * kf + cols[c]];
            src[a] = dst;
            g += nrow[a] * k;
        }
        lf = src[0], lb = src[1], dr = src[2], vals = src[3];
    }
    refine_blocks(work, k, all ? kf : k, n, max_terms, steps, dc, rhs, lf, lfr, lb, lbr, dr,
                  vals, ka, kip, kix, pc, perm_r, inv_r, lower, fm, nf, IPTR(b[7]), LEN(b[7]),
                  IPTR(b[8]), LEN(b[8]), bm, nbk, IPTR(b[10]), LEN(b[10]), IPTR(b[11]),
                  LEN(b[11]), out);
    Py_END_ALLOW_THREADS
    ret = Py_None;
    Py_INCREF(ret);
done:
    PyMem_RawFree(work);
    release(b, NB);
    return ret;
}

/* ------------------------------------------------------------------ one block: a plan */
/* The serial method's sparse path factorises and solves one block at a time (k = 1), some
 * thirty factorisations and a hundred refined solves per dispatch of the 74-turbine ROWP, each
 * a few microseconds of arithmetic: the entry points above check every index array on every
 * call and run their loops over the blocks, which cost more than the arithmetic there. A plan
 * holds one pattern's index arrays, checked once and copied (``serial_plan``, a capsule), and
 * ``serial_factorise``/``serial_solve`` do one block's whole factorisation (the triplet values
 * assembled, s = init @ vt, the levels, the inertia and the factor's values in solve order)
 * and one whole refined solve (to level order, the regularised solves, the residuals and their
 * test, back) in one call each. The arithmetic is that of the entry points above with k = 1,
 * in the same order: the same floats bit for bit (tests/optimize/test_batch_ldl_kernel.py).
 * What the plan leaves out are the padding terms of the padded groups (width w >= 2): each is
 * 0 * 0 (the zero slot and the zero row), and the padded sums' accumulator starts at +0.0, is
 * never -0.0 after (x + y is -0.0 only when both are) and so is unchanged by adding a +-0.0.
 *
 * Groups (``*_grp``, rows of 4): the row they update, the mode (0: np.add.reduceat's first
 * term plus the pairwise sum of the rest, 1: one term, 2: the first term plus an accumulator
 * from +0.0 over the rest, left to right) and their terms [t0, t1). Levels (rows of 4 in the
 * factorisation: groups [g0, g1) then divisions [d0, d1); rows of 2 in the solves: groups
 * [g0, g1)), the backward solve's levels already in the order they run. */

enum {
    P_INIT_IP, P_INIT_IX, P_INIT_A, P_F_LEV, P_F_GRP, P_F_PP, P_F_Q, P_F_KK, P_F_LS, P_F_LJ,
    P_ORDER, P_S_FLEV, P_S_FGRP, P_S_FS, P_S_FI, P_S_BLEV, P_S_BGRP, P_S_BS, P_S_BI, P_PERM_R,
    P_INV_R, P_K_IP, P_K_IX, P_K_A, P_K_S, P_LOWER, P_COUNT
};
static const char *const PLAN_NAMES[P_COUNT] = {
    "init_indptr", "init_indices", "init_data", "f_levels", "f_groups", "f_pp", "f_q", "f_kk",
    "f_ls", "f_lj", "order", "fwd_levels", "fwd_groups", "fwd_slots", "fwd_idx", "bwd_levels",
    "bwd_groups", "bwd_slots", "bwd_idx", "perm_r", "inv_r", "k_indptr", "k_indices", "k_data",
    "k_sol", "lower"};
/* which of them are float64 (the others int64) */
static int plan_float(int i) { return i == P_INIT_A || i == P_K_A; }

typedef struct {
    Py_ssize_t n, m, size, n_slots, nw, nj, n_trip;
    int init_ones, k_ones; /* the sums' coefficients all 1.0 (a product with 1.0 is exact) */
    void *a[P_COUNT];      /* owned copies */
    Py_ssize_t len[P_COUNT];
} plan_t;

static int all_ones(const double *a, Py_ssize_t n) {
    for (Py_ssize_t i = 0; i < n; i++)
        if (a[i] != 1.0) return 0;
    return 1;
}

#define PI(p, i) ((const idx_t *)(p)->a[i])
#define PD(p, i) ((const double *)(p)->a[i])
static const char PLAN_CAPSULE[] = "windcli.optimize.ipm._batch_ldl.plan";

static void plan_free(plan_t *p) {
    if (!p) return;
    for (int i = 0; i < P_COUNT; i++) PyMem_RawFree(p->a[i]);
    PyMem_RawFree(p);
}

static void plan_capsule_free(PyObject *cap) {
    plan_free((plan_t *)PyCapsule_GetPointer(cap, PLAN_CAPSULE));
}

/* groups (rows of 4: row, mode, t0, t1) with rows in [0, rows) and terms within [0, n_terms);
 * levels (rows of ``lw``) whose groups tile [0, n_groups) in order */
static int check_groups(const idx_t *grp, Py_ssize_t ng, Py_ssize_t rows, Py_ssize_t n_terms,
                        const idx_t *lev, Py_ssize_t nl, int lw, const char *what) {
    int bad = 0;
    for (Py_ssize_t g = 0; !bad && g < ng; g++) {
        const idx_t *r = grp + 4 * g;
        bad = r[0] < 0 || r[0] >= rows || r[1] < 0 || r[1] > 2 || r[2] < 0 || r[3] <= r[2] ||
              r[3] > n_terms || (r[1] == 1 && r[3] - r[2] != 1);
    }
    idx_t at = 0;
    for (Py_ssize_t l = 0; !bad && l < nl; l++) {
        bad = lev[lw * l] != at || lev[lw * l + 1] < at || lev[lw * l + 1] > ng;
        at = lev[lw * l + 1];
    }
    if (!bad) bad = at != ng;
    if (bad) PyErr_Format(PyExc_ValueError, "serial_plan: bad %s groups or levels", what);
    return bad ? -1 : 0;
}

/* serial_plan(n, m, n_slots, nw, nj, *arrays): the arrays in PLAN_NAMES' order. */
static PyObject *serial_plan(PyObject *mod, PyObject *args) {
    (void)mod;
    if (PyTuple_GET_SIZE(args) != 5 + P_COUNT) {
        PyErr_Format(PyExc_TypeError, "serial_plan() takes exactly %d arguments", 5 + P_COUNT);
        return NULL;
    }
    Py_ssize_t sz[5];
    for (int i = 0; i < 5; i++) {
        sz[i] = PyNumber_AsSsize_t(PyTuple_GET_ITEM(args, i), PyExc_OverflowError);
        if (sz[i] == -1 && PyErr_Occurred()) return NULL;
        if (sz[i] < 0) {
            PyErr_SetString(PyExc_ValueError, "serial_plan: negative size");
            return NULL;
        }
    }
    plan_t *p = (plan_t *)PyMem_RawCalloc(1, sizeof(plan_t));
    if (!p) return PyErr_NoMemory();
    p->n = sz[0], p->m = sz[1], p->size = sz[0] + sz[1], p->n_slots = sz[2], p->nw = sz[3];
    p->nj = sz[4], p->n_trip = sz[3] + sz[0] + 2 * sz[4] + sz[1];
    for (int i = 0; i < P_COUNT; i++) {
        buf_t b;
        if (get_buf(PyTuple_GET_ITEM(args, 5 + i), &b, plan_float(i) ? 'd' : 'i', 0,
                    PLAN_NAMES[i]) != 0) {
            release(&b, 1);
            plan_free(p);
            return NULL;
        }
        p->len[i] = LEN(b);
        p->a[i] = PyMem_RawMalloc(b.view.len > 0 ? (size_t)b.view.len : 1);
        if (p->a[i]) memcpy(p->a[i], b.view.buf, (size_t)b.view.len);
        release(&b, 1);
        if (!p->a[i]) {
            plan_free(p);
            return PyErr_NoMemory();
        }
    }
    Py_ssize_t size = p->size, slots = p->n_slots, *L = p->len;
    int bad = L[P_INIT_IP] != slots + 2 || L[P_INIT_A] != L[P_INIT_IX] ||
              L[P_F_LEV] % 4 || L[P_F_GRP] % 4 || L[P_F_Q] != L[P_F_PP] ||
              L[P_F_KK] != L[P_F_PP] || L[P_F_LJ] != L[P_F_LS] || L[P_ORDER] != size ||
              L[P_S_FLEV] % 2 || L[P_S_FGRP] % 4 || L[P_S_FI] != L[P_S_FS] ||
              L[P_S_BLEV] % 2 || L[P_S_BGRP] % 4 || L[P_S_BI] != L[P_S_BS] ||
              L[P_PERM_R] != size || L[P_INV_R] != size || L[P_K_IP] != size + 1 ||
              L[P_K_A] != L[P_K_IX] || L[P_K_S] != L[P_K_IX] || L[P_LOWER] != size ||
              slots < size;
    if (bad) {
        PyErr_SetString(PyExc_ValueError, "serial_plan: inconsistent shapes");
        plan_free(p);
        return NULL;
    }
    Py_ssize_t nlev = L[P_F_LEV] / 4;
    const idx_t *flev = PI(p, P_F_LEV);
    bad = check_indptr(PI(p, P_INIT_IP), slots + 1, L[P_INIT_IX], "serial_plan init") ||
          check_range(PI(p, P_INIT_IX), L[P_INIT_IX], 0, p->n_trip, "init_indices") ||
          check_groups(PI(p, P_F_GRP), L[P_F_GRP] / 4, slots, L[P_F_PP], flev, nlev, 4,
                       "factorisation") ||
          check_range(PI(p, P_F_PP), L[P_F_PP], 0, slots + 1, "f_pp") ||
          check_range(PI(p, P_F_Q), L[P_F_Q], 0, slots + 1, "f_q") ||
          check_range(PI(p, P_F_KK), L[P_F_KK], 0, slots + 1, "f_kk") ||
          check_range(PI(p, P_F_LS), L[P_F_LS], 0, slots, "f_ls") ||
          check_range(PI(p, P_F_LJ), L[P_F_LJ], 0, slots, "f_lj") ||
          check_range(PI(p, P_ORDER), size, 0, size, "order") ||
          check_groups(PI(p, P_S_FGRP), L[P_S_FGRP] / 4, size, L[P_S_FS], PI(p, P_S_FLEV),
                       L[P_S_FLEV] / 2, 2, "forward") ||
          check_groups(PI(p, P_S_BGRP), L[P_S_BGRP] / 4, size, L[P_S_BS], PI(p, P_S_BLEV),
                       L[P_S_BLEV] / 2, 2, "backward") ||
          check_range(PI(p, P_S_FS), L[P_S_FS], 0, slots + 1, "fwd_slots") ||
          check_range(PI(p, P_S_FI), L[P_S_FI], 0, size + 1, "fwd_idx") ||
          check_range(PI(p, P_S_BS), L[P_S_BS], 0, slots + 1, "bwd_slots") ||
          check_range(PI(p, P_S_BI), L[P_S_BI], 0, size + 1, "bwd_idx") ||
          check_range(PI(p, P_PERM_R), size, 0, size, "perm_r") ||
          check_range(PI(p, P_INV_R), size, 0, size, "inv_r") ||
          check_indptr(PI(p, P_K_IP), size, L[P_K_IX], "serial_plan kmat") ||
          check_range(PI(p, P_K_IX), L[P_K_IX], 0, p->n_trip, "k_indices") ||
          check_range(PI(p, P_K_S), L[P_K_S], 0, size, "k_sol");
    for (Py_ssize_t l = 0; !bad && l < nlev; l++) {
        const idx_t *r = flev + 4 * l;
        bad = r[2] < 0 || r[3] < r[2] || r[3] > L[P_F_LS] || (l && r[2] != flev[4 * l - 1]);
        if (bad) PyErr_SetString(PyExc_ValueError, "serial_plan: bad divisions");
    }
    if (bad) {
        plan_free(p);
        return NULL;
    }
    p->init_ones = all_ones(PD(p, P_INIT_A), L[P_INIT_A]);
    p->k_ones = all_ones(PD(p, P_K_A), L[P_K_A]);
    PyObject *cap = PyCapsule_New(p, PLAN_CAPSULE, plan_capsule_free);
    if (!cap) plan_free(p);
    return cap;
}

/* o - (the group's sum) for one block, as subtract_groups does it with k = 1; term(e) is
 * (s[pp] * s[q]) * s[kk] (the factorisation, lv NULL) or lv[e] * y[idx[e]] (the solves: L's
 * values in the order of their terms, written so by the factorisation). */
typedef struct {
    const double *base;
    const double *lv;
    const idx_t *a, *b, *c; /* pp, q, kk; or -, idx, - */
} terms1_t;

static inline double term1(const terms1_t *T, idx_t e) {
    if (T->lv == NULL) return (T->base[T->a[e]] * T->base[T->b[e]]) * T->base[T->c[e]];
    return T->lv[e] * T->base[T->b[e]];
}

static void run_groups1(double *out, const idx_t *grp, idx_t g0, idx_t g1, const terms1_t *T,
                        double *buf) {
    for (idx_t g = g0; g < g1; g++) {
        const idx_t *r = grp + 4 * g;
        double *o = out + r[0];
        idx_t t0 = r[2], t1 = r[3];
        if (r[1] == 1) {
            *o = *o - term1(T, t0);
        } else if (r[1] == 2) {
            double acc = 0.0;
            for (idx_t e = t0 + 1; e < t1; e++) acc = acc + term1(T, e);
            *o = *o - (term1(T, t0) + acc);
        } else if (t1 - t0 > 1) {
            for (idx_t e = t0 + 1; e < t1; e++) buf[e - t0 - 1] = term1(T, e);
            *o = *o - (term1(T, t0) + pairwise_sum(buf, (Py_ssize_t)(t1 - t0 - 1), 1));
        } else {
            *o = *o - term1(T, t0);
        }
    }
}

/* the largest group of a plan's groups (for run_groups1's buffer) */
static Py_ssize_t widest(const idx_t *grp, Py_ssize_t ng) {
    Py_ssize_t w = 1;
    for (Py_ssize_t g = 0; g < ng; g++)
        if (grp[4 * g + 3] - grp[4 * g + 2] > w) w = grp[4 * g + 3] - grp[4 * g + 2];
    return w;
}

static plan_t *get_plan(PyObject *cap) {
    return (plan_t *)PyCapsule_GetPointer(cap, PLAN_CAPSULE);
}

/* buffers i of args (from ``first``) with their kinds and lengths checked: want[i] < 0 means
 * any length; -1 with the error set, the held ones released by the caller */
static int plan_bufs(PyObject *args, Py_ssize_t first, buf_t *b, int n, const char *kinds,
                     const Py_ssize_t *want, int out_from, const char *const *names,
                     const char *fn) {
    for (int i = 0; i < n; i++) {
        if (get_buf(PyTuple_GET_ITEM(args, first + i), &b[i], kinds[i], i >= out_from,
                    names[i]) != 0)
            return -1;
        if (want[i] >= 0 && LEN(b[i]) != want[i]) {
            PyErr_Format(PyExc_ValueError, "%s: %s has %zd items, expected %zd", fn, names[i],
                         LEN(b[i]), want[i]);
            return -1;
        }
    }
    return 0;
}

/* One block's factorisation by the plan (serial_factorise, plan_factorise_cols): the triplet
 * values [W | sigma + dw | J | J | -dc] into vt, with W's n_w values w summed into the
 * structure's W entries at w_pos (as np.add.at onto zeros; w_pos NULL: the entries themselves,
 * n_w = nw, each 0.0 + w, as np.add.at onto zeros of positions 0..nw-1 gives them), s = init @
 * vt, the levels, the inertia (returned: ok; n_positive, n_negative) and the factor's values in
 * the solves' order (lf, lb, dr, kv). buf: room for the widest group's terms. */
static int factorise1(const plan_t *p, const double *w, const idx_t *w_pos, Py_ssize_t n_w,
                      const double *sig, const double *jd, double dw, double dc, double *vt,
                      double *s, double *lf, double *lb, double *dr, double *kv, double *buf,
                      Py_ssize_t *n_pos, Py_ssize_t *n_neg) {
    Py_ssize_t n = p->n, nw = p->nw, nj = p->nj, m = p->m, slots = p->n_slots;
    Py_ssize_t npos = 0, nneg = 0;
    int ok = 1;
    /* the triplet values [W | sigma + dw | J | J | -dc] */
    for (Py_ssize_t e = 0; e < nw; e++) vt[e] = 0.0;
    if (w_pos)
        for (Py_ssize_t e = 0; e < n_w; e++) vt[w_pos[e]] += w[e];
    else
        for (Py_ssize_t e = 0; e < n_w; e++) vt[e] += w[e];
    for (Py_ssize_t i = 0; i < n; i++) vt[nw + i] = sig[i] + dw;
    for (Py_ssize_t e = 0; e < nj; e++) vt[nw + n + e] = vt[nw + n + nj + e] = jd[e];
    for (Py_ssize_t i = 0; i < m; i++) vt[nw + n + 2 * nj + i] = -dc;
    /* s = init @ vt, as csr_matvecs (a * x is x where a is 1.0) */
    const idx_t *ip = PI(p, P_INIT_IP), *ix = PI(p, P_INIT_IX);
    const double *ia = PD(p, P_INIT_A);
    for (Py_ssize_t r = 0; r <= slots; r++) {
        double y = 0.0;
        if (p->init_ones)
            for (idx_t jj = ip[r]; jj < ip[r + 1]; jj++) y += vt[ix[jj]];
        else
            for (idx_t jj = ip[r]; jj < ip[r + 1]; jj++) y += ia[jj] * vt[ix[jj]];
        s[r] = y;
    }
    /* the levels */
    const idx_t *lev = PI(p, P_F_LEV), *grp = PI(p, P_F_GRP), *ls = PI(p, P_F_LS);
    const idx_t *lj = PI(p, P_F_LJ);
    terms1_t T = {s, NULL, PI(p, P_F_PP), PI(p, P_F_Q), PI(p, P_F_KK)};
    for (Py_ssize_t l = 0; l < p->len[P_F_LEV] / 4; l++) {
        const idx_t *r = lev + 4 * l;
        run_groups1(s, grp, r[0], r[1], &T, buf);
        for (idx_t e = r[2]; e < r[3]; e++) s[ls[e]] = s[ls[e]] / s[lj[e]];
    }
    /* the inertia (BatchLDL._keep) and what the solves read */
    for (Py_ssize_t r = 0; r <= slots; r++) ok &= isfinite(s[r]) != 0;
    for (Py_ssize_t i = 0; i < p->size; i++) {
        ok &= s[i] != 0.0;
        npos += s[i] > 0.0;
        nneg += s[i] < 0.0;
    }
    const idx_t *fs = PI(p, P_S_FS), *bs = PI(p, P_S_BS), *order = PI(p, P_ORDER);
    const idx_t *kix = PI(p, P_K_IX);
    for (Py_ssize_t e = 0; e < p->len[P_S_FS]; e++) lf[e] = s[fs[e]];
    for (Py_ssize_t e = 0; e < p->len[P_S_BS]; e++) lb[e] = s[bs[e]];
    for (Py_ssize_t i = 0; i < p->size; i++) dr[i] = s[order[i]];
    for (Py_ssize_t e = 0; e < p->len[P_K_IX]; e++) kv[e] = vt[kix[e]];
    *n_pos = npos;
    *n_neg = nneg;
    return ok;
}

/* serial_factorise(plan, w_data, w_pos, sigma, jd, vt, s, lf, lb, dr, kv, delta_w, delta_c)
 * -> (ok, n_positive, n_negative): BatchLDL.factorise_with of one free block (every variable
 * free: the diagonal sigma + delta_w) with the W values w_data summed into the structure's W
 * entries at w_pos (as np.add.at onto zeros). Writes the triplet values to vt and the slots
 * to s (both scratch), and what serial_solve needs: L's values in the order of the forward
 * and the backward solves' terms (lf, lb), D in level order (dr) and the triplet values in
 * the order of the refinement's K entries (kv). */
static PyObject *serial_factorise(PyObject *mod, PyObject *args) {
    (void)mod;
    if (PyTuple_GET_SIZE(args) != 13) {
        PyErr_SetString(PyExc_TypeError, "serial_factorise() takes exactly 13 arguments");
        return NULL;
    }
    plan_t *p = get_plan(PyTuple_GET_ITEM(args, 0));
    if (!p) return NULL;
    double dw = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 11));
    if (dw == -1.0 && PyErr_Occurred()) return NULL;
    double dc = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 12));
    if (dc == -1.0 && PyErr_Occurred()) return NULL;
    static const char *const names[10] = {"w_data", "w_pos", "sigma", "jd", "vt",
                                          "s",      "lf",    "lb",    "dr", "kv"};
    const Py_ssize_t want[10] = {-1,           -1,           p->n,    p->nj,
                                 p->n_trip,    p->n_slots + 1, p->len[P_S_FS],
                                 p->len[P_S_BS], p->size,    p->len[P_K_IX]};
    buf_t b[10];
    memset(b, 0, sizeof b);
    double *buf = NULL;
    PyObject *ret = NULL;
    if (plan_bufs(args, 1, b, 10, "didddddddd", want, 4, names, "serial_factorise") != 0)
        goto done;
    if (LEN(b[1]) != LEN(b[0])) {
        PyErr_SetString(PyExc_ValueError, "serial_factorise: w_pos and w_data differ in size");
        goto done;
    }
    const idx_t *w_pos = IPTR(b[1]);
    if (check_range(w_pos, LEN(b[1]), 0, p->nw, "w_pos") != 0) goto done;
    buf = (double *)PyMem_RawMalloc(
        (size_t)widest(PI(p, P_F_GRP), p->len[P_F_GRP] / 4) * sizeof(double));
    if (!buf) {
        PyErr_NoMemory();
        goto done;
    }
    Py_ssize_t npos = 0, nneg = 0;
    int ok;
    Py_BEGIN_ALLOW_THREADS
    ok = factorise1(p, DPTR(b[0]), IPTR(b[1]), LEN(b[0]), DPTR(b[2]), DPTR(b[3]), dw, dc,
                    DPTR(b[4]), DPTR(b[5]), DPTR(b[6]), DPTR(b[7]), DPTR(b[8]), DPTR(b[9]), buf,
                    &npos, &nneg);
    Py_END_ALLOW_THREADS
    ret = Py_BuildValue("(inn)", ok, npos, nneg);
done:
    PyMem_RawFree(buf);
    release(b, 10);
    return ret;
}

/* (L D L^T)^-1 y in level order, in place (y: size + 1 values, the last 0), as solve_body */
static void solve_reg1(const plan_t *p, double *y, const double *lf, const double *lb,
                       const double *dr, double *buf) {
    terms1_t F = {y, lf, NULL, PI(p, P_S_FI), NULL};
    terms1_t B = {y, lb, NULL, PI(p, P_S_BI), NULL};
    const idx_t *fl = PI(p, P_S_FLEV), *bl = PI(p, P_S_BLEV);
    for (Py_ssize_t l = 0; l < p->len[P_S_FLEV] / 2; l++)
        run_groups1(y, PI(p, P_S_FGRP), fl[2 * l], fl[2 * l + 1], &F, buf);
    for (Py_ssize_t i = 0; i < p->size; i++) y[i] = y[i] / dr[i];
    for (Py_ssize_t l = 0; l < p->len[P_S_BLEV] / 2; l++)
        run_groups1(y, PI(p, P_S_BGRP), bl[2 * l], bl[2 * l + 1], &B, buf);
}

/* max |a| as np.max(np.abs(a)): NaN where one is NaN */
static double max_abs(const double *a, Py_ssize_t n) {
    double mx = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = fabs(a[i]);
        if (isnan(v)) return v;
        if (v > mx) mx = v;
    }
    return mx;
}

/* One block's refined solve by the plan (serial_solve, plan_solve_cols) into out (natural
 * order), with the factor lf, lb, dr, kv of factorise1: the regularised solve and up to
 * ``steps`` refinement steps on the unregularised system while max |res| > 1e-15
 * max(max |b|, 1e-300), the residual as kkt_residual_body's. work: 3 size + 2 values and room
 * for the widest group's terms. */
static void solve1(const plan_t *p, const double *rhs, double *out, const double *lf,
                   const double *lb, const double *dr, const double *kv, double dc,
                   Py_ssize_t steps, double *work) {
    Py_ssize_t size = p->size;
    double *bb = work, *sol = work + size, *y = work + 2 * size + 1, *gbuf = work + 3 * size + 2;
    const idx_t *perm_r = PI(p, P_PERM_R), *inv_r = PI(p, P_INV_R);
    for (Py_ssize_t i = 0; i < size; i++) bb[i] = rhs[perm_r[i]];
    double norm = max_abs(bb, size);
    if (!(norm >= 1e-300) && !isnan(norm)) norm = 1e-300; /* np.maximum(., 1e-300) */
    memcpy(sol, bb, (size_t)size * sizeof(double));
    sol[size] = 0.0;
    solve_reg1(p, sol, lf, lb, dr, gbuf);
    const idx_t *kip = PI(p, P_K_IP), *ks = PI(p, P_K_S), *lower = PI(p, P_LOWER);
    const double *ka = PD(p, P_K_A);
    for (Py_ssize_t it = 0; it < steps; it++) {
        /* res = b - K sol (kkt_residual_body, k = 1; a * x is x where a is 1.0), into y */
        for (Py_ssize_t i = 0; i < size; i++) {
            double acc = 0.0;
            if (p->k_ones)
                for (idx_t jj = kip[i]; jj < kip[i + 1]; jj++) acc += kv[jj] * sol[ks[jj]];
            else
                for (idx_t jj = kip[i]; jj < kip[i + 1]; jj++)
                    acc += ka[jj] * (kv[jj] * sol[ks[jj]]);
            double r = bb[i] - acc;
            if (lower[i]) r = r - dc * sol[i];
            y[i] = r;
        }
        if (!(max_abs(y, size) > 1e-15 * norm)) break;
        y[size] = 0.0;
        solve_reg1(p, y, lf, lb, dr, gbuf);
        for (Py_ssize_t i = 0; i < size; i++) sol[i] = sol[i] + y[i];
    }
    for (Py_ssize_t j = 0; j < size; j++) out[j] = sol[inv_r[j]];
}

/* serial_solve(plan, rhs, out, lf, lb, dr, kv, delta_c, refine_steps): BatchLDL.solve of one
 * block with serial_factorise's factor, into out (natural order): the regularised solve and
 * up to refine_steps refinement steps on the unregularised system while max |res| > 1e-15
 * max(max |b|, 1e-300), the residual as kkt_residual_body's. */
static PyObject *serial_solve(PyObject *mod, PyObject *args) {
    (void)mod;
    if (PyTuple_GET_SIZE(args) != 9) {
        PyErr_SetString(PyExc_TypeError, "serial_solve() takes exactly 9 arguments");
        return NULL;
    }
    plan_t *p = get_plan(PyTuple_GET_ITEM(args, 0));
    if (!p) return NULL;
    double dc = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 7));
    if (dc == -1.0 && PyErr_Occurred()) return NULL;
    Py_ssize_t steps = PyNumber_AsSsize_t(PyTuple_GET_ITEM(args, 8), PyExc_OverflowError);
    if (steps == -1 && PyErr_Occurred()) return NULL;
    static const char *const names[6] = {"rhs", "lf", "lb", "dr", "kv", "out"};
    Py_ssize_t size = p->size;
    const Py_ssize_t want[6] = {size, p->len[P_S_FS], p->len[P_S_BS], size, p->len[P_K_IX],
                                size};
    buf_t b[6];
    memset(b, 0, sizeof b);
    PyObject *ret = NULL;
    double *work = NULL;
    /* argument order: rhs, out, lf, lb, dr, kv; b[] in names' order (out last, writable) */
    int map[6] = {1, 3, 4, 5, 6, 2};
    for (int i = 0; i < 6; i++) {
        if (get_buf(PyTuple_GET_ITEM(args, map[i]), &b[i], 'd', i == 5, names[i]) != 0)
            goto done;
        if (LEN(b[i]) != want[i]) {
            PyErr_Format(PyExc_ValueError, "serial_solve: %s has %zd items, expected %zd",
                         names[i], LEN(b[i]), want[i]);
            goto done;
        }
    }
    Py_ssize_t wb = widest(PI(p, P_S_FGRP), p->len[P_S_FGRP] / 4);
    Py_ssize_t wb2 = widest(PI(p, P_S_BGRP), p->len[P_S_BGRP] / 4);
    if (wb2 > wb) wb = wb2;
    /* b, sol (size + 1), y (size + 1), the group buffer */
    work = (double *)PyMem_RawMalloc((size_t)(3 * size + 2 + wb) * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    const double *rhs = DPTR(b[0]), *lf = DPTR(b[1]), *lb = DPTR(b[2]), *dr = DPTR(b[3]);
    const double *kv = DPTR(b[4]);
    double *out = DPTR(b[5]);
    Py_BEGIN_ALLOW_THREADS
    solve1(p, rhs, out, lf, lb, dr, kv, dc, steps, work);
    Py_END_ALLOW_THREADS
    ret = Py_None;
    Py_INCREF(ret);
done:
    PyMem_RawFree(work);
    release(b, 6);
    return ret;
}

/* ------------------------------------------------------------------ k blocks by the plan */
/* A batch's iteration of few blocks ran the entry points above, which check every index array
 * at every call and loop over the blocks inside each term (about 0.3 ms a refined solve of
 * the 74-turbine ROWP at k = 2, against 0.04 ms for the plan's one block): plan_factorise_cols
 * and plan_solve_cols run the plan's one-block factorisation and refined solve (factorise1,
 * solve1) for each of k blocks in one call, the blocks' factors block-major (a row per block of
 * kf). A block's arithmetic is the plan's, which is the general path's with one block (see the
 * plan above), and no block's numbers depend on another's: the same floats as the general path
 * of all k blocks at once (tests/optimize/test_batch_ldl_kernel.py). */

/* the integers at args[i], i in idx (n of them), into out; -1 with the error set */
static int sizes_at(PyObject *args, const int *idx, int n, Py_ssize_t *out) {
    for (int i = 0; i < n; i++) {
        out[i] = PyNumber_AsSsize_t(PyTuple_GET_ITEM(args, idx[i]), PyExc_OverflowError);
        if (out[i] == -1 && PyErr_Occurred()) return -1;
    }
    return 0;
}

/* plan_factorise_cols(plan, w, sigma, jd, cols, vt, s, lf, lb, dr, kv, inertia, delta_c, k,
 * kf): block c of k (w (k, nw): W's values at the structure's W entries; sigma (k, n): the
 * diagonal, delta_w and the fixed variables' 1.0 included; jd (k, nj)) factorised into row
 * cols[c] of the factor lf (kf, .), lb, dr, kv as serial_factorise with delta_w 0 and w_pos
 * 0..nw-1; inertia (k, 3) = (ok, n_positive, n_negative). vt and s: one block's scratch. */
static PyObject *plan_factorise_cols(PyObject *mod, PyObject *args) {
    (void)mod;
    if (PyTuple_GET_SIZE(args) != 15) {
        PyErr_SetString(PyExc_TypeError, "plan_factorise_cols() takes exactly 15 arguments");
        return NULL;
    }
    plan_t *p = get_plan(PyTuple_GET_ITEM(args, 0));
    if (!p) return NULL;
    double dc = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 12));
    if (dc == -1.0 && PyErr_Occurred()) return NULL;
    static const int at[2] = {13, 14};
    Py_ssize_t kk[2];
    if (sizes_at(args, at, 2, kk) != 0) return NULL;
    Py_ssize_t k = kk[0], kf = kk[1];
    if (k < 0 || kf < k) {
        PyErr_SetString(PyExc_ValueError, "plan_factorise_cols: bad k or kf");
        return NULL;
    }
    static const char *const names[11] = {"w", "sigma", "jd", "cols", "vt", "s",
                                          "lf", "lb", "dr", "kv", "inertia"};
    const Py_ssize_t want[11] = {k * p->nw,          k * p->n,  k * p->nj,
                                 k,                  p->n_trip, p->n_slots + 1,
                                 kf * p->len[P_S_FS], kf * p->len[P_S_BS], kf * p->size,
                                 kf * p->len[P_K_IX], 3 * k};
    buf_t b[11];
    memset(b, 0, sizeof b);
    double *buf = NULL;
    PyObject *ret = NULL;
    if (plan_bufs(args, 1, b, 11, "dddiddddddi", want, 4, names, "plan_factorise_cols") != 0)
        goto done;
    const idx_t *cols = IPTR(b[3]);
    if (check_range(cols, k, 0, kf, "cols") != 0) goto done;
    buf = (double *)PyMem_RawMalloc(
        (size_t)widest(PI(p, P_F_GRP), p->len[P_F_GRP] / 4) * sizeof(double));
    if (!buf) {
        PyErr_NoMemory();
        goto done;
    }
    const double *w = DPTR(b[0]), *sig = DPTR(b[1]), *jd = DPTR(b[2]);
    double *vt = DPTR(b[4]), *s = DPTR(b[5]), *lf = DPTR(b[6]), *lb = DPTR(b[7]);
    double *dr = DPTR(b[8]), *kv = DPTR(b[9]);
    idx_t *inertia = (idx_t *)b[10].view.buf;
    Py_ssize_t nfs = p->len[P_S_FS], nbs = p->len[P_S_BS], nk = p->len[P_K_IX];
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t c = 0; c < k; c++) {
        Py_ssize_t r = (Py_ssize_t)cols[c], npos = 0, nneg = 0;
        int ok = factorise1(p, w + c * p->nw, NULL, p->nw, sig + c * p->n, jd + c * p->nj, 0.0,
                            dc, vt, s, lf + r * nfs, lb + r * nbs, dr + r * p->size,
                            kv + r * nk, buf, &npos, &nneg);
        inertia[3 * c] = ok, inertia[3 * c + 1] = npos, inertia[3 * c + 2] = nneg;
    }
    Py_END_ALLOW_THREADS
    ret = Py_None;
    Py_INCREF(ret);
done:
    PyMem_RawFree(buf);
    release(b, 11);
    return ret;
}

/* plan_solve_cols(plan, rhs, lf, lb, dr, kv, cols, out, delta_c, steps, k, kf): block c of k
 * (rhs (k, size)) solved with row cols[c] of plan_factorise_cols' factor, as serial_solve,
 * into out (k, size). */
static PyObject *plan_solve_cols(PyObject *mod, PyObject *args) {
    (void)mod;
    if (PyTuple_GET_SIZE(args) != 12) {
        PyErr_SetString(PyExc_TypeError, "plan_solve_cols() takes exactly 12 arguments");
        return NULL;
    }
    plan_t *p = get_plan(PyTuple_GET_ITEM(args, 0));
    if (!p) return NULL;
    double dc = PyFloat_AsDouble(PyTuple_GET_ITEM(args, 8));
    if (dc == -1.0 && PyErr_Occurred()) return NULL;
    static const int at[3] = {9, 10, 11};
    Py_ssize_t kk[3];
    if (sizes_at(args, at, 3, kk) != 0) return NULL;
    Py_ssize_t steps = kk[0], k = kk[1], kf = kk[2], size = p->size;
    if (k < 0 || kf < k) {
        PyErr_SetString(PyExc_ValueError, "plan_solve_cols: bad k or kf");
        return NULL;
    }
    static const char *const names[7] = {"rhs", "lf", "lb", "dr", "kv", "cols", "out"};
    Py_ssize_t nfs = p->len[P_S_FS], nbs = p->len[P_S_BS], nk = p->len[P_K_IX];
    const Py_ssize_t want[7] = {k * size, kf * nfs, kf * nbs, kf * size, kf * nk, k, k * size};
    buf_t b[7];
    memset(b, 0, sizeof b);
    double *work = NULL;
    PyObject *ret = NULL;
    if (plan_bufs(args, 1, b, 7, "dddddid", want, 6, names, "plan_solve_cols") != 0) goto done;
    const idx_t *cols = IPTR(b[5]);
    if (check_range(cols, k, 0, kf, "cols") != 0) goto done;
    Py_ssize_t wb = widest(PI(p, P_S_FGRP), p->len[P_S_FGRP] / 4);
    Py_ssize_t wb2 = widest(PI(p, P_S_BGRP), p->len[P_S_BGRP] / 4);
    if (wb2 > wb) wb = wb2;
    work = (double *)PyMem_RawMalloc((size_t)(3 * size + 2 + wb) * sizeof(double));
    if (!work) {
        PyErr_NoMemory();
        goto done;
    }
    const double *rhs = DPTR(b[0]), *lf = DPTR(b[1]), *lb = DPTR(b[2]), *dr = DPTR(b[3]);
    const double *kv = DPTR(b[4]);
    double *out = DPTR(b[6]);
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t c = 0; c < k; c++) {
        Py_ssize_t r = (Py_ssize_t)cols[c];
        solve1(p, rhs + c * size, out + c * size, lf + r * nfs, lb + r * nbs, dr + r * size,
               kv + r * nk, dc, steps, work);
    }
    Py_END_ALLOW_THREADS
    ret = Py_None;
    Py_INCREF(ret);
done:
    PyMem_RawFree(work);
    release(b, 7);
    return ret;
}

/* ------------------------------------------------------------------ entry points */
#define MAX_BUFS 10

/* An entry point: its name, n buffers (kinds[i] 'd' float64 or 'i' int64; the one at ``out``
 * writable), then a float where ``with_d``, then k, the number of blocks; and its body, which
 * checks the shapes and computes (0, or -1 with the error set). */
typedef int (*body_t)(buf_t *b, double d, Py_ssize_t k);
typedef struct {
    const char *fn;
    int n, out, with_d;
    const char *kinds;
    const char *names[MAX_BUFS];
    body_t body;
} entry_t;

/* Run entry e on args (what PyArg_ParseTuple's "O...O[d]n" takes: d as its "d", k as its "n"):
 * the buffers acquired, the body run on them, the buffers released; None, or NULL with the
 * error set. */
static PyObject *run_entry(const entry_t *e, PyObject *args) {
    Py_ssize_t want = e->n + e->with_d + 1, got = PyTuple_GET_SIZE(args);
    if (got != want) {
        PyErr_Format(PyExc_TypeError, "%s() takes exactly %zd arguments (%zd given)", e->fn, want,
                     got);
        return NULL;
    }
    double d = 0.0;
    if (e->with_d) {
        d = PyFloat_AsDouble(PyTuple_GET_ITEM(args, e->n));
        if (d == -1.0 && PyErr_Occurred()) return NULL;
    }
    Py_ssize_t k = PyNumber_AsSsize_t(PyTuple_GET_ITEM(args, want - 1), PyExc_OverflowError);
    if (k == -1 && PyErr_Occurred()) return NULL;
    buf_t b[MAX_BUFS];
    memset(b, 0, sizeof b);
    int bad = 0;
    for (int i = 0; !bad && i < e->n; i++)
        bad = get_buf(PyTuple_GET_ITEM(args, i), &b[i], e->kinds[i], i == e->out, e->names[i]);
    if (!bad) bad = e->body(b, d, k);
    release(b, e->n);
    if (bad) return NULL;
    Py_RETURN_NONE;
}

static const entry_t ENTRIES[] = {
    {"csr_matvecs", 5, 4, 0, "iiddd", {"indptr", "indices", "data", "x", "y"}, csr_matvecs_body},
    {"kkt_residual", 8, 7, 1, "iidiiddd",
     {"indptr", "indices", "data", "pc", "lower", "vals", "sol", "b_res"}, kkt_residual_body},
    {"factorise", 9, 0, 0, "diiiiiiii",
     {"s", "meta", "pp", "q", "kk", "starts", "uniq", "ls", "lj"}, factorise_body},
    {"solve", 10, 0, 0, "ddddiiiiii",
     {"y", "lf", "lb", "dr", "fwd_meta", "fwd_idx", "fwd_st", "bwd_meta", "bwd_idx", "bwd_st"},
     solve_body},
};

/* the module's functions (the module object unused) */
static PyObject *csr_matvecs(PyObject *m, PyObject *args) { return run_entry(&ENTRIES[0], args); }
static PyObject *kkt_residual(PyObject *m, PyObject *args) { return run_entry(&ENTRIES[1], args); }
static PyObject *factorise(PyObject *m, PyObject *args) { return run_entry(&ENTRIES[2], args); }
static PyObject *solve(PyObject *m, PyObject *args) { return run_entry(&ENTRIES[3], args); }

/* ------------------------------------------------------------------ module */
static PyMethodDef methods[] = {
    {"csr_matvecs", csr_matvecs, METH_VARARGS,
     "csr_matvecs(indptr, indices, data, x, y, k): y = A x as scipy's csr_matvecs."},
    {"kkt_residual", kkt_residual, METH_VARARGS,
     "kkt_residual(indptr, indices, data, pc, lower, vals, sol, res, delta_c, k): res (holding "
     "b) = b - K sol."},
    {"factorise", factorise, METH_VARARGS,
     "factorise(s, meta, pp, q, kk, starts, uniq, ls, lj, k): BatchLDL's levels, in place."},
    {"solve", solve, METH_VARARGS,
     "solve(y, lf, lb, dr, fwd_meta, fwd_idx, fwd_st, bwd_meta, bwd_idx, bwd_st, k): "
     "(L D L^T)^-1 y in place."},
    {"refined_solve_cols", refined_solve_cols, METH_VARARGS,
     "refined_solve_cols(rhs, out, lf, lb, dr, vals, fwd_meta, fwd_idx, fwd_st, bwd_meta, "
     "bwd_idx, bwd_st, perm_r, inv_r, k_indptr, k_indices, k_data, pc_r, lower, cols, delta_c, "
     "steps, k, kf): BatchLDL.solve of k blocks, the factor's columns cols."},
    {"serial_plan", serial_plan, METH_VARARGS,
     "serial_plan(n, m, n_slots, nw, nj, *arrays): one pattern's one-block plan (a capsule)."},
    {"serial_factorise", serial_factorise, METH_VARARGS,
     "serial_factorise(plan, w_data, w_pos, sigma, jd, vt, s, lf, lb, dr, kv, delta_w, "
     "delta_c): "
     "one block's factorisation; (ok, n_positive, n_negative)."},
    {"serial_solve", serial_solve, METH_VARARGS,
     "serial_solve(plan, rhs, out, lf, lb, dr, kv, delta_c, refine_steps): one block's "
     "refined solve into out."},
    {"plan_factorise_cols", plan_factorise_cols, METH_VARARGS,
     "plan_factorise_cols(plan, w, sigma, jd, cols, vt, s, lf, lb, dr, kv, inertia, delta_c, "
     "k, kf): k blocks' factorisations by the plan into rows cols of the factor."},
    {"plan_solve_cols", plan_solve_cols, METH_VARARGS,
     "plan_solve_cols(plan, rhs, lf, lb, dr, kv, cols, out, delta_c, steps, k, kf): k blocks' "
     "refined solves by the plan with rows cols of the factor."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef moduledef = {
    PyModuleDef_HEAD_INIT, "_batch_ldl",
    "BatchLDL's hot loops, compiled: the numpy path's floats bit for bit (_batch_ldl.c).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__batch_ldl(void) { return PyModule_Create(&moduledef); }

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
    Py_ssize_t k;
} terms_t;

static inline void term(const terms_t *T, Py_ssize_t e, double *restrict out) {
    const Py_ssize_t k = T->k;
    if (T->lv == NULL) {
        const double *restrict a = T->base + (Py_ssize_t)T->pp[e] * k;
        const double *restrict b = T->base + (Py_ssize_t)T->q[e] * k;
        const double *restrict c = T->base + (Py_ssize_t)T->kk[e] * k;
        for (Py_ssize_t i = 0; i < k; i++) out[i] = (a[i] * b[i]) * c[i];
    } else {
        const double *restrict l = T->lv + e * k;
        const double *restrict y = T->base + (Py_ssize_t)T->idx[e] * k;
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
        double *restrict o = out + (Py_ssize_t)(out_rows ? out_rows[g] : out0 + g) * k;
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
            terms_t T = {s, NULL, pp + off, q + off, kk + off, NULL, k};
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
                      Py_ssize_t k, double *t, double *acc, int check) {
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
        terms_t T = {y, lv + (Py_ssize_t)a * k, NULL, NULL, NULL, idx + io, k};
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
                          IPTR(b[6]), LEN(b[6]), 0, k, NULL, NULL, 1);
    int badb = run_levels(NULL, yrows, NULL, LEN(b[2]) / k, bm, nb, IPTR(b[8]), LEN(b[8]),
                          IPTR(b[9]), LEN(b[9]), 0, k, NULL, NULL, 1);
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
               LEN(b[6]), 0, k, t, acc, 0);
    for (Py_ssize_t e = 0; e < n; e++) y[e] = y[e] / dr[e];
    run_levels(y, yrows, DPTR(b[2]), LEN(b[2]) / k, bm, nb, IPTR(b[8]), LEN(b[8]), IPTR(b[9]),
               LEN(b[9]), 1, k, t, acc, 0);
    Py_END_ALLOW_THREADS
    PyMem_RawFree(t);
    PyMem_RawFree(acc);
    return 0;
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
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef moduledef = {
    PyModuleDef_HEAD_INIT, "_batch_ldl",
    "BatchLDL's hot loops, compiled: the numpy path's floats bit for bit (_batch_ldl.c).", -1,
    methods,
};

PyMODINIT_FUNC PyInit__batch_ldl(void) { return PyModule_Create(&moduledef); }

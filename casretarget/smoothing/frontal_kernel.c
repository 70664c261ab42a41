/* Frontal Cholesky of the condensed Newton matrix: the numeric loop of
 * casretarget.smoothing.frontal.FrontalCholesky in C (compiled on first use with the
 * machine's C compiler, kept in the cache directory; see frontal.py).
 *
 * BLAS / LAPACK are not linked: their addresses come from scipy's cython_blas /
 * cython_lapack capsules (cr_set_blas), the same OpenBLAS scipy.linalg calls.
 *
 * Storage: one array `work`; front g is column-major nf[g] x nf[g] at work + off[g]. After
 * cr_factor, its leading no[g] x no[g] lower triangle is L11, the block below it L21, and
 * the trailing block (lower triangle) the Schur complement carried to the next front.
 */
#include <string.h>

typedef void (*potrf_t)(char *, int *, double *, int *, int *);
typedef void (*trsm_t)(char *, char *, char *, char *, int *, int *, double *, double *, int *,
                       double *, int *);
typedef void (*syrk_t)(char *, char *, int *, int *, double *, double *, int *, double *,
                       double *, int *);
typedef void (*trsv_t)(char *, char *, char *, int *, double *, int *, double *, int *);
typedef void (*gemv_t)(char *, int *, int *, double *, double *, int *, double *, int *,
                       double *, double *, int *);

static potrf_t potrf_;
static trsm_t trsm_;
static syrk_t syrk_;
static trsv_t trsv_;
static gemv_t gemv_;

void cr_set_blas(void *potrf, void *trsm, void *syrk, void *trsv, void *gemv) {
    potrf_ = (potrf_t)potrf;
    trsm_ = (trsm_t)trsm;
    syrk_ = (syrk_t)syrk;
    trsv_ = (trsv_t)trsv;
    gemv_ = (gemv_t)gemv;
}

/* Factorise; returns 0, or g + 1 when the pivot block of front g is not positive definite.
 * fill_*: entries of `data` scattered into each front (flat destination, source slot);
 * carry_*: lower-triangle entries of the previous front's trailing block added into each
 * front (flat source in the previous front, flat destination). */
int cr_factor(int ng, const int *no, const int *nf, const long *off, double *work,
              const long *fill_ptr, const long *fill_dst, const long *fill_src,
              const double *data, const long *carry_ptr, const long *carry_src,
              const long *carry_dst, double delta) {
    char L = 'L', R = 'R', T = 'T', N = 'N';
    double one = 1.0, minus_one = -1.0;
    for (int g = 0; g < ng; ++g) {
        int n = nf[g], o = no[g], r = nf[g] - no[g], info = 0;
        double *f = work + off[g];
        for (int j = 0; j < n; ++j) /* the lower triangle only: nothing reads the upper */
            memset(f + (long)j * n + j, 0, sizeof(double) * (size_t)(n - j));
        for (long e = fill_ptr[g]; e < fill_ptr[g + 1]; ++e) f[fill_dst[e]] = data[fill_src[e]];
        if (g > 0) {
            const double *p = work + off[g - 1];
            for (long e = carry_ptr[g]; e < carry_ptr[g + 1]; ++e) f[carry_dst[e]] += p[carry_src[e]];
        }
        if (delta != 0.0)
            for (int i = 0; i < o; ++i) f[(long)i * n + i] += delta;
        potrf_(&L, &o, f, &n, &info);
        if (info != 0) return g + 1;
        if (r > 0) { /* L21 = A21 L11^-T; trailing -= L21 L21^T (lower) */
            trsm_(&R, &L, &T, &N, &r, &o, &one, f, &n, f + o, &n);
            syrk_(&L, &N, &r, &o, &minus_one, f + o, &n, &one, f + o + (long)o * n, &n);
        }
    }
    return 0;
}

/* Solve L L^T x = z in place (z in the elimination order). a: first variable of each group;
 * later_*: the variables of each front's positions no..nf-1; tmp: at least max(nf - no). */
void cr_solve(int ng, const int *a, const int *no, const int *nf, const long *off,
              const double *work, const long *later_ptr, const long *later_idx, double *z,
              double *tmp) {
    char L = 'L', N = 'N', T = 'T';
    double one = 1.0, zero = 0.0, minus_one = -1.0;
    int inc = 1;
    for (int g = 0; g < ng; ++g) {
        int n = nf[g], o = no[g], r = nf[g] - no[g];
        double *f = (double *)work + off[g], *zo = z + a[g];
        const long *later = later_idx + later_ptr[g];
        trsv_(&L, &N, &N, &o, f, &n, zo, &inc);
        if (r > 0) {
            gemv_(&N, &r, &o, &one, f + o, &n, zo, &inc, &zero, tmp, &inc);
            for (int i = 0; i < r; ++i) z[later[i]] -= tmp[i];
        }
    }
    for (int g = ng - 1; g >= 0; --g) {
        int n = nf[g], o = no[g], r = nf[g] - no[g];
        double *f = (double *)work + off[g], *zo = z + a[g];
        const long *later = later_idx + later_ptr[g];
        if (r > 0) {
            for (int i = 0; i < r; ++i) tmp[i] = z[later[i]];
            gemv_(&T, &r, &o, &minus_one, f + o, &n, tmp, &inc, &one, zo, &inc);
        }
        trsv_(&L, &T, &N, &o, f, &n, zo, &inc);
    }
}

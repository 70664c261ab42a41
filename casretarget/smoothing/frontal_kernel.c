/* Frontal Cholesky of the condensed Newton matrix: the numeric loop of
 * casretarget.smoothing.frontal.FrontalCholesky in C (compiled on first use with the
 * machine's C compiler, kept in the cache directory; see frontal.py).
 *
 * BLAS / LAPACK are not linked: their addresses come from scipy's cython_blas /
 * cython_lapack capsules (cr_set_blas), the same OpenBLAS scipy.linalg calls.
 *
 * Storage: one array `work`; front g is column-major nf[g] x nf[g] at work + off[g]. After
 * cr_factor, its leading no[g] x no[g] lower triangle is L11, the block below it L21, and
 * the trailing block (lower triangle) the Schur complement carried to its parent front.
 *
 * Two arms (FrontalCholesky's `arms` = (ga, gb)): groups [0, ga) and [ga, gb) are two chains
 * that share no entry; both carry into the root chain [gb, ng). They run on two threads (a
 * POSIX thread for the second arm) when `threads` is 2; ga = gb = 0 is one chain.
 */
#include <pthread.h>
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

typedef struct {
    const int *no, *nf;
    const long *off;
    double *work;
    const long *fill_ptr, *fill_dst, *fill_src;
    const double *data;
    const long *carry_ptr, *carry_src, *carry_dst;
    double delta;
} factor_t;

/* Groups g0 <= g < g1; returns 0, or g + 1 for the first front whose pivot block is not
 * positive definite. fill_*: entries of `data` scattered into each front (flat destination,
 * source slot); carry_*: lower-triangle entries of the children's trailing blocks added into
 * each front (flat source in `work`, flat destination in the front). */
static int factor_range(const factor_t *p, int g0, int g1) {
    char L = 'L', R = 'R', T = 'T', N = 'N';
    double one = 1.0, minus_one = -1.0;
    for (int g = g0; g < g1; ++g) {
        int n = p->nf[g], o = p->no[g], r = p->nf[g] - p->no[g], info = 0;
        double *f = p->work + p->off[g];
        for (int j = 0; j < n; ++j) /* the lower triangle only: nothing reads the upper */
            memset(f + (long)j * n + j, 0, sizeof(double) * (size_t)(n - j));
        for (long e = p->fill_ptr[g]; e < p->fill_ptr[g + 1]; ++e)
            f[p->fill_dst[e]] = p->data[p->fill_src[e]];
        for (long e = p->carry_ptr[g]; e < p->carry_ptr[g + 1]; ++e)
            f[p->carry_dst[e]] += p->work[p->carry_src[e]];
        if (p->delta != 0.0)
            for (int i = 0; i < o; ++i) f[(long)i * n + i] += p->delta;
        potrf_(&L, &o, f, &n, &info);
        if (info != 0) return g + 1;
        if (r > 0) { /* L21 = A21 L11^-T; trailing -= L21 L21^T (lower) */
            trsm_(&R, &L, &T, &N, &r, &o, &one, f, &n, f + o, &n);
            syrk_(&L, &N, &r, &o, &minus_one, f + o, &n, &one, f + o + (long)o * n, &n);
        }
    }
    return 0;
}

typedef struct {
    const factor_t *p;
    int g0, g1, status;
} factor_job;

static void *factor_job_run(void *arg) {
    factor_job *j = (factor_job *)arg;
    j->status = factor_range(j->p, j->g0, j->g1);
    return NULL;
}

int cr_factor(int ng, const int *no, const int *nf, const long *off, double *work,
              const long *fill_ptr, const long *fill_dst, const long *fill_src,
              const double *data, const long *carry_ptr, const long *carry_src,
              const long *carry_dst, double delta, int ga, int gb, int threads) {
    factor_t p = {no, nf, off, work, fill_ptr, fill_dst, fill_src, data,
                  carry_ptr, carry_src, carry_dst, delta};
    factor_job b = {&p, ga, gb, 0};
    pthread_t th;
    int spawned = threads > 1 && gb > ga && pthread_create(&th, NULL, factor_job_run, &b) == 0;
    int sa = factor_range(&p, 0, ga);
    if (spawned)
        pthread_join(th, NULL);
    else
        b.status = sa ? 0 : factor_range(&p, ga, gb);
    if (sa) return sa;
    if (b.status) return b.status;
    return factor_range(&p, gb, ng);
}

typedef struct {
    const int *a, *no, *nf;
    const long *off;
    const double *work;
    const long *later_ptr, *later_idx;
    double *z;
} solve_t;

/* Forward substitution over groups g0 <= g < g1. With `acc`, updates of variables >= s0
 * (the root's) are summed into acc[i - s0] instead of z (the other arm writes them). */
static void forward_range(const solve_t *p, int g0, int g1, double *tmp, long s0, double *acc) {
    char L = 'L', N = 'N';
    double one = 1.0, zero = 0.0;
    int inc = 1;
    for (int g = g0; g < g1; ++g) {
        int n = p->nf[g], o = p->no[g], r = p->nf[g] - p->no[g];
        double *f = (double *)p->work + p->off[g], *zo = p->z + p->a[g];
        const long *later = p->later_idx + p->later_ptr[g];
        trsv_(&L, &N, &N, &o, f, &n, zo, &inc);
        if (r > 0) {
            gemv_(&N, &r, &o, &one, f + o, &n, zo, &inc, &zero, tmp, &inc);
            for (int i = 0; i < r; ++i) {
                long v = later[i];
                if (acc && v >= s0)
                    acc[v - s0] += tmp[i];
                else
                    p->z[v] -= tmp[i];
            }
        }
    }
}

/* Backward substitution over groups g1 > g >= g0 (reads the later variables, writes the
 * group's own: the two arms touch disjoint entries). */
static void backward_range(const solve_t *p, int g0, int g1, double *tmp) {
    char L = 'L', N = 'N', T = 'T';
    double one = 1.0, minus_one = -1.0;
    int inc = 1;
    for (int g = g1 - 1; g >= g0; --g) {
        int n = p->nf[g], o = p->no[g], r = p->nf[g] - p->no[g];
        double *f = (double *)p->work + p->off[g], *zo = p->z + p->a[g];
        const long *later = p->later_idx + p->later_ptr[g];
        if (r > 0) {
            for (int i = 0; i < r; ++i) tmp[i] = p->z[later[i]];
            gemv_(&T, &r, &o, &minus_one, f + o, &n, tmp, &inc, &one, zo, &inc);
        }
        trsv_(&L, &T, &N, &o, f, &n, zo, &inc);
    }
}

typedef struct {
    const solve_t *p;
    int g0, g1, forward;
    double *tmp, *acc;
    long s0;
} solve_job;

static void *solve_job_run(void *arg) {
    solve_job *j = (solve_job *)arg;
    if (j->forward)
        forward_range(j->p, j->g0, j->g1, j->tmp, j->s0, j->acc);
    else
        backward_range(j->p, j->g0, j->g1, j->tmp);
    return NULL;
}

/* Both arms at once: arm B on a POSIX thread (falls back to one thread). */
static void arms(const solve_t *p, int ga, int gb, int forward, double *tmp, double *tmp2,
                 double *acc, long s0, int threads) {
    solve_job b = {p, ga, gb, forward, tmp2, acc, s0};
    pthread_t th;
    int spawned = threads > 1 && pthread_create(&th, NULL, solve_job_run, &b) == 0;
    if (forward)
        forward_range(p, 0, ga, tmp, 0, NULL);
    else
        backward_range(p, 0, ga, tmp);
    if (spawned)
        pthread_join(th, NULL);
    else
        solve_job_run(&b);
}

/* Solve L L^T x = z in place (z in the elimination order). a: first variable of each group;
 * later_*: the variables of each front's positions no..nf-1; tmp, tmp2: at least
 * max(nf - no) each; acc: at least n - a[gb] (zeroed here). */
void cr_solve(int ng, const int *a, const int *no, const int *nf, const long *off,
              const double *work, const long *later_ptr, const long *later_idx, double *z,
              double *tmp, double *tmp2, double *acc, long n, int ga, int gb, int threads) {
    solve_t p = {a, no, nf, off, work, later_ptr, later_idx, z};
    if (gb <= ga) {
        forward_range(&p, 0, ng, tmp, 0, NULL);
        backward_range(&p, 0, ng, tmp);
        return;
    }
    long s0 = a[gb];
    memset(acc, 0, sizeof(double) * (size_t)(n - s0));
    arms(&p, ga, gb, 1, tmp, tmp2, acc, s0, threads);
    for (long i = 0; i < n - s0; ++i) z[s0 + i] -= acc[i];
    forward_range(&p, gb, ng, tmp, 0, NULL);
    backward_range(&p, gb, ng, tmp);
    arms(&p, ga, gb, 0, tmp, tmp2, acc, s0, threads);
}

/* A CasADi-generated per-sample function evaluated over n samples: what
 * ``fn.map(n)`` does, without CasADi's Map (see casretarget/smoothing/derivatives.py,
 * CompiledMap). The samples' inputs and outputs are contiguous blocks of one buffer each
 * (column-major nonzeros of the horizontally concatenated samples, as a map lays them out).
 * With two threads the second half of the samples runs on a POSIX thread of its own, with
 * its own work arrays (the generated code keeps no state: mem 0).
 */
#include <pthread.h>
#include <stdlib.h>

typedef long long casadi_int;
typedef int (*casadi_fn)(const double **arg, double **res, casadi_int *iw, double *w, int mem);

typedef struct {
    casadi_fn f;
    int n_in, n_out, start, stop, status;
    const double **ins;
    const long *in_nnz;
    double **outs;
    const long *out_nnz;
    long sz_arg, sz_res;
    casadi_int *iw;
    double *w;
} cr_job;

static void *cr_run(void *p) {
    cr_job *j = (cr_job *)p;
    const double **arg = calloc((size_t)j->sz_arg, sizeof(double *));
    double **res = calloc((size_t)j->sz_res, sizeof(double *));
    j->status = (arg == NULL || res == NULL);
    for (int k = j->start; k < j->stop && !j->status; ++k) {
        for (int i = 0; i < j->n_in; ++i) arg[i] = j->ins[i] + (long)k * j->in_nnz[i];
        for (int o = 0; o < j->n_out; ++o) res[o] = j->outs[o] + (long)k * j->out_nnz[o];
        j->status = j->f(arg, res, j->iw, j->w, 0);
    }
    free(arg);
    free(res);
    return NULL;
}

/* Returns 0, or nonzero when an evaluation failed (or a thread could not start). iw2 / w2:
 * the second thread's work arrays (unused with one thread). */
int cr_map(void *f, int n, int n_in, const double **ins, const long *in_nnz, int n_out,
           double **outs, const long *out_nnz, long sz_arg, long sz_res, casadi_int *iw1,
           double *w1, casadi_int *iw2, double *w2, int threads) {
    int half = threads > 1 ? n / 2 : n;
    cr_job a = {(casadi_fn)f, n_in, n_out, 0, half, 0, ins, in_nnz, outs, out_nnz,
                sz_arg, sz_res, iw1, w1};
    cr_job b = a;
    b.start = half;
    b.stop = n;
    b.iw = iw2;
    b.w = w2;
    pthread_t th;
    int spawned = half < n && pthread_create(&th, NULL, cr_run, &b) == 0;
    cr_run(&a);
    if (spawned) {
        pthread_join(th, NULL);
    } else if (half < n) {
        cr_run(&b);
    }
    return a.status || b.status;
}

/* The rigid simulator's quiet chunks in C (hinfwalk.sim.simulator, Simulator._advance of a single run).

   Simulator._advance calls the compiled chunk (options.chunk samples, CasADi's generated C) once per chunk
   and accepts all its samples when none needs attention (the chunk's attention output is 0 for every
   sample and no time limit is near: Simulator._quiet). hw_chunks does those calls one after the other
   with no Python between them, each chunk starting from the last packed state of the one before, until
   a chunk needs attention (Python handles that one) or max_chunks are done. The chunk is the same
   compiled function called with the same inputs, so the numbers are bitwise those of the Python loop. */

#include "_hw_call.h"

typedef struct {
    HwCall chunk; /* (acc0, noise, flag, alpha, h, p) -> (acc (n_acc, N), out (n_out, N)) */
    int n_acc, n_out, N, attention, n_noise;
    double h, t_max, t_step_start, max_step_time, flag;
    const double *acc0, *alpha, *p, *noise; /* noise: per chunk (N, n_noise) sample-major */
    double *acc, *out;                      /* per chunk (N, n_acc) and (N, n_out), sample-major */
    int chunks;                             /* out: the chunks computed (the last one may need attention) */
} HwChunks;

enum { HW_QUIET = 0, HW_ATTENTION = 1 };

int hw_chunks(HwChunks* C, int max_chunks) {
    long N = C->N, na = C->n_acc, no = C->n_out;
    double zero = 0.0, eps = 1e-9;
    const double** arg = C->chunk.arg;
    double** res = C->chunk.res;
    C->chunks = 0;
    for (long c = 0; c < max_chunks; c++) {
        const double* a0 = c == 0 ? C->acc0 : C->acc + (c * N - 1) * na;
        double* acc = C->acc + c * N * na;
        double* out = C->out + c * N * no;
        arg[0] = a0;
        arg[1] = C->noise + c * N * C->n_noise;
        arg[2] = c == 0 ? &C->flag : &zero; /* the impact flag holds for a chunk's first sample only */
        arg[3] = C->alpha;
        arg[4] = &C->h;
        arg[5] = C->p;
        res[0] = acc;
        res[1] = out;
        C->chunk.fn(arg, res, C->chunk.iw, C->chunk.w, C->chunk.mem);
        C->chunks = (int)c + 1;
        /* Simulator._quiet: no sample flagged, and the last sample's start is clear of the time limits */
        for (long j = 0; j < N; j++)
            if (out[j * no + C->attention] != 0.0) return HW_ATTENTION;
        double t_last = N > 1 ? acc[(N - 2) * na] : a0[0];
        if (t_last + C->h > C->t_max + 1e-12 - eps || t_last + C->h - C->t_step_start > C->max_step_time - eps)
            return HW_ATTENTION;
    }
    return HW_QUIET;
}

/* sizeof(HwChunks) and the offsets of a few fields, to check the Python side's mirror */
#include <stddef.h>
int hw_chunks_layout(long* out) {
    long v[] = {sizeof(HwChunks), offsetof(HwChunks, n_acc), offsetof(HwChunks, h), offsetof(HwChunks, acc0),
                offsetof(HwChunks, acc), offsetof(HwChunks, chunks)};
    int count = (int)(sizeof(v) / sizeof(v[0]));
    for (int i = 0; i < count; i++) out[i] = v[i];
    return count;
}

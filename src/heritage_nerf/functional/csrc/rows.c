/* Row gather / scatter-add for large parameter tables (feature table, vertex offsets).
 *
 * torch's CPU backward of `table[idx]` accumulates with a generic, slow index_put; these loops
 * add the few hundred thousand touched rows straight into a persistent gradient buffer and mark
 * which rows were touched, so the optimiser can update only those rows (optim/row_sparse.py).
 */
#include <stdint.h>
#include <string.h>

void hnerf_gather_rows(int64_t M, int C, const float *table, const int64_t *idx, float *out) {
#pragma omp parallel for schedule(static)
  for (int64_t m = 0; m < M; ++m) memcpy(out + m * C, table + idx[m] * C, sizeof(float) * C);
}

/* grad[idx[m]] += g[m]; touched[idx[m]] = 1. Serial: rows repeat, and it is memory bound. */
void hnerf_scatter_add_rows(int64_t M, int C, const float *g, const int64_t *idx, float *grad,
                            uint8_t *touched) {
  for (int64_t m = 0; m < M; ++m) {
    float *dst = grad + idx[m] * C;
    const float *src = g + m * C;
    for (int c = 0; c < C; ++c) dst[c] += src[c];
    touched[idx[m]] = 1;
  }
}

/* Row gather / scatter-add for large parameter tables (feature table, vertex offsets).
 *
 * torch's CPU backward of `table[idx]` accumulates with a generic, slow index_put; these loops
 * add the few hundred thousand touched rows straight into a persistent gradient buffer and mark
 * which rows were touched, so the optimiser can update only those rows (optim/row_sparse.py).
 */
#include <stdint.h>
#include <math.h>
#include <string.h>

/* Returns the number of indices outside [0, T) (their rows are left unwritten, nothing read). */
int64_t hnerf_gather_rows(int64_t M, int C, const float *table, int64_t T, const int64_t *idx, float *out) {
  int64_t bad = 0;
#pragma omp parallel for schedule(static) reduction(+ : bad)
  for (int64_t m = 0; m < M; ++m) {
    if (idx[m] < 0 || idx[m] >= T) { ++bad; continue; }
    memcpy(out + m * C, table + idx[m] * C, sizeof(float) * C);
  }
  return bad;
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

/* Lazy Adam on the touched rows of a [T, C] table, then clear their gradient and mark.
 * Same update as training/optim.py's torch path: m = b1 m + (1-b1) g; v = b2 v + (1-b2) g^2;
 * p -= lr * (m / bc1) / (sqrt(v / bc2) + eps). Returns the number of rows updated. */
int64_t hnerf_row_adam(int64_t T, int C, float *param, float *grad, float *m, float *v,
                       uint8_t *touched, float lr, float b1, float b2, float bc1, float bc2,
                       float eps, int update) {
  int64_t n = 0;
#pragma omp parallel for schedule(static) reduction(+ : n)
  for (int64_t r = 0; r < T; ++r) {
    if (!touched[r]) continue;
    touched[r] = 0;
    ++n;
    float *p = param + r * C, *g = grad + r * C, *mr = m + r * C, *vr = v + r * C;
    for (int c = 0; c < C; ++c) {
      if (update) {
        float gc = g[c];
        mr[c] = b1 * mr[c] + (1.0f - b1) * gc;
        vr[c] = b2 * vr[c] + (1.0f - b2) * gc * gc;
        p[c] -= lr * (mr[c] / bc1) / (sqrtf(vr[c] / bc2) + eps);
      }
      g[c] = 0.0f;
    }
  }
  return n;
}

/* Packs the first count[s] entries of each row s of [S, K] int32 trace outputs into flat int64
 * arrays (row-major), with each entry's row and position; start[s] = sum of count[< s]. */
void hnerf_pack_hits(int64_t S, int64_t K, const int32_t *count, const int64_t *start, const int32_t *qt,
                     const int32_t *cell, int64_t *out_qt, int64_t *out_cell, int64_t *out_seg,
                     int64_t *out_pos) {
#pragma omp parallel for schedule(static)
  for (int64_t s = 0; s < S; ++s) {
    int64_t o = start[s];
    for (int64_t k = 0; k < count[s]; ++k) {
      out_qt[o + k] = qt[s * K + k];
      out_cell[o + k] = cell[s * K + k];
      out_seg[o + k] = s;
      out_pos[o + k] = k;
    }
  }
}

/* Exclusive transmittance along rays of packed hits (functional/composite.transmittance_packed):
 * ray r's hits are a[start[r]] .. a[start[r] + count[r] - 1], in depth order.
 * T[i] = prod_{j < i, same ray} (1 - a[j]); Tf[r] = the product over all of ray r's hits. */
void hnerf_transmit_fwd(int64_t R, const int64_t *start, const int64_t *count, const float *a, float *T,
                        float *Tf) {
#pragma omp parallel for schedule(static)
  for (int64_t r = 0; r < R; ++r) {
    float p = 1.0f;
    for (int64_t i = start[r], e = start[r] + count[r]; i < e; ++i) {
      T[i] = p;
      p *= 1.0f - a[i];
    }
    Tf[r] = p;
  }
}

/* Backward: ga[j] = -T[j] S[j] with S[j] = sum_{i > j} gT[i] prod_{j < k < i} (1 - a[k])
 * + gTf[r] prod_{k > j} (1 - a[k]), by the recursion S[last] = gTf, S[j] = gT[j+1] + (1 - a[j+1]) S[j+1]:
 * no division, so opacities of exactly 1 (binary hits) are handled exactly. */
void hnerf_transmit_bwd(int64_t R, const int64_t *start, const int64_t *count, const float *a, const float *T,
                        const float *gT, const float *gTf, float *ga) {
#pragma omp parallel for schedule(static)
  for (int64_t r = 0; r < R; ++r) {
    int64_t s0 = start[r], n = count[r];
    if (n == 0) continue;
    float S = gTf ? gTf[r] : 0.0f;
    for (int64_t j = s0 + n - 1; j >= s0; --j) {
      ga[j] = -T[j] * S;
      S = (gT ? gT[j] : 0.0f) + (1.0f - a[j]) * S;
    }
  }
}

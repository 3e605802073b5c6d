/* Fused trilinear interpolation of hash-table corner features (forward and backward).
 *
 * Same maths as functional/hashgrid.py: corner k of cell c is c + (k>>2&1, k>>1&1, k&1); its
 * slot is direct (x + M(y + M z), M = res + 1) when `hashed` is 0, else the uint32 XOR hash of
 * Instant-NGP mod T. out[m] = sum_k w_k(frac[m]) table[slot_k].
 */
#include <math.h>
#include <stdint.h>

#include "field.h"

#define slot hnerf_slot

static inline void corners(const int64_t *c, const float *f, int64_t Mv, int64_t T, int hashed,
                           int64_t *s, float *w) {
  for (int k = 0; k < 8; ++k) {
    int bx = (k >> 2) & 1, by = (k >> 1) & 1, bz = k & 1;
    s[k] = slot(c[0] + bx, c[1] + by, c[2] + bz, Mv, T, hashed);
    w[k] = (bx ? f[0] : 1 - f[0]) * (by ? f[1] : 1 - f[1]) * (bz ? f[2] : 1 - f[2]);
  }
}

/* Returns the number of points whose cell lies outside the grid (their rows are NaN, nothing is
 * read for them: their corners' slots would be beyond the table). */
int64_t hnerf_trilerp_fwd(int64_t M, int F, const float *table, int64_t T, int res, int hashed,
                          const int64_t *cell, const float *frac, float *out) {
  int64_t Mv = res + 1, bad = 0;
#pragma omp parallel for schedule(static) reduction(+ : bad)
  for (int64_t m = 0; m < M; ++m) {
    const int64_t *c = cell + 3 * m;
    if (c[0] < 0 || c[1] < 0 || c[2] < 0 || c[0] >= res || c[1] >= res || c[2] >= res) {
      for (int j = 0; j < F; ++j) out[m * F + j] = NAN;
      ++bad;
      continue;
    }
    int64_t s[8];
    float w[8];
    corners(cell + 3 * m, frac + 3 * m, Mv, T, hashed, s, w);
    float *o = out + m * F;
    for (int j = 0; j < F; ++j) o[j] = 0.0f;
    for (int k = 0; k < 8; ++k) {
      const float *row = table + s[k] * F;
      for (int j = 0; j < F; ++j) o[j] += w[k] * row[j];
    }
  }
  return bad;
}

/* gtable[slot] += w * gout (if gtable), touched[slot] = 1; gfrac[m] = d<out, gout>/d frac (if gfrac). */
void hnerf_trilerp_bwd(int64_t M, int F, const float *table, int64_t T, int res, int hashed,
                       const int64_t *cell, const float *frac, const float *gout, float *gtable,
                       uint8_t *touched, float *gfrac) {
  int64_t Mv = res + 1;
  if (gfrac) {
#pragma omp parallel for schedule(static)
    for (int64_t m = 0; m < M; ++m) {
      int64_t s[8];
      float w[8], dot[8];
      const float *f = frac + 3 * m;
      corners(cell + 3 * m, f, Mv, T, hashed, s, w);
      const float *g = gout + m * F;
      for (int k = 0; k < 8; ++k) {
        const float *row = table + s[k] * F;
        float acc = 0.0f;
        for (int j = 0; j < F; ++j) acc += row[j] * g[j];
        dot[k] = acc;
      }
      float gx = 0, gy = 0, gz = 0;
      for (int k = 0; k < 8; ++k) {
        int bx = (k >> 2) & 1, by = (k >> 1) & 1, bz = k & 1;
        float wx = bx ? f[0] : 1 - f[0], wy = by ? f[1] : 1 - f[1], wz = bz ? f[2] : 1 - f[2];
        float sx = bx ? 1.0f : -1.0f, sy = by ? 1.0f : -1.0f, sz = bz ? 1.0f : -1.0f;
        gx += dot[k] * sx * wy * wz;
        gy += dot[k] * wx * sy * wz;
        gz += dot[k] * wx * wy * sz;
      }
      gfrac[3 * m] = gx;
      gfrac[3 * m + 1] = gy;
      gfrac[3 * m + 2] = gz;
    }
  }
  if (gtable) {
    for (int64_t m = 0; m < M; ++m) { /* serial: corners of different hits share rows */
      int64_t s[8];
      float w[8];
      corners(cell + 3 * m, frac + 3 * m, Mv, T, hashed, s, w);
      const float *g = gout + m * F;
      for (int k = 0; k < 8; ++k) {
        float *dst = gtable + s[k] * F;
        for (int j = 0; j < F; ++j) dst[j] += w[k] * g[j];
        touched[s[k]] = 1;
      }
    }
  }
}

/* Multi-resolution hash encoding of points (forward and table backward), as
 * functional/multires.py describes: level l has res[l] cells per axis over the unit cube, its
 * rows start at off[l] and number size[l]; corner v (ints in [0, res]) goes to the direct slot
 * v_x + (res+1)(v_y + (res+1) v_z) when (res+1)^3 <= size, else to Instant-NGP's uint32 XOR
 * hash mod size. out[m, l F + j] = sum_k w_k table[off[l] + slot_k, j].
 */
#include <math.h>
#include <stdint.h>

static inline int64_t mr_slot(int64_t x, int64_t y, int64_t z, int64_t Mv, int64_t size, int direct) {
  if (direct) return x + Mv * (y + Mv * z);
  uint32_t h = (uint32_t)x * 1u ^ (uint32_t)y * 2654435761u ^ (uint32_t)z * 805459861u;
  return (int64_t)(h % (uint32_t)size);
}

/* Corner rows (absolute table rows) and trilinear weights of point p at one level. */
static inline void mr_corners(const float *p, int res, int64_t off, int64_t size, int direct,
                              int64_t *rows, float *w) {
  int64_t c[3];
  float f[3];
  for (int a = 0; a < 3; ++a) {
    float u = p[a];
    u = u < 0.0f ? 0.0f : (u > 1.0f ? 1.0f : u);
    float x = u * (float)res;
    int64_t i = (int64_t)floorf(x);
    if (i > res - 1) i = res - 1;
    if (i < 0) i = 0;
    c[a] = i;
    f[a] = x - (float)i;
  }
  int64_t Mv = (int64_t)res + 1;
  for (int k = 0; k < 8; ++k) {
    int bx = (k >> 2) & 1, by = (k >> 1) & 1, bz = k & 1;
    rows[k] = off + mr_slot(c[0] + bx, c[1] + by, c[2] + bz, Mv, size, direct);
    w[k] = (bx ? f[0] : 1 - f[0]) * (by ? f[1] : 1 - f[1]) * (bz ? f[2] : 1 - f[2]);
  }
}

void hnerf_multires_fwd(int64_t M, int L, int F, const float *table, const int32_t *res,
                        const int64_t *off, const int64_t *size, const int32_t *direct,
                        const float *pts, float *out) {
#pragma omp parallel for schedule(static)
  for (int64_t m = 0; m < M; ++m) {
    const float *p = pts + 3 * m;
    float *o = out + m * (int64_t)L * F;
    for (int l = 0; l < L; ++l) {
      int64_t rows[8];
      float w[8];
      mr_corners(p, res[l], off[l], size[l], direct[l], rows, w);
      float *ol = o + (int64_t)l * F;
      for (int j = 0; j < F; ++j) ol[j] = 0.0f;
      for (int k = 0; k < 8; ++k) {
        const float *row = table + rows[k] * F;
        for (int j = 0; j < F; ++j) ol[j] += w[k] * row[j];
      }
    }
  }
}

/* gtable[rows] += w * gout, touched[rows] = 1. Levels own disjoint row ranges, so they run in
 * parallel with no two threads writing one row; within a level the points go in order (the
 * sums are then the same on every run). */
void hnerf_multires_bwd(int64_t M, int L, int F, const int32_t *res, const int64_t *off,
                        const int64_t *size, const int32_t *direct, const float *pts,
                        const float *gout, float *gtable, uint8_t *touched) {
#pragma omp parallel for schedule(dynamic, 1)
  for (int l = 0; l < L; ++l) {
    for (int64_t m = 0; m < M; ++m) {
      int64_t rows[8];
      float w[8];
      mr_corners(pts + 3 * m, res[l], off[l], size[l], direct[l], rows, w);
      const float *g = gout + (m * L + l) * F;
      for (int k = 0; k < 8; ++k) {
        float *dst = gtable + rows[k] * F;
        for (int j = 0; j < F; ++j) dst[j] += w[k] * g[j];
        touched[rows[k]] = 1;
      }
    }
  }
}

/* The points' gradient: gpts[m, a] = sum_l sum_j gout[m, l, j] d out[m, l, j] / d p_a, with
 * d w_k / d p_a = res * (+-1) * (the other two axes' factors of w_k); zero where the point is
 * clamped (outside [0, 1] on that axis). Parallel over points. */
void hnerf_multires_bwd_points(int64_t M, int L, int F, const float *table, const int32_t *res,
                               const int64_t *off, const int64_t *size, const int32_t *direct,
                               const float *pts, const float *gout, float *gpts) {
#pragma omp parallel for schedule(static)
  for (int64_t m = 0; m < M; ++m) {
    const float *p = pts + 3 * m;
    float acc[3] = {0.0f, 0.0f, 0.0f};
    for (int l = 0; l < L; ++l) {
      int64_t rows[8];
      float w[8];
      mr_corners(p, res[l], off[l], size[l], direct[l], rows, w);
      float f[3];
      for (int a = 0; a < 3; ++a) {
        float u = p[a] < 0.0f ? 0.0f : (p[a] > 1.0f ? 1.0f : p[a]);
        float x = u * (float)res[l];
        int64_t i = (int64_t)floorf(x);
        if (i > res[l] - 1) i = res[l] - 1;
        if (i < 0) i = 0;
        f[a] = x - (float)i;
      }
      const float *g = gout + (m * L + l) * F;
      for (int k = 0; k < 8; ++k) {
        int b[3] = {(k >> 2) & 1, (k >> 1) & 1, k & 1};
        float gv = 0.0f; /* <gout, table row k> */
        const float *row = table + rows[k] * F;
        for (int j = 0; j < F; ++j) gv += g[j] * row[j];
        for (int a = 0; a < 3; ++a) {
          float dw = b[a] ? 1.0f : -1.0f;
          for (int c = 0; c < 3; ++c)
            if (c != a) dw *= b[c] ? f[c] : 1.0f - f[c];
          acc[a] += gv * dw * (float)res[l];
        }
      }
    }
    for (int a = 0; a < 3; ++a) gpts[3 * m + a] = (p[a] > 0.0f && p[a] < 1.0f) ? acc[a] : 0.0f;
  }
}

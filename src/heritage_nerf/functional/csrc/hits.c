/* Fused per-hit geometry: the exact hit point of a found ray/triangle hit, and its gradient
 * with respect to the vertex offsets (forward and backward of functional/quads.hit_geometry).
 *
 * Forward, per hit m (ray r, triangle code qt = 2*quad + tri, cell c holding the hit):
 *   vertices p_j = centre(cell_j) + clamp(offset_j) of the triangle's three corners,
 *   (t, b1, b2) = Moller-Trumbore(o_r, d_r, p0, p1, p2), x = o_r + t d_r,
 *   frac = clamp(x - c, 0, 1).
 * Backward: moving vertex j by delta moves the triangle's plane at the hit by lambda_j * delta
 * (lambda = (1-b1-b2, b1, b2)), so dt/dp_j = lambda_j n / (n . d) with n = e1 x e2. The total
 * gradient on t is g_t + sum_k g_frac_k d_k over the unclamped components; it goes to each
 * vertex's offset where the offset is not clamped.
 */
#include <math.h>
#include <stdint.h>

static inline int64_t flat3(int N, int i, int j, int k) { return ((int64_t)i * N + j) * N + k; }

/* Is quad id `quad` a quad of the grid: axis 0..2 and corner cell c with c_u, c_v <= N-2 (its
 * other corners c + e_u, c + e_v, c + e_u + e_v inside the grid)? Other ids would name vertices
 * beyond the offsets table. */
static inline int quad_ok(int N, int64_t quad) {
  int64_t n3 = (int64_t)N * N * N;
  if (quad < 0 || quad >= 3 * n3) return 0;
  int a = (int)(quad / n3);
  int64_t c = quad % n3;
  int ci[3] = {(int)(c / ((int64_t)N * N)), (int)((c / N) % N), (int)(c % N)};
  return ci[(a + 1) % 3] <= N - 2 && ci[(a + 2) % 3] <= N - 2;
}

/* flat cells of the quad's corners V00, V10, V11, V01 (same as quads.quad_corner_cells) */
static inline void quad_cells(int N, int64_t quad, int64_t *out) {
  int64_t n3 = (int64_t)N * N * N;
  int a = (int)(quad / n3);
  int64_t c = quad % n3;
  int ci[3] = {(int)(c / ((int64_t)N * N)), (int)((c / N) % N), (int)(c % N)};
  int u = (a + 1) % 3, v = (a + 2) % 3;
  int c10[3] = {ci[0], ci[1], ci[2]}, c11[3], c01[3] = {ci[0], ci[1], ci[2]};
  c10[u] += 1;
  c01[v] += 1;
  c11[0] = c10[0]; c11[1] = c10[1]; c11[2] = c10[2];
  c11[v] += 1;
  out[0] = flat3(N, ci[0], ci[1], ci[2]);
  out[1] = flat3(N, c10[0], c10[1], c10[2]);
  out[2] = flat3(N, c11[0], c11[1], c11[2]);
  out[3] = flat3(N, c01[0], c01[1], c01[2]);
}

/* Corner cells of quads (tri < 0: [M, 4] V00, V10, V11, V01 of quad ids) or of triangles
 * (tri >= 0: [M, 3] of hit codes 2 * quad + tri, T0 = V00 V10 V11, T1 = V00 V11 V01).
 * Returns the number of invalid ids (their rows are left -1). */
int64_t hnerf_corner_cells(int64_t M, int N, const int64_t *ids, int triangles, int64_t *out) {
  int64_t bad = 0;
  int w = triangles ? 3 : 4;
#pragma omp parallel for schedule(static) reduction(+ : bad)
  for (int64_t m = 0; m < M; ++m) {
    int64_t quad = triangles ? ids[m] / 2 : ids[m], q[4];
    int64_t *o = out + w * m;
    if (ids[m] < 0 || !quad_ok(N, quad)) {
      for (int k = 0; k < w; ++k) o[k] = -1;
      ++bad;
      continue;
    }
    quad_cells(N, quad, q);
    if (!triangles) {
      for (int k = 0; k < 4; ++k) o[k] = q[k];
    } else if (ids[m] % 2) {
      o[0] = q[0]; o[1] = q[2]; o[2] = q[3];
    } else {
      o[0] = q[0]; o[1] = q[1]; o[2] = q[2];
    }
  }
  return bad;
}

/* flat cells of the triangle's corners (same as quads.triangle_corner_cells) */
static inline void tri_cells(int N, int64_t qt, int64_t *out) {
  int64_t n3 = (int64_t)N * N * N;
  int64_t quad = qt / 2;
  int tri = (int)(qt % 2);
  int a = (int)(quad / n3);
  int64_t c = quad % n3;
  int ci[3] = {(int)(c / ((int64_t)N * N)), (int)((c / N) % N), (int)(c % N)};
  int u = (a + 1) % 3, v = (a + 2) % 3;
  int c10[3] = {ci[0], ci[1], ci[2]}, c11[3], c01[3] = {ci[0], ci[1], ci[2]};
  c10[u] += 1;
  c01[v] += 1;
  c11[0] = c10[0]; c11[1] = c10[1]; c11[2] = c10[2];
  c11[v] += 1;
  int64_t f00 = flat3(N, ci[0], ci[1], ci[2]), f10 = flat3(N, c10[0], c10[1], c10[2]);
  int64_t f11 = flat3(N, c11[0], c11[1], c11[2]), f01 = flat3(N, c01[0], c01[1], c01[2]);
  out[0] = f00;
  out[1] = tri ? f11 : f10;
  out[2] = tri ? f01 : f11;
}

static inline void vert(int N, const float *offsets, float lim, int64_t cell, float *p) {
  int ijk[3] = {(int)(cell / ((int64_t)N * N)), (int)((cell / N) % N), (int)(cell % N)};
  for (int k = 0; k < 3; ++k) {
    float o = offsets[3 * cell + k];
    o = o < -lim ? -lim : (o > lim ? lim : o);
    p[k] = (float)ijk[k] + 0.5f + o;
  }
}

static inline void cross(const float *a, const float *b, float *c) {
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}

static inline float dot(const float *a, const float *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* The hit triangle's corner cells vc and its (unnormalised) normal n = e1 x e2. */
static inline void tri_normal(int N, const float *offsets, float lim, int64_t qt, int64_t *vc, float *n) {
  tri_cells(N, qt, vc);
  float p[3][3];
  for (int j = 0; j < 3; ++j) vert(N, offsets, lim, vc[j], p[j]);
  float e1[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
  float e2[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
  cross(e1, e2, n);
}

/* Returns the number of invalid hit codes (quads outside the grid, cells out of range): their
 * outputs are NaN, and nothing is read for them. */
int64_t hnerf_hits_fwd(int64_t M, int N, const float *offsets, float lim, const int64_t *qt,
                       const int64_t *cell, const int64_t *ray, const float *og, const float *dg,
                       float *t_out, float *b_out /* M x 2 */, float *frac_out /* M x 3 */) {
  int64_t bad = 0, n3 = (int64_t)N * N * N;
#pragma omp parallel for schedule(static) reduction(+ : bad)
  for (int64_t m = 0; m < M; ++m) {
    if (qt[m] < 0 || !quad_ok(N, qt[m] / 2) || cell[m] < 0 || cell[m] >= n3) {
      t_out[m] = b_out[2 * m] = b_out[2 * m + 1] = NAN;
      frac_out[3 * m] = frac_out[3 * m + 1] = frac_out[3 * m + 2] = NAN;
      ++bad;
      continue;
    }
    int64_t vc[3];
    tri_cells(N, qt[m], vc);
    float p0[3], p1[3], p2[3];
    vert(N, offsets, lim, vc[0], p0);
    vert(N, offsets, lim, vc[1], p1);
    vert(N, offsets, lim, vc[2], p2);
    const float *o = og + 3 * ray[m], *d = dg + 3 * ray[m];
    float e1[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
    float e2[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
    float pv[3], q[3];
    cross(d, e2, pv);
    float det = dot(e1, pv);
    float inv = fabsf(det) > 1e-12f ? 1.0f / det : 0.0f;
    float s[3] = {o[0] - p0[0], o[1] - p0[1], o[2] - p0[2]};
    float b1 = dot(s, pv) * inv;
    cross(s, e1, q);
    float b2 = dot(d, q) * inv;
    float t = fabsf(det) > 1e-12f ? dot(e2, q) * inv : INFINITY;
    t_out[m] = t;
    b_out[2 * m] = b1;
    b_out[2 * m + 1] = b2;
    int64_t c = cell[m];
    int ijk[3] = {(int)(c / ((int64_t)N * N)), (int)((c / N) % N), (int)(c % N)};
    for (int k = 0; k < 3; ++k) {
      float f = o[k] + t * d[k] - (float)ijk[k];
      frac_out[3 * m + k] = f < 0.0f ? 0.0f : (f > 1.0f ? 1.0f : f);
    }
  }
  return bad;
}

/* grad[vertex cell] += dL/d offset; touched[vertex cell] = 1. Serial (vertices are shared). */
void hnerf_hits_bwd(int64_t M, int N, const float *offsets, float lim, const int64_t *qt,
                    const int64_t *cell, const int64_t *ray, const float *og, const float *dg,
                    const float *t_in, const float *b_in, const float *g_t, const float *g_frac,
                    float *grad, uint8_t *touched) {
  for (int64_t m = 0; m < M; ++m) {
    if (qt[m] < 0 || !quad_ok(N, qt[m] / 2)) continue; /* refused by the forward already */
    int64_t vc[3];
    float n[3];
    tri_normal(N, offsets, lim, qt[m], vc, n);
    const float *o = og + 3 * ray[m], *d = dg + 3 * ray[m];
    float nd = dot(n, d);
    if (!(fabsf(nd) > 1e-12f) || !isfinite(t_in[m])) continue;
    float gt = g_t ? g_t[m] : 0.0f;
    if (g_frac) {
      int64_t c = cell[m];
      int ijk[3] = {(int)(c / ((int64_t)N * N)), (int)((c / N) % N), (int)(c % N)};
      for (int k = 0; k < 3; ++k) {
        float f = o[k] + t_in[m] * d[k] - (float)ijk[k];
        if (f > 0.0f && f < 1.0f) gt += g_frac[3 * m + k] * d[k];
      }
    }
    if (gt == 0.0f) continue;
    float b1 = b_in[2 * m], b2 = b_in[2 * m + 1];
    float lam[3] = {1.0f - b1 - b2, b1, b2};
    for (int j = 0; j < 3; ++j) {
      float scale = gt * lam[j] / nd;
      const float *off = offsets + 3 * vc[j];
      float *g = grad + 3 * vc[j];
      for (int k = 0; k < 3; ++k)
        if (off[k] > -lim && off[k] < lim) g[k] += scale * n[k];
      touched[vc[j]] = 1;
    }
  }
}

/* The rays' side of the backward: g_o[m] = dL/d(ray origin) of hit m (the ray direction's is
 * t * g_o). With n = e1 x e2, t = n.(p0 - o) / (n.d): dt/do = -n / (n.d), dt/dd = t dt/do; and
 * frac_k = o_k + t d_k - c_k (unclamped components only). So dL/do = g_frac + gt n' with
 * gt = g_t + sum_k g_frac_k d_k and n' = -n / (n.d); dL/dd = t dL/do. Parallel over hits (each
 * writes its own row; the caller sums the rows of a ray). */
void hnerf_hits_bwd_rays(int64_t M, int N, const float *offsets, float lim, const int64_t *qt,
                         const int64_t *cell, const int64_t *ray, const float *og, const float *dg,
                         const float *t_in, const float *g_t, const float *g_frac, float *g_o) {
#pragma omp parallel for schedule(static)
  for (int64_t m = 0; m < M; ++m) {
    float *go = g_o + 3 * m;
    go[0] = go[1] = go[2] = 0.0f;
    if (qt[m] < 0 || !quad_ok(N, qt[m] / 2) || !isfinite(t_in[m])) continue;
    int64_t vc[3];
    float n[3];
    tri_normal(N, offsets, lim, qt[m], vc, n);
    const float *o = og + 3 * ray[m], *d = dg + 3 * ray[m];
    float nd = dot(n, d);
    if (!(fabsf(nd) > 1e-12f)) continue;
    float gt = g_t ? g_t[m] : 0.0f;
    if (g_frac) {
      int64_t c = cell[m];
      int ijk[3] = {(int)(c / ((int64_t)N * N)), (int)((c / N) % N), (int)(c % N)};
      for (int k = 0; k < 3; ++k) {
        float f = o[k] + t_in[m] * d[k] - (float)ijk[k];
        if (f > 0.0f && f < 1.0f) {
          gt += g_frac[3 * m + k] * d[k];
          go[k] += g_frac[3 * m + k];
        }
      }
    }
    for (int k = 0; k < 3; ++k) go[k] -= gt * n[k] / nd;
  }
}

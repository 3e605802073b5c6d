/* Ray / feature-mesh tracing on the CPU: the discrete search, without gradients.
 *
 * Grid of N^3 cells in "grid units" (cell (i,j,k) spans [i,i+1]x[j,j+1]x[k,k+1]); each cell owns
 * one vertex, its centre plus offsets[cell] clamped to (-lim, lim) so it stays inside the cell. A quad of axis a with
 * corner cell c joins the vertices of cells c, c+e_u, c+e_u+e_v, c+e_v ((u,v) = the other two axes,
 * in cyclic order), split into triangles T0 = (V00, V10, V11) and T1 = (V00, V11, V01).
 *
 * Because every vertex stays inside its cell, a quad lies inside the union of its four cells, so
 * a hit point inside cell C can only belong to the 12 quads whose four cells include C. We walk the
 * cells a ray crosses (Amanatides-Woo), skip unoccupied ones, test those 12 quads (24 triangles)
 * and keep a hit only if its t lies in the cell's half-open interval [t_enter, t_exit): every
 * intersection is then found exactly once, in depth order. Gradients come later, in torch, by
 * recomputing the found hits (functional/quads.py); this file only decides *which* hits exist.
 *
 * Output per ray r, in depth order, at most `cap` entries: qt = 2 * quad_id + triangle with
 * quad_id = a * N^3 + flat(c); the cell holding the hit; t. Returns the number of rays that had
 * more than `cap` hits (their farthest hits are dropped).
 */
#include <math.h>
#include <stdint.h>

#define EPS_DET 1e-12f

static inline int flat(int N, int i, int j, int k) { return (i * N + j) * N + k; }

static inline float clampf(float x, float lim) { return x < -lim ? -lim : (x > lim ? lim : x); }

/* Vertex of cell c: centre + clamped offset (the same formula as quads.vertex_positions). */
static inline void vertex(int N, const float *offsets, float lim, const int *c, float *p) {
  const float *o = offsets + 3 * (int64_t)flat(N, c[0], c[1], c[2]);
  for (int k = 0; k < 3; ++k) p[k] = ((float)c[k] + 0.5f) + clampf(o[k], lim);
}

/* Moller-Trumbore; writes t and returns 1 when the ray hits the triangle (closed barycentrics). */
static inline int tri_hit(const float *o, const float *d, const float *p0, const float *p1,
                          const float *p2, float *t_out) {
  float e1[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
  float e2[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
  float pv[3] = {d[1] * e2[2] - d[2] * e2[1], d[2] * e2[0] - d[0] * e2[2], d[0] * e2[1] - d[1] * e2[0]};
  float det = e1[0] * pv[0] + e1[1] * pv[1] + e1[2] * pv[2];
  if (fabsf(det) < EPS_DET) return 0;
  float inv = 1.0f / det;
  float s[3] = {o[0] - p0[0], o[1] - p0[1], o[2] - p0[2]};
  float b1 = (s[0] * pv[0] + s[1] * pv[1] + s[2] * pv[2]) * inv;
  if (b1 < 0.0f || b1 > 1.0f) return 0;
  float q[3] = {s[1] * e1[2] - s[2] * e1[1], s[2] * e1[0] - s[0] * e1[2], s[0] * e1[1] - s[1] * e1[0]};
  float b2 = (d[0] * q[0] + d[1] * q[1] + d[2] * q[2]) * inv;
  if (b2 < 0.0f || b1 + b2 > 1.0f) return 0;
  *t_out = (e2[0] * q[0] + e2[1] * q[1] + e2[2] * q[2]) * inv;
  return 1;
}

/* Hits of one ray inside one cell, appended in depth order. Returns the new count. */
static int cell_hits(int N, const float *offsets, float lim, const float *o, const float *d, const int *c,
                     int cell_flat, float t0, float t1, int count, int cap, int32_t *qt,
                     int32_t *cell_out, float *t_out, int *overflow) {
  int start = count;
  for (int a = 0; a < 3; ++a) {
    int u = (a + 1) % 3, v = (a + 2) % 3;
    for (int du = 0; du < 2; ++du) {
      for (int dv = 0; dv < 2; ++dv) {
        int q[3] = {c[0], c[1], c[2]};
        q[u] -= du;
        q[v] -= dv;
        if (q[u] < 0 || q[v] < 0 || q[u] > N - 2 || q[v] > N - 2) continue;
        int c10[3] = {q[0], q[1], q[2]}, c11[3], c01[3] = {q[0], q[1], q[2]};
        c10[u] += 1;
        c01[v] += 1;
        c11[0] = c10[0]; c11[1] = c10[1]; c11[2] = c10[2];
        c11[v] += 1;
        float p00[3], p10[3], p11[3], p01[3];
        vertex(N, offsets, lim, q, p00);
        vertex(N, offsets, lim, c10, p10);
        vertex(N, offsets, lim, c11, p11);
        vertex(N, offsets, lim, c01, p01);
        int32_t quad_id = a * N * N * N + flat(N, q[0], q[1], q[2]);
        for (int tri = 0; tri < 2; ++tri) {
          float t;
          int hit = tri == 0 ? tri_hit(o, d, p00, p10, p11, &t) : tri_hit(o, d, p00, p11, p01, &t);
          if (!hit || t < t0 || t >= t1) continue;
          /* insertion into this cell's sorted run; when full, the farthest hit of this cell
           * gives way to a nearer one (earlier cells' hits are all nearer) */
          int pos;
          if (count < cap) {
            pos = count++;
          } else {
            *overflow = 1;
            if (count - 1 < start || t >= t_out[count - 1]) continue;
            pos = count - 1;
          }
          while (pos > start && t_out[pos - 1] > t) {
            t_out[pos] = t_out[pos - 1];
            qt[pos] = qt[pos - 1];
            cell_out[pos] = cell_out[pos - 1];
            --pos;
          }
          t_out[pos] = t;
          qt[pos] = 2 * quad_id + tri;
          cell_out[pos] = cell_flat;
        }
      }
    }
  }
  return count;
}

int hnerf_trace(int R, const float *orig, const float *dir, const float *tnear, const float *tfar,
                int N, const float *offsets, float lim, const uint8_t *occ, int cap, int32_t *out_qt,
                int32_t *out_cell, float *out_t, int32_t *out_count) {
  int overflowed = 0;
#pragma omp parallel for schedule(dynamic, 64) reduction(+ : overflowed)
  for (int r = 0; r < R; ++r) {
    const float *o = orig + 3 * (int64_t)r;
    const float *d = dir + 3 * (int64_t)r;
    int32_t *qt = out_qt + (int64_t)r * cap;
    int32_t *cell_out = out_cell + (int64_t)r * cap;
    float *t_out = out_t + (int64_t)r * cap;
    int count = 0, overflow = 0;
    float t = tnear[r], t_end = tfar[r];
    if (!(t < t_end)) { out_count[r] = 0; continue; }
    /* start cell: nudge inside to avoid landing exactly on the box face */
    int c[3], step[3];
    float tmax[3];
    for (int k = 0; k < 3; ++k) {
      float p = o[k] + t * d[k];
      int ci = (int)floorf(p);
      if (ci < 0) ci = 0;
      if (ci > N - 1) ci = N - 1;
      c[k] = ci;
      step[k] = d[k] > 0.0f ? 1 : (d[k] < 0.0f ? -1 : 0);
      tmax[k] = INFINITY;
    }
    while (t < t_end) {
      /* recompute the boundaries from the cell index (no drift from accumulation) */
      for (int k = 0; k < 3; ++k)
        if (step[k] != 0) tmax[k] = ((float)(c[k] + (step[k] > 0)) - o[k]) / d[k];
      int axis = tmax[0] < tmax[1] ? (tmax[0] < tmax[2] ? 0 : 2) : (tmax[1] < tmax[2] ? 1 : 2);
      float t_exit = tmax[axis] < t_end ? tmax[axis] : t_end;
      if (t_exit > t) {
        int cf = flat(N, c[0], c[1], c[2]);
        if (occ[cf])
          count = cell_hits(N, offsets, lim, o, d, c, cf, t, t_exit, count, cap, qt, cell_out, t_out, &overflow);
        t = t_exit;
      }
      c[axis] += step[axis];
      if (c[axis] < 0 || c[axis] >= N) break;
    }
    out_count[r] = count;
    overflowed += overflow;
  }
  return overflowed;
}

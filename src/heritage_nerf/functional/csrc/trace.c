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
 *
 * Early ray termination (optional `stop`): after each cell, the opacity of its new hits is
 * evaluated (field.h) in depth order, and a ray ends at the hit after which neither the
 * continuous model (transmittance still >= stop_T) nor the binary one (fewer than n_opaque hits
 * above `opaque` yet) can see anything more. Segments of one ray (contracted spaces) are traced in order by one
 * thread, carrying the transmittance, so the rule holds across them.
 */
#include <math.h>
#include <stdint.h>

#include "field.h"

#define EPS_DET 1e-12f

static inline int flat(int N, int i, int j, int k) { return (i * N + j) * N + k; }

static inline float clampf(float x, float lim) { return x < -lim ? -lim : (x > lim ? lim : x); }

/* Vertex of cell c: centre + clamped offset (the same formula as quads.vertex_positions). */
static inline void vertex(int N, const float *offsets, float lim, const int *c, float *p) {
  const float *o = offsets + 3 * (int64_t)flat(N, c[0], c[1], c[2]);
  for (int k = 0; k < 3; ++k) p[k] = ((float)c[k] + 0.5f) + clampf(o[k], lim);
}

/* Moller-Trumbore; writes t and returns 1 when the ray hits the triangle (closed barycentrics).
 * Branch-free until the end: the outcome is unpredictable, and mispredictions cost more than
 * the few extra multiplications. */
static inline int tri_hit(const float *o, const float *d, const float *p0, const float *p1,
                          const float *p2, float *t_out) {
  float e1x = p1[0] - p0[0], e1y = p1[1] - p0[1], e1z = p1[2] - p0[2];
  float e2x = p2[0] - p0[0], e2y = p2[1] - p0[1], e2z = p2[2] - p0[2];
  float pvx = d[1] * e2z - d[2] * e2y, pvy = d[2] * e2x - d[0] * e2z, pvz = d[0] * e2y - d[1] * e2x;
  float det = e1x * pvx + e1y * pvy + e1z * pvz;
  float sx = o[0] - p0[0], sy = o[1] - p0[1], sz = o[2] - p0[2];
  float qx = sy * e1z - sz * e1y, qy = sz * e1x - sx * e1z, qz = sx * e1y - sy * e1x;
  float inv = 1.0f / det;
  float b1 = (sx * pvx + sy * pvy + sz * pvz) * inv;
  float b2 = (d[0] * qx + d[1] * qy + d[2] * qz) * inv;
  *t_out = (e2x * qx + e2y * qy + e2z * qz) * inv;
  return (fabsf(det) >= EPS_DET) & (b1 >= 0.0f) & (b1 <= 1.0f) & (b2 >= 0.0f) & (b1 + b2 <= 1.0f);
}

/* Moller-Trumbore for the (up to) 24 candidate triangles of a cell at once, stored by coordinate
 * (structure of arrays), so that the compiler runs the lanes side by side in vector registers.
 * Per lane exactly the arithmetic of tri_hit (same IEEE operations in the same order), so the
 * hits are bit for bit those of the one-at-a-time test (and of csrc/hits.c). */
#define NCAND 24
typedef struct {
  float ax[NCAND], ay[NCAND], az[NCAND];  /* p0 */
  float bx[NCAND], by[NCAND], bz[NCAND];  /* p1 */
  float cx[NCAND], cy[NCAND], cz[NCAND];  /* p2 */
} cand_t;

static void tri_hits(const cand_t *restrict cd, const float *o, const float *d, float *restrict t_out,
                     int *restrict hit) {
  const float ox = o[0], oy = o[1], oz = o[2], dx = d[0], dy = d[1], dz = d[2];
  for (int j = 0; j < NCAND; ++j) {
    float e1x = cd->bx[j] - cd->ax[j], e1y = cd->by[j] - cd->ay[j], e1z = cd->bz[j] - cd->az[j];
    float e2x = cd->cx[j] - cd->ax[j], e2y = cd->cy[j] - cd->ay[j], e2z = cd->cz[j] - cd->az[j];
    float pvx = dy * e2z - dz * e2y, pvy = dz * e2x - dx * e2z, pvz = dx * e2y - dy * e2x;
    float det = e1x * pvx + e1y * pvy + e1z * pvz;
    float sx = ox - cd->ax[j], sy = oy - cd->ay[j], sz = oz - cd->az[j];
    float qx = sy * e1z - sz * e1y, qy = sz * e1x - sx * e1z, qz = sx * e1y - sy * e1x;
    float inv = 1.0f / det;
    float b1 = (sx * pvx + sy * pvy + sz * pvz) * inv;
    float b2 = (dx * qx + dy * qy + dz * qz) * inv;
    t_out[j] = (e2x * qx + e2y * qy + e2z * qz) * inv;
    hit[j] = (fabsf(det) >= EPS_DET) & (b1 >= 0.0f) & (b1 <= 1.0f) & (b2 >= 0.0f) & (b1 + b2 <= 1.0f);
  }
}

/* The 24 candidate triangles of a cell c, as a table: candidate j = 2 * quad + tri of quad
 * (axis a, du, dv) in the order of the search (axis, du, dv, triangle: ties in t keep it); its
 * corners are the vertices of cells c + delta, delta in {-1,0,1}^3 with a zero component (19
 * cells, numbered by slot = 9 (dx+1) + 3 (dy+1) + (dz+1)). */
static int cand_slot[NCAND][3];   /* slots of the triangle's 3 corners */
static int quad_delta[NCAND / 2][3]; /* q - c of each quad */
static int quad_axis[NCAND / 2];
static int near_slots[19];

__attribute__((constructor)) static void init_tables(void) {
  int n = 0;
  for (int a = 0; a < 3; ++a) {
    int u = (a + 1) % 3, v = (a + 2) % 3;
    for (int du = 0; du < 2; ++du)
      for (int dv = 0; dv < 2; ++dv) {
        int slot[4];
        for (int corner = 0; corner < 4; ++corner) {
          int e[3] = {0, 0, 0};
          e[u] -= du;
          e[v] -= dv;
          if (corner == 1 || corner == 2) e[u] += 1;
          if (corner == 2 || corner == 3) e[v] += 1;
          slot[corner] = (e[0] + 1) * 9 + (e[1] + 1) * 3 + (e[2] + 1);
        }
        int qi = n / 2;
        quad_axis[qi] = a;
        for (int k = 0; k < 3; ++k) quad_delta[qi][k] = 0;
        quad_delta[qi][u] = -du;
        quad_delta[qi][v] = -dv;
        cand_slot[n][0] = slot[0]; cand_slot[n][1] = slot[1]; cand_slot[n][2] = slot[2];
        ++n;
        cand_slot[n][0] = slot[0]; cand_slot[n][1] = slot[2]; cand_slot[n][2] = slot[3];
        ++n;
      }
  }
  int m = 0;
  for (int s = 0; s < 27; ++s) {
    int e0 = s / 9 - 1, e1 = (s / 3) % 3 - 1, e2 = s % 3 - 1;
    if (!(e0 && e1 && e2)) near_slots[m++] = s;
  }
}

/* Hits of one ray inside one cell, appended in depth order. Returns the new count. */
static int cell_hits(int N, const float *offsets, float lim, const float *o, const float *d, const int *c,
                     int cell_flat, float t0, float t1, int count, int cap, int32_t *qt,
                     int32_t *cell_out, float *t_out, int *overflow, const uint8_t *qmask) {
  int start = count;
  float vx[27], vy[27], vz[27];
  /* the 19 neighbour vertices (cells past the grid's edge clamped inside: only quads that are
   * not in the grid use them, and those are masked out below) */
  for (int k = 0; k < 19; ++k) {
    int s = near_slots[k];
    int cc[3] = {c[0] + s / 9 - 1, c[1] + (s / 3) % 3 - 1, c[2] + s % 3 - 1};
    for (int i = 0; i < 3; ++i) cc[i] = cc[i] < 0 ? 0 : (cc[i] > N - 1 ? N - 1 : cc[i]);
    float p[3];
    vertex(N, offsets, lim, cc, p);
    vx[s] = p[0]; vy[s] = p[1]; vz[s] = p[2];
  }
  cand_t cd;
  for (int j = 0; j < NCAND; ++j) {
    int s0 = cand_slot[j][0], s1 = cand_slot[j][1], s2 = cand_slot[j][2];
    cd.ax[j] = vx[s0]; cd.ay[j] = vy[s0]; cd.az[j] = vz[s0];
    cd.bx[j] = vx[s1]; cd.by[j] = vy[s1]; cd.bz[j] = vz[s1];
    cd.cx[j] = vx[s2]; cd.cy[j] = vy[s2]; cd.cz[j] = vz[s2];
  }
  float tc[NCAND];
  int hc[NCAND];
  tri_hits(&cd, o, d, tc, hc);
  for (int j = 0; j < NCAND; ++j) {
    float t = tc[j];
    if (!hc[j] || t < t0 || t >= t1) continue;
    const int *dq = quad_delta[j / 2];
    int a = quad_axis[j / 2], u = (a + 1) % 3, v = (a + 2) % 3;
    int q[3] = {c[0] + dq[0], c[1] + dq[1], c[2] + dq[2]};
    if (q[u] < 0 || q[v] < 0 || q[u] > N - 2 || q[v] > N - 2) continue; /* no quad of the grid */
    int64_t quad = (int64_t)a * N * N * N + flat(N, q[0], q[1], q[2]);
    if (qmask && !qmask[quad]) continue; /* a quad the scene space has no use for */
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
    qt[pos] = (int32_t)(2 * quad + (j & 1));
    cell_out[pos] = cell_flat;
  }
  return count;
}

/* Opacity of a found hit (triangle code qt in cell `cell`, ray parameter t): at the hit point, or
 * with texel_m > 0 at the nearest texel centre of its quad's patch -- the same arithmetic, in the
 * same order, as FeatureMesh._texel_points and functional/hits.c (barycentrics recomputed). */
static float hit_alpha(const hnerf_stop_t *s, int N, const float *offsets, float lim, const float *o,
                       const float *d, int32_t qt, int32_t cell, float t) {
  int c[3] = {cell / (N * N), (cell / N) % N, cell % N};
  float f[3];
  if (s->texel_m <= 0) {
    for (int k = 0; k < 3; ++k) {
      float x = o[k] + t * d[k] - (float)c[k];
      f[k] = x < 0.0f ? 0.0f : (x > 1.0f ? 1.0f : x);
    }
    return hnerf_field_alpha(s, N, c, f);
  }
  int quad = qt / 2, tri = qt % 2, n3 = N * N * N;
  int a = quad / n3, q = quad % n3, u = (a + 1) % 3, v = (a + 2) % 3;
  int c00[3] = {q / (N * N), (q / N) % N, q % N}, c10[3], c11[3], c01[3];
  for (int k = 0; k < 3; ++k) c10[k] = c11[k] = c01[k] = c00[k];
  c10[u] += 1; c11[u] += 1; c11[v] += 1; c01[v] += 1;
  float v00[3], v10[3], v11[3], v01[3];
  vertex(N, offsets, lim, c00, v00);
  vertex(N, offsets, lim, c10, v10);
  vertex(N, offsets, lim, c11, v11);
  vertex(N, offsets, lim, c01, v01);
  const float *p1 = tri ? v11 : v10, *p2 = tri ? v01 : v11;
  float e1[3], e2[3], pv[3], sv[3], qv[3];
  for (int k = 0; k < 3; ++k) { e1[k] = p1[k] - v00[k]; e2[k] = p2[k] - v00[k]; sv[k] = o[k] - v00[k]; }
  pv[0] = d[1] * e2[2] - d[2] * e2[1]; pv[1] = d[2] * e2[0] - d[0] * e2[2]; pv[2] = d[0] * e2[1] - d[1] * e2[0];
  float det = e1[0] * pv[0] + e1[1] * pv[1] + e1[2] * pv[2];
  float inv = fabsf(det) > 1e-12f ? 1.0f / det : 0.0f;
  float b1 = (sv[0] * pv[0] + sv[1] * pv[1] + sv[2] * pv[2]) * inv;
  qv[0] = sv[1] * e1[2] - sv[2] * e1[1]; qv[1] = sv[2] * e1[0] - sv[0] * e1[2]; qv[2] = sv[0] * e1[1] - sv[1] * e1[0];
  float b2 = (d[0] * qv[0] + d[1] * qv[1] + d[2] * qv[2]) * inv;
  float ss = tri ? b1 : b1 + b2, tt = tri ? b1 + b2 : b2;  /* quads.quad_st */
  float m = (float)s->texel_m;
  ss = rintf((ss < 0.0f ? 0.0f : (ss > 1.0f ? 1.0f : ss)) * m) / m;  /* round half to even, as torch */
  tt = rintf((tt < 0.0f ? 0.0f : (tt > 1.0f ? 1.0f : tt)) * m) / m;
  for (int k = 0; k < 3; ++k) {  /* quads.quad_point */
    float x = ss >= tt ? v00[k] + (ss - tt) * (v10[k] - v00[k]) + tt * (v11[k] - v00[k])
                       : v00[k] + ss * (v11[k] - v00[k]) + (tt - ss) * (v01[k] - v00[k]);
    int ci = (int)floorf(x);
    ci = ci < 0 ? 0 : (ci > N - 1 ? N - 1 : ci);
    c[k] = ci;
    float fr = x - (float)ci;
    f[k] = fr < 0.0f ? 0.0f : (fr > 1.0f ? 1.0f : fr);
  }
  return hnerf_field_alpha(s, N, c, f);
}

/* State of one ray's compositing while its segments are traced (early termination). */
typedef struct {
  float T;
  int seen_opaque, done;
} ray_state;

/* Walk one segment; returns its hit count. With `stop`, updates `st` and ends the walk (and
 * sets st->done) at the hit after which the ray is settled. */
/* Cells marked in `curved` (optional, [N^3]) are where the warp is not affine: the renderer
 * takes a hit there on the quad's world triangles, so the opacity evaluated here at the grid
 * hit can be another texel's. There a hit is dropped only below CURVED_MIN_ALPHA, and an opaque
 * one counts half towards the binary stop (two of them, or one elsewhere, settle the ray). */
#define CURVED_MIN_ALPHA 0.01f

static int trace_segment(const float *o, const float *d, float t, float t_end, int N, const float *offsets,
                         float lim, const uint8_t *occ, const uint8_t *macro, int B, int M, int cap,
                         int32_t *qt, int32_t *cell_out, float *t_out, int *overflow,
                         const hnerf_stop_t *stop, ray_state *st, const uint8_t *qmask, const uint8_t *curved) {
  int count = 0;
  if (!(t < t_end)) return 0;
  int c[3], step[3];
  float inv[3], tmax[3];
  for (int k = 0; k < 3; ++k) {
    int ci = (int)floorf(o[k] + t * d[k]);
    c[k] = ci < 0 ? 0 : (ci > N - 1 ? N - 1 : ci);
    step[k] = d[k] > 0.0f ? 1 : (d[k] < 0.0f ? -1 : 0);
    inv[k] = step[k] != 0 ? 1.0f / d[k] : 0.0f;
  }
  int need_c = stop && stop->stop_T > 0.0f, need_b = stop && stop->opaque < 1.0f;
  while (t < t_end) {
    if (M) {
      int b[3] = {c[0] / B, c[1] / B, c[2] / B};
      if (!macro[(b[0] * M + b[1]) * M + b[2]]) {
        /* leave the empty block: exit t over the three axes, then the cell just past it */
        float tb = INFINITY;
        int axis = 0;
        for (int k = 0; k < 3; ++k) {
          if (step[k] == 0) continue;
          int edge = (b[k] + (step[k] > 0)) * B;
          if (edge > N) edge = N;
          float tk = ((float)edge - o[k]) * inv[k];
          if (tk < tb) { tb = tk; axis = k; }
        }
        if (!(tb < t_end)) break;
        if (tb > t) t = tb;
        int next = step[axis] > 0 ? (b[axis] + 1) * B : b[axis] * B - 1;
        if (next < 0 || next >= N) break;
        for (int k = 0; k < 3; ++k) {
          if (k == axis) { c[k] = next; continue; }
          int ci = (int)floorf(o[k] + t * d[k]);
          ci = ci < 0 ? 0 : (ci > N - 1 ? N - 1 : ci);
          /* never step backwards (rounding at a block edge): the walk stays monotone */
          if ((step[k] > 0 && ci > c[k]) || (step[k] < 0 && ci < c[k])) c[k] = ci;
        }
        continue;
      }
    }
    /* boundaries recomputed from the cell index (no drift from accumulation) */
    for (int k = 0; k < 3; ++k)
      tmax[k] = step[k] != 0 ? ((float)(c[k] + (step[k] > 0)) - o[k]) * inv[k] : INFINITY;
    int axis = tmax[0] < tmax[1] ? (tmax[0] < tmax[2] ? 0 : 2) : (tmax[1] < tmax[2] ? 1 : 2);
    float t_exit = tmax[axis] < t_end ? tmax[axis] : t_end;
    if (t_exit > t) {
      int cf = flat(N, c[0], c[1], c[2]);
      if (occ[cf]) {
        int before = count;
        count = cell_hits(N, offsets, lim, o, d, c, cf, t, t_exit, count, cap, qt, cell_out, t_out, overflow,
                          qmask);
        if (stop) {
          int w = before;
          for (int h = before; h < count; ++h) {
            float al = hit_alpha(stop, N, offsets, lim, o, d, qt[h], cell_out[h], t_out[h]);
            int cv = curved && curved[cell_out[h]];
            float lo = cv && CURVED_MIN_ALPHA < stop->min_alpha ? CURVED_MIN_ALPHA : stop->min_alpha;
            if (al < lo) continue;  /* too clear to matter: not reported */
            if (w != h) { qt[w] = qt[h]; cell_out[w] = cell_out[h]; t_out[w] = t_out[h]; }
            ++w;
            st->T *= 1.0f - al;
            if (al > stop->opaque) st->seen_opaque += cv ? 1 : 2;  /* in halves */
            if (!(need_c && st->T >= stop->stop_T) && !(need_b && st->seen_opaque < 2 * stop->n_opaque)) {
              st->done = 1;
              return w;
            }
          }
          count = w;
        }
      }
      t = t_exit;
    }
    c[axis] += step[axis];
    if (c[axis] < 0 || c[axis] >= N) break;
  }
  return count;
}

/* qmask (optional, [3 N^3] by quad id): quads marked 0 are never reported. */
/* macro: occupancy of BxBxB blocks of cells (M = ceil(N / B) per axis), any cell occupied. A ray
 * jumps over an empty block in one step instead of walking its cells. Pass B = 0 for none.
 * group_start [G + 1] (with `stop`): segments group_start[g] .. group_start[g+1]-1 belong to one
 * ray, in depth order; NULL: every segment is its own ray. */
int hnerf_trace(int R, const float *orig, const float *dir, const float *tnear, const float *tfar,
                int N, const float *offsets, float lim, const uint8_t *occ, const uint8_t *macro, int B,
                int cap, int32_t *out_qt, int32_t *out_cell, float *out_t, int32_t *out_count,
                const hnerf_stop_t *stop, const int32_t *group_start, int G, const uint8_t *qmask,
                const uint8_t *curved) {
  int overflowed = 0;
  int M = B > 0 ? (N + B - 1) / B : 0;
  if (!group_start) G = R;
#pragma omp parallel for schedule(dynamic, 64) reduction(+ : overflowed)
  for (int g = 0; g < G; ++g) {
    int s0 = group_start ? group_start[g] : g, s1 = group_start ? group_start[g + 1] : g + 1;
    ray_state st = {1.0f, 0, 0};
    for (int r = s0; r < s1; ++r) {
      int overflow = 0;
      if (st.done) { out_count[r] = 0; continue; }
      out_count[r] = trace_segment(orig + 3 * (int64_t)r, dir + 3 * (int64_t)r, tnear[r], tfar[r], N, offsets,
                                   lim, occ, macro, B, M, cap, out_qt + (int64_t)r * cap,
                                   out_cell + (int64_t)r * cap, out_t + (int64_t)r * cap, &overflow, stop, &st,
                                   qmask, curved);
      overflowed += overflow;
    }
  }
  return overflowed;
}

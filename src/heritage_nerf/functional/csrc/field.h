/* The opacity field evaluated inside the tracer, so that rays can stop once nothing behind their
 * hits can change the image (early ray termination). Same maths as the torch path:
 * FeatureMesh.alpha_at on functional/hashgrid.interpolate features (corner slots direct or
 * hashed, as in trilerp.c), opacity = sigmoid(w2 . relu(W1 h + b1) + b2).
 */
#ifndef HNERF_FIELD_H
#define HNERF_FIELD_H
#include <math.h>
#include <stdint.h>

#define HNERF_MAX_F 64
#define HNERF_MAX_H 256

/* Corner slot of corner (x, y, z): direct x + Mv (y + Mv z) or the uint32 XOR hash mod T. */
static inline int64_t hnerf_slot(int64_t x, int64_t y, int64_t z, int64_t Mv, int64_t T, int hashed) {
  if (!hashed) return x + Mv * (y + Mv * z);
  uint32_t h = (uint32_t)x * 1u ^ (uint32_t)y * 2654435761u ^ (uint32_t)z * 805459861u;
  return (int64_t)(h % (uint32_t)T);
}

/* What the tracer needs to stop rays (passed from Python as a ctypes Structure, same layout). */
typedef struct {
  const float *table;  /* [T, F] corner features the opacity branch reads */
  int64_t T;
  int32_t F, hashed;
  const float *w1;     /* [H, F] */
  const float *b1;     /* [H] */
  const float *w2;     /* [H] */
  float b2;
  int32_t H;
  int32_t texel_m;     /* > 0: opacity at the nearest texel centre of the quad's patch (patch - 1) */
  float stop_T;        /* continuous: stop once transmittance falls below this (0: no such need) */
  float opaque;        /* binary: stop after n_opaque hits whose opacity exceeds this (>= 1: no need) */
  int32_t n_opaque;    /* 1 for the binary image, 2 for its straight-through opacity gradients */
  float min_alpha;     /* hits clearer than this are dropped (0: none) */
} hnerf_stop_t;

/* Opacity at point (cell c, frac f in [0,1]^3). */
static inline float hnerf_field_alpha(const hnerf_stop_t *s, int N, const int *c, const float *f) {
  int64_t Mv = N + 1;
  float h[HNERF_MAX_F];
  for (int j = 0; j < s->F; ++j) h[j] = 0.0f;
  for (int k = 0; k < 8; ++k) {
    int bx = (k >> 2) & 1, by = (k >> 1) & 1, bz = k & 1;
    float w = (bx ? f[0] : 1 - f[0]) * (by ? f[1] : 1 - f[1]) * (bz ? f[2] : 1 - f[2]);
    const float *row = s->table + hnerf_slot(c[0] + bx, c[1] + by, c[2] + bz, Mv, s->T, s->hashed) * s->F;
    for (int j = 0; j < s->F; ++j) h[j] += w * row[j];
  }
  float out = s->b2;
  for (int i = 0; i < s->H; ++i) {
    const float *w = s->w1 + (int64_t)i * s->F;
    float a = s->b1[i];
    for (int j = 0; j < s->F; ++j) a += w[j] * h[j];
    if (a > 0.0f) out += s->w2[i] * a;
  }
  return 1.0f / (1.0f + expf(-out));
}

#endif

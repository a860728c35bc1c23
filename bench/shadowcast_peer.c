/* The benchmark's peer: pose scores by column-by-column shadowcasting, an independent C kernel.
 *
 * Same rule as segue's view masks (include/segue/core/ray_fan.hpp): from the centre of the
 * pose's cell, a cell is visible when the segment to its centre touches no blocking cell but
 * itself, cells being closed squares. Per octant (canonical 0 <= y <= x, the others by the eight
 * symmetries), columns x = 1, 2, ... hold a list of lit slope intervals; each column scans the
 * cells whose square meets a lit interval, in increasing y: a cell is visible when its centre
 * slope y / x lies in the interval (open where a shadow bounds it), and a blocking cell cuts
 * its closed slope extent out of the interval at once (only the diagonal cell of the same column
 * can be hidden by that, which the rule wants). The field of view enters as the initial slope
 * intervals of each octant (column 0 holds one cell that matters: (0, 1), which touches the
 * diagonal). Axis and diagonal cells are counted in the even octants only.
 *
 * Built by bench/bench_scoring.py (cc -O3 -shared) and called through ctypes:
 *   segue_shadowcast_score(blocks, score, converged, width, height, resolution_m, origin_x_m,
 *                          origin_y_m, poses, num_poses, hfov_rad, max_range_m, mean, count)
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#define MAX_INTERVALS 4096

typedef struct {
  double lo, hi;
  int lo_open, hi_open;
} Interval;

typedef struct {
  const uint8_t* blocks;
  const float* score;
  const uint8_t* converged;
  int width, height;
} Grid;

static const int kT[8][4] = {{1, 0, 0, 1},  {0, 1, 1, 0},  {0, -1, 1, 0}, {-1, 0, 0, 1},
                             {-1, 0, 0, -1}, {0, -1, -1, 0}, {0, 1, -1, 0}, {1, 0, 0, -1}};

/* Canonical angle phi in [0, pi/4] -> real angle base + sign * phi. */
static const double kBase[8] = {0.0, M_PI / 2, M_PI / 2, M_PI, M_PI, 3 * M_PI / 2, 3 * M_PI / 2, 2 * M_PI};
static const int kSign[8] = {1, -1, 1, -1, 1, -1, 1, -1};

static double wrap(double a) { return remainder(a, 2 * M_PI); }

/* The cone's part of octant o as up to two closed slope intervals. */
static int coneSlopes(int o, double yaw, double hfov, Interval* out) {
  if (hfov >= 2 * M_PI - 1e-9) {
    out[0] = (Interval){0.0, 1.0, 0, 0};
    return 1;
  }
  const double c = wrap(kBase[o] - yaw), h = hfov / 2 + 1e-9;
  int n = 0;
  for (int k = -1; k <= 1; ++k) {
    double a, b;
    if (kSign[o] > 0) {
      a = -h - c + 2 * M_PI * k;
      b = h - c + 2 * M_PI * k;
    } else {
      a = c - h + 2 * M_PI * k;
      b = c + h + 2 * M_PI * k;
    }
    if (a < 0) a = 0;
    if (b > M_PI / 4) b = M_PI / 4;
    if (a > b) continue;
    out[n++] = (Interval){a <= 0 ? 0.0 : tan(a), b >= M_PI / 4 ? 1.0 : tan(b), 0, 0};
  }
  return n;
}

static void scoreOctant(const Grid* g, int ox, int oy, int o, double R, const Interval* init, int n_init,
                        Interval* cur, Interval* next, double* sum, long* count) {
  const int xx = kT[o][0], xy = kT[o][1], yx = kT[o][2], yy = kT[o][3];
  const int even = (o & 1) == 0;
  int n = n_init;
  for (int i = 0; i < n; ++i) cur[i] = init[i];
  /* Column 0: the cell (0, 1) beside the origin touches the diagonal at its first corner. */
  const int ax = ox + xy, ay = oy + yy;
  if (ax >= 0 && ay >= 0 && ax < g->width && ay < g->height && g->blocks[(long)ay * g->width + ax]) {
    for (int i = 0; i < n; ++i) {
      if (cur[i].hi >= 1.0) cur[i].hi_open = 1;
    }
  }
  const int X = (int)floor(R + 1e-6);
  for (int x = 1; x <= X && n > 0; ++x) {
    int m = 0;
    for (int k = 0; k < n; ++k) {
      Interval iv = cur[k];
      int y0 = (int)floor(iv.lo * x) - 1, y1 = (int)ceil(iv.hi * x) + 1;
      if (y0 < 0) y0 = 0;
      int alive = 1;
      for (int y = y0; y <= y1 && alive; ++y) {
        /* The cell's closed slope extent. */
        const double emin = y > 0 ? (y - 0.5) / (x + 0.5) : (y - 0.5) / (x - 0.5);
        const double emax = (y + 0.5) / (x - 0.5);
        if (emax < iv.lo || (emax == iv.lo && iv.lo_open)) continue;
        if (emin > iv.hi || (emin == iv.hi && iv.hi_open)) break;
        const int gx = ox + xx * x + xy * y, gy = oy + yx * x + yy * y;
        if (gx < 0 || gy < 0 || gx >= g->width || gy >= g->height) continue;
        const long cell = (long)gy * g->width + gx;
        const double s = (double)y / x;
        const int lit = (s > iv.lo || (s == iv.lo && !iv.lo_open)) && (s < iv.hi || (s == iv.hi && !iv.hi_open));
        if (lit && y <= x && (double)x * x + (double)y * y <= R * R + 1e-6 * (2 * R) &&
            (y != 0 || even) && (y != x || even) && !g->converged[cell]) {
          *sum += g->score[cell];
          *count += 1;
        }
        if (g->blocks[cell]) {
          if (emin > iv.lo || (emin == iv.lo && !iv.lo_open)) {
            if (m < MAX_INTERVALS) next[m++] = (Interval){iv.lo, emin, iv.lo_open, 1};
          }
          iv.lo = emax;
          iv.lo_open = 1;
          if (iv.lo > iv.hi || (iv.lo == iv.hi && (iv.lo_open || iv.hi_open))) alive = 0;
        }
      }
      if (alive && m < MAX_INTERVALS) next[m++] = iv;
    }
    for (int i = 0; i < m; ++i) cur[i] = next[i];
    n = m;
  }
}

int segue_shadowcast_score(const uint8_t* blocks, const float* score, const uint8_t* converged, int width,
                           int height, double resolution_m, double origin_x_m, double origin_y_m,
                           const double* poses, int num_poses, double hfov_rad, double max_range_m, float* mean,
                           int32_t* count_out) {
  Grid g = {blocks, score, converged, width, height};
  Interval* cur = (Interval*)malloc(sizeof(Interval) * MAX_INTERVALS);
  Interval* next = (Interval*)malloc(sizeof(Interval) * MAX_INTERVALS);
  if (!cur || !next) return -1;
  const double R = max_range_m / resolution_m;
  for (int p = 0; p < num_poses; ++p) {
    const int ox = (int)floor((poses[3 * p] - origin_x_m) / resolution_m);
    const int oy = (int)floor((poses[3 * p + 1] - origin_y_m) / resolution_m);
    double sum = 0.0;
    long count = 0;
    if (ox >= 0 && oy >= 0 && ox < width && oy < height && !blocks[(long)oy * width + ox]) {
      const long oc = (long)oy * width + ox;
      if (!converged[oc]) {
        sum += score[oc];
        count += 1;
      }
      for (int o = 0; o < 8; ++o) {
        Interval init[3];
        const int n = coneSlopes(o, poses[3 * p + 2], hfov_rad, init);
        if (n > 0) scoreOctant(&g, ox, oy, o, R, init, n, cur, next, &sum, &count);
      }
    }
    count_out[p] = (int32_t)count;
    mean[p] = count > 0 ? (float)(sum / count) : 0.0f;
  }
  free(cur);
  free(next);
  return 0;
}

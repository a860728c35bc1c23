#include "segue/core/raster.hpp"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>

namespace segue::sim {

namespace {

struct Vec3 {
  double x, y, z;
};

//! A triangle in screen space with its 1/z plane: iz(u, v) = a*u + b*v + c.
struct ScreenTri {
  double u[3], v[3];
  double a, b, c;
  std::int32_t id;
  int ymin, ymax, xmin, xmax;
};

Vec3 lerp(const Vec3& p, const Vec3& q, double t) {
  return {p.x + t * (q.x - p.x), p.y + t * (q.y - p.y), p.z + t * (q.z - p.z)};
}

//! Sutherland-Hodgman clip of a triangle against z >= near; returns the vertex count (0..4).
int clipNear(const Vec3 in[3], double near, Vec3 out[4]) {
  int n = 0;
  for (int i = 0; i < 3; ++i) {
    const Vec3& p = in[i];
    const Vec3& q = in[(i + 1) % 3];
    const bool pin = p.z >= near;
    const bool qin = q.z >= near;
    if (pin) out[n++] = p;
    if (pin != qin) out[n++] = lerp(p, q, (near - p.z) / (q.z - p.z));
  }
  return n;
}

}  // namespace

Rasterizer::Rasterizer(const float* vertices_xyz, std::size_t num_vertices,
                       const std::uint32_t* triangles, std::size_t num_triangles)
    : vertices_(vertices_xyz, vertices_xyz + 3 * num_vertices),
      triangles_(triangles, triangles + 3 * num_triangles) {
  for (std::uint32_t i : triangles_) {
    if (i >= num_vertices) {
      throw std::invalid_argument("Rasterizer: triangle index " + std::to_string(i) +
                                  " out of range (" + std::to_string(num_vertices) + " vertices)");
    }
  }
}

namespace {

//! Step 1 of render(): the vertices (x, y, z rows) in the optical frame (T: row-major 4x4).
std::vector<Vec3> toOpticalFrame(const std::vector<float>& vertices, const double T[16]) {
  const std::size_t nv = vertices.size() / 3;
  std::vector<Vec3> vc(nv);
  for (std::size_t i = 0; i < nv; ++i) {
    const double x = vertices[3 * i], y = vertices[3 * i + 1], z = vertices[3 * i + 2];
    vc[i] = {T[0] * x + T[1] * y + T[2] * z + T[3], T[4] * x + T[5] * y + T[6] * z + T[7],
             T[8] * x + T[9] * y + T[10] * z + T[11]};
  }
  return vc;
}

//! Step 2 for one screen triangle (corners idx of the clipped polygon u, v, 1/z): its pixel box,
//! the plane of 1/z in screen space and a counter-clockwise winding; false when it covers no
//! pixel centre or is edge-on.
bool setupScreenTri(const double u[4], const double v[4], const double iz[4], const int idx[3],
                    int W, int H, std::int32_t id, ScreenTri& s) {
  for (int j = 0; j < 3; ++j) {
    s.u[j] = u[idx[j]];
    s.v[j] = v[idx[j]];
  }
  const double area = (s.u[1] - s.u[0]) * (s.v[2] - s.v[0]) - (s.u[2] - s.u[0]) * (s.v[1] - s.v[0]);
  if (!(std::fabs(area) > 1e-12)) return false;  // edge-on (or NaN)
  const double umin = std::min({s.u[0], s.u[1], s.u[2]});
  const double umax = std::max({s.u[0], s.u[1], s.u[2]});
  const double vmin = std::min({s.v[0], s.v[1], s.v[2]});
  const double vmax = std::max({s.v[0], s.v[1], s.v[2]});
  s.xmin = static_cast<int>(std::max(0.0, std::ceil(umin)));
  s.xmax = static_cast<int>(std::min(W - 1.0, std::floor(umax)));
  s.ymin = static_cast<int>(std::max(0.0, std::ceil(vmin)));
  s.ymax = static_cast<int>(std::min(H - 1.0, std::floor(vmax)));
  if (s.xmin > s.xmax || s.ymin > s.ymax) return false;
  // 1/z is affine in screen space: solve iz = a*u + b*v + c through the three corners
  const double z0 = iz[idx[0]], z1 = iz[idx[1]], z2 = iz[idx[2]];
  s.a = ((z1 - z0) * (s.v[2] - s.v[0]) - (z2 - z0) * (s.v[1] - s.v[0])) / area;
  s.b = ((z2 - z0) * (s.u[1] - s.u[0]) - (z1 - z0) * (s.u[2] - s.u[0])) / area;
  s.c = z0 - s.a * s.u[0] - s.b * s.v[0];
  if (area < 0) {  // make the winding counter-clockwise in (u, v) for the span test
    std::swap(s.u[1], s.u[2]);
    std::swap(s.v[1], s.v[2]);
  }
  s.id = id;
  return true;
}

//! Step 2: clip every triangle against the near plane, project, cull, and set up the screen
//! triangles.
std::vector<ScreenTri> screenTriangles(const std::vector<Vec3>& vc,
                                       const std::vector<std::uint32_t>& triangles,
                                       const RasterCamera& cam) {
  const std::size_t num_triangles = triangles.size() / 3;
  std::vector<ScreenTri> tris;
  tris.reserve(num_triangles / 2 + 16);
  const double near = cam.near_m, far = cam.far_m;
  for (std::size_t t = 0; t < num_triangles; ++t) {
    const Vec3 p[3] = {vc[triangles[3 * t]], vc[triangles[3 * t + 1]], vc[triangles[3 * t + 2]]};
    if (p[0].z < near && p[1].z < near && p[2].z < near) continue;
    if (p[0].z > far && p[1].z > far && p[2].z > far) continue;
    Vec3 poly[4];
    const int n = clipNear(p, near, poly);
    if (n < 3) continue;
    double u[4], v[4], iz[4];
    for (int k = 0; k < n; ++k) {
      iz[k] = 1.0 / poly[k].z;
      u[k] = cam.fx * poly[k].x * iz[k] + cam.cx;
      v[k] = cam.fy * poly[k].y * iz[k] + cam.cy;
    }
    for (int k = 1; k + 1 < n; ++k) {
      const int idx[3] = {0, k, k + 1};
      ScreenTri s;
      if (setupScreenTri(u, v, iz, idx, cam.width, cam.height, static_cast<std::int32_t>(t), s))
        tris.push_back(s);
    }
  }
  return tris;
}

//! Step 3 for one triangle and one row y: the z-buffer test of the pixels whose centres are
//! inside (every edge function e_i(u) = A_i u + C_i >= 0, counter-clockwise winding).
void rasterizeRow(const ScreenTri& s, int y, double* zrow, std::int32_t* trow) {
  double lo = s.xmin, hi = s.xmax;
  for (int e = 0; e < 3; ++e) {
    const int f = (e + 1) % 3;
    // e(u, v) = (u_f - u_e) * (v - v_e) - (v_f - v_e) * (u - u_e)
    const double A = -(s.v[f] - s.v[e]);
    const double C = (s.u[f] - s.u[e]) * (y - s.v[e]) + (s.v[f] - s.v[e]) * s.u[e];
    if (A > 0) {
      lo = std::max(lo, -C / A);
    } else if (A < 0) {
      hi = std::min(hi, -C / A);
    } else if (C < 0) {
      return;  // the row lies outside this edge
    }
  }
  const int xa = std::max(static_cast<int>(std::ceil(lo - 1e-9)), s.xmin);
  const int xb = std::min(static_cast<int>(std::floor(hi + 1e-9)), s.xmax);
  const double row_c = s.b * y + s.c;
  for (int x = xa; x <= xb; ++x) {
    const double izv = s.a * x + row_c;
    if (izv > zrow[x]) {
      zrow[x] = izv;
      trow[x] = s.id;
    }
  }
}

}  // namespace

void Rasterizer::render(const double T[16], const RasterCamera& cam, float* depth_m,
                        std::int32_t* triangle, int num_threads) const {
  cam.checkValid();
  const int W = cam.width;
  const int H = cam.height;
  const std::size_t npix = static_cast<std::size_t>(W) * static_cast<std::size_t>(H);
  const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
  std::fill(depth_m, depth_m + npix, std::numeric_limits<float>::infinity());
  std::fill(triangle, triangle + npix, -1);

  const std::vector<Vec3> vc = toOpticalFrame(vertices_, T);                 // 1. optical frame
  const std::vector<ScreenTri> tris = screenTriangles(vc, triangles_, cam);  // 2. set-up

  // 3. rasterise in bands of rows, one band per task (no two threads write the same pixel);
  //    the z-buffer holds 1/z (larger is nearer), turned into z at the end
  const int band = 8;
  const int nbands = (H + band - 1) / band;
  std::vector<double> inv_z(npix, 1.0 / cam.far_m);
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (int bi = 0; bi < nbands; ++bi) {
    const int y0 = bi * band;
    const int y1 = std::min(H - 1, y0 + band - 1);
    for (const ScreenTri& s : tris) {
      if (s.ymax < y0 || s.ymin > y1) continue;
      for (int y = std::max(s.ymin, y0); y <= std::min(s.ymax, y1); ++y) {
        const std::size_t row = static_cast<std::size_t>(y) * static_cast<std::size_t>(W);
        rasterizeRow(s, y, inv_z.data() + row, triangle + row);
      }
    }
  }
  for (std::size_t i = 0; i < npix; ++i) {
    if (triangle[i] >= 0) depth_m[i] = static_cast<float>(1.0 / inv_z[i]);
  }
}

void shadeFrame(const std::int32_t* triangle, const float* depth, std::size_t n,
                const std::uint8_t* colors, const std::uint16_t* labels, std::size_t num_triangles,
                double min_depth_m, double max_depth_m, std::uint8_t* rgb_out,
                std::uint16_t* label_out, float* depth_out) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float lo = static_cast<float>(min_depth_m), hi = static_cast<float>(max_depth_m);
  for (std::size_t i = 0; i < n; ++i) {
    const std::int32_t t = triangle[i];
    const std::size_t row = (t >= 0 && static_cast<std::size_t>(t) < num_triangles)
                                ? static_cast<std::size_t>(t)
                                : num_triangles;
    rgb_out[3 * i] = colors[3 * row];
    rgb_out[3 * i + 1] = colors[3 * row + 1];
    rgb_out[3 * i + 2] = colors[3 * row + 2];
    label_out[i] = labels[row];
    const float d = depth[i];
    depth_out[i] = (row < num_triangles && d >= lo && d <= hi) ? d : nan;
  }
}

namespace {

struct P2 {
  double x, y;
};

//! Clip a convex polygon (n <= 8 points) against coordinate `axis` (0 x, 1 y, 2 z) >= lo
//! (keep_above) or <= hi; works for degenerate polygons (segments, points) too.
template <typename Pt>
int clipAxis(const Pt* in, int n, Pt* out, double bound, bool keep_above,
             double (*coord)(const Pt&)) {
  int m = 0;
  for (int i = 0; i < n; ++i) {
    const Pt& a = in[i];
    const Pt& b = in[(i + 1) % n];
    const double ca = coord(a), cb = coord(b);
    const bool ina = keep_above ? ca >= bound : ca <= bound;
    const bool inb = keep_above ? cb >= bound : cb <= bound;
    if (ina) out[m++] = a;
    if (ina != inb && n > 1) {
      const double t = (bound - ca) / (cb - ca);
      Pt p = a;
      if constexpr (std::is_same_v<Pt, Vec3>) {
        p = lerp(a, b, t);
      } else {
        p = {a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)};
      }
      out[m++] = p;
    }
  }
  return m;
}

double zOf(const Vec3& p) { return p.z; }
double yOf(const P2& p) { return p.y; }

}  // namespace

void sliceTriangles(const float* v, std::size_t num_vertices, const std::uint32_t* tris,
                    std::size_t num_triangles, const std::uint8_t* triangle_mask, double z0,
                    double z1, const GridGeometry& g, std::uint8_t* out) {
  g.checkValid();
  if (!(z1 >= z0)) throw std::invalid_argument("sliceTriangles: need z0_m <= z1_m");
  const double res = g.resolution_m;
  for (std::size_t t = 0; t < num_triangles; ++t) {
    if (triangle_mask && !triangle_mask[t]) continue;
    Vec3 poly[8], tmp[8];
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t i = tris[3 * t + k];
      if (i >= num_vertices) throw std::invalid_argument("sliceTriangles: index out of range");
      poly[k] = {v[3 * i], v[3 * i + 1], v[3 * i + 2]};
    }
    int n = clipAxis<Vec3>(poly, 3, tmp, z0, true, zOf);
    n = clipAxis<Vec3>(tmp, n, poly, z1, false, zOf);
    if (n == 0) continue;
    P2 p2[8];
    double ymin = 1e300, ymax = -1e300;
    for (int k = 0; k < n; ++k) {
      p2[k] = {poly[k].x, poly[k].y};
      ymin = std::min(ymin, p2[k].y);
      ymax = std::max(ymax, p2[k].y);
    }
    const int r0 = std::max(0, static_cast<int>(std::floor(g.toCellY(ymin))));
    const int r1 = std::min(g.height - 1, static_cast<int>(std::floor(g.toCellY(ymax))));
    for (int r = r0; r <= r1; ++r) {
      const double yb0 = g.origin_y_m + r * res, yb1 = yb0 + res;
      P2 a[8], b[8];
      int m = clipAxis<P2>(p2, n, a, yb0, true, yOf);
      m = clipAxis<P2>(a, m, b, yb1, false, yOf);
      if (m == 0) continue;
      double xmin = 1e300, xmax = -1e300;
      for (int k = 0; k < m; ++k) {
        xmin = std::min(xmin, b[k].x);
        xmax = std::max(xmax, b[k].x);
      }
      const int c0 = std::max(0, static_cast<int>(std::floor(g.toCellX(xmin))));
      const int c1 = std::min(g.width - 1, static_cast<int>(std::floor(g.toCellX(xmax))));
      std::uint8_t* row = out + static_cast<std::size_t>(r) * static_cast<std::size_t>(g.width);
      for (int c = c0; c <= c1; ++c) row[c] = 1;
    }
  }
}

}  // namespace segue::sim

// PhysGaussian's particle filling, bounded (see particle_filling.hpp for the algorithm
// and where it differs from PhysGaussian's filling.py).
#include "kernels/particle_filling.hpp"
#include "core/math3.hpp"
#include "core/types.hpp"
#include <Kokkos_Core.hpp>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <string>

namespace ipg {
namespace {

using u8 = std::uint8_t;
using u64 = std::uint64_t;
using i64 = long long;
using CellPolicy = Kokkos::RangePolicy<ExecSpace, Kokkos::IndexType<i64>>;
using HostSpace = Kokkos::DefaultHostExecutionSpace;

constexpr double kFixedScale = 4294967296.0; // density in units of 2^-32
constexpr double kPhysGaussianVarianceFloor = 1e-8;
constexpr int kSmoothBand = 4;        // mcubes.smooth_constrained's band_radius
constexpr int kInfDistance = 1 << 30; // "no feature" in the squared distance transform
constexpr int kCorners = 2 * kMaxSupportCells + 2;
constexpr i64 kSerialBand = 1 << 16;       // smoothing bands up to this size run on one thread
constexpr double kSmoothKeep = 1.0 - 1e-6; // PyMCubes' rel_tol, checked every 10 iterations:
constexpr double kSmoothStopTolerance =    // 1 - (1 - rel_tol)^10
    1.0 - kSmoothKeep * kSmoothKeep * kSmoothKeep * kSmoothKeep * kSmoothKeep * kSmoothKeep * kSmoothKeep *
              kSmoothKeep * kSmoothKeep * kSmoothKeep;
constexpr double kTouchFloor = 1.17549435e-38 * kFixedScale; // FLT_MIN, in density units

// Per-cell state bits.
constexpr u8 kSearchDense = 1; // value > search_threshold (density, or smoothed distance)
constexpr u8 kRawDense = 2;    // density > density_threshold
constexpr u8 kTouched = 4;     // density > 0 (what mcubes.smooth binarises)
// Per-cell flag bits 0..5: a search-dense cell lies beyond the cell in direction d
// (0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z); bit 6: odd number of entries along the ray.
constexpr u8 kParityOdd = 64;

std::string str(double v) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.6g", v);
  return buffer;
}

[[noreturn]] void invalid(const std::string& key, const std::string& message) {
  throw std::invalid_argument("particle_filling." + key + ": " + message);
}

KOKKOS_INLINE_FUNCTION u64 mix64(u64 z) { // splitmix64's finaliser
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// Uniform in [0, 1 - 2^-32]: a counter-based hash, no shared generator state.
KOKKOS_INLINE_FUNCTION double hash_uniform(u64 seed, u64 cell, u64 slot, u64 axis) {
  const u64 h = mix64(mix64(mix64(seed) ^ cell) + 3 * slot + axis);
  return static_cast<double>(h >> 32) * (1.0 / 4294967296.0);
}

KOKKOS_INLINE_FUNCTION i64 cell_of(double x, double inv_dx) {
  const double f = kmath::floor(x * inv_dx);
  return static_cast<i64>(f < -1e9 ? -1e9 : (f > 1e9 ? 1e9 : f));
}

// Number of corner evaluations for a Gaussian in cell ci with support radius r.
KOKKOS_INLINE_FUNCTION double box_corners(const i64 ci[3], int r, int n) {
  double corners = 1;
  for (int a = 0; a < 3; ++a) {
    const i64 lo = ci[a] - r < 0 ? 0 : ci[a] - r;
    const i64 hi = ci[a] + r > n - 1 ? n - 1 : ci[a] + r;
    if (lo > hi) return 0;
    corners *= static_cast<double>(hi - lo + 2);
  }
  return corners;
}

// ---------------------------------------------------------------------------------------
// Exact nearest point: a k-d tree, median splits on the widest axis of each node's box.

class KdTree {
public:
  static constexpr int kLeaf = 32;

  KdTree(const std::vector<std::array<double, 3>>& points, const std::vector<char>& valid) : points_(&points) {
    for (std::size_t i = 0; i < points.size(); ++i)
      if (valid[i]) order_.push_back(static_cast<int>(i));
    const int count = static_cast<int>(order_.size());
    if (count == 0) return;
    int depth = 0;
    while ((count + (1 << depth) - 1) / (1 << depth) > kLeaf)
      ++depth;
    box_.assign((std::size_t(2) << depth) - 1, {});
    // The top levels serially, then the subtrees in parallel (disjoint ranges, so the
    // result does not depend on the schedule).
    const int split_depth = std::min(depth, 6);
    std::vector<std::array<int, 3>> roots; // node, lo, hi
    build(points, 0, 0, count, 0, split_depth, roots);
    Kokkos::parallel_for(
        "fill_kdtree_build", Kokkos::RangePolicy<HostSpace>(0, static_cast<int>(roots.size())), [&](const int t) {
          std::vector<std::array<int, 3>> unused;
          build(points, roots[t][0], roots[t][1], roots[t][2], 0, std::numeric_limits<int>::max(), unused);
        });
    Kokkos::fence();
    coords_.resize(order_.size());
    for (std::size_t t = 0; t < order_.size(); ++t)
      coords_[t] = points[order_[t]];
  }

  // `hint`: a point index (or -1) whose distance seeds the search bound; the result is
  // the same with any hint.
  int nearest(const std::array<double, 3>& q, int hint = -1) const {
    const int count = static_cast<int>(order_.size());
    if (count == 0) return -1;
    struct Entry {
      int node, lo, hi;
      double d2;
    };
    Entry stack[128];
    int top = 0;
    stack[top++] = Entry{0, 0, count, box_distance2(0, q)};
    double best_d2 = std::numeric_limits<double>::infinity();
    int best = std::numeric_limits<int>::max();
    if (hint >= 0) {
      const std::array<double, 3>& h = (*points_)[hint];
      const double dx = q[0] - h[0], dy = q[1] - h[1], dz = q[2] - h[2];
      best_d2 = dx * dx + dy * dy + dz * dz;
      best = hint;
    }
    while (top > 0) {
      const Entry e = stack[--top];
      if (e.d2 > best_d2) continue;
      if (e.hi - e.lo <= kLeaf) {
        for (int t = e.lo; t < e.hi; ++t) {
          const double dx = q[0] - coords_[t][0], dy = q[1] - coords_[t][1], dz = q[2] - coords_[t][2];
          const double d2 = dx * dx + dy * dy + dz * dz;
          if (d2 < best_d2 || (d2 == best_d2 && order_[t] < best)) {
            best_d2 = d2;
            best = order_[t];
          }
        }
        continue;
      }
      const int mid = e.lo + (e.hi - e.lo) / 2;
      const int left = 2 * e.node + 1, right = 2 * e.node + 2;
      const double dl = box_distance2(left, q), dr = box_distance2(right, q);
      // The nearer child is popped first.
      if (dl <= dr) {
        stack[top++] = Entry{right, mid, e.hi, dr};
        stack[top++] = Entry{left, e.lo, mid, dl};
      } else {
        stack[top++] = Entry{left, e.lo, mid, dl};
        stack[top++] = Entry{right, mid, e.hi, dr};
      }
    }
    return best == std::numeric_limits<int>::max() ? -1 : best; // -1: a non-finite query
  }

private:
  void build(const std::vector<std::array<double, 3>>& points, int node, int lo, int hi, int depth, int stop_depth,
             std::vector<std::array<int, 3>>& roots) {
    if (depth == stop_depth && hi - lo > kLeaf) {
      roots.push_back({node, lo, hi});
      return;
    }
    std::array<double, 6> b{{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                             std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                             -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}};
    for (int t = lo; t < hi; ++t)
      for (int a = 0; a < 3; ++a) {
        b[a] = std::min(b[a], points[order_[t]][a]);
        b[3 + a] = std::max(b[3 + a], points[order_[t]][a]);
      }
    box_[node] = b;
    if (hi - lo <= kLeaf) return;
    int axis = 0;
    for (int a = 1; a < 3; ++a)
      if (b[3 + a] - b[a] > b[3 + axis] - b[axis]) axis = a;
    const int mid = lo + (hi - lo) / 2;
    std::nth_element(order_.begin() + lo, order_.begin() + mid, order_.begin() + hi, [&](int u, int v) {
      return points[u][axis] < points[v][axis] || (points[u][axis] == points[v][axis] && u < v);
    });
    build(points, 2 * node + 1, lo, mid, depth + 1, stop_depth, roots);
    build(points, 2 * node + 2, mid, hi, depth + 1, stop_depth, roots);
  }

  double box_distance2(int node, const std::array<double, 3>& q) const {
    const std::array<double, 6>& b = box_[node];
    double d2 = 0;
    for (int a = 0; a < 3; ++a) {
      const double d = q[a] < b[a] ? b[a] - q[a] : (q[a] > b[3 + a] ? q[a] - b[3 + a] : 0.0);
      d2 += d * d;
    }
    return d2;
  }

  const std::vector<std::array<double, 3>>* points_; // the input, by original index
  std::vector<int> order_;                           // point indices in tree order
  std::vector<std::array<double, 3>> coords_;        // their coordinates, same order
  std::vector<std::array<double, 6>> box_;           // per node: min xyz, max xyz
};

std::vector<int> nearest_indices(const std::vector<std::array<double, 3>>& points, const std::vector<char>& valid,
                                 const std::vector<std::array<double, 3>>& queries) {
  std::vector<int> result(queries.size(), -1);
  const KdTree tree(points, valid);
  // Chunks of consecutive queries (new particles come in cell order), each seeded with
  // the previous query's answer.
  constexpr std::size_t chunk = 64;
  const std::size_t chunks = (queries.size() + chunk - 1) / chunk;
  Kokkos::parallel_for("fill_nearest",
                       Kokkos::RangePolicy<HostSpace, Kokkos::Schedule<Kokkos::Dynamic>>(0, chunks),
                       [&](const std::size_t c) {
                         int hint = -1;
                         for (std::size_t q = c * chunk; q < std::min(queries.size(), (c + 1) * chunk); ++q)
                           hint = result[q] = tree.nearest(queries[q], hint);
                       });
  Kokkos::fence();
  return result;
}

// ---------------------------------------------------------------------------------------
// Cells: linear index c = (i n + j) n + k.

struct CellClassifier {
  DeviceView<const u8*> state, flags;
  DeviceView<const int*> count;
  int n = 0, per_cell = 1;
  u8 required = 0;         // direction bits that must all be set
  bool parity = true;      // a ray direction is given
  int clip[3] = {0, 0, 0}; // cells with index < clip[a] on every axis may receive particles

  KOKKOS_INLINE_FUNCTION bool inside(i64 c) const {
    const i64 nn = static_cast<i64>(n) * n;
    return c / nn < clip[0] && (c / n) % n < clip[1] && c % n < clip[2];
  }
  // Step 2: particles a surface cell receives.
  KOKKOS_INLINE_FUNCTION int surface(i64 c) const {
    return (state(c) & kRawDense) && count(c) < per_cell && inside(c) ? per_cell - count(c) : 0;
  }
  // Step 4: particles an interior cell receives. A raw-dense cell holds per_cell
  // particles after step 2 (or more centres), so it is never a candidate.
  KOKKOS_INLINE_FUNCTION int interior(i64 c) const {
    if (count(c) != 0 || (state(c) & kRawDense)) return 0;
    const u8 f = flags(c);
    if ((f & required) != required) return 0;
    if (parity && !(f & kParityOdd)) return 0;
    return inside(c) ? per_cell : 0;
  }
};

struct Placer {
  using value_type = i64;
  CellClassifier cls;
  DeviceView<double* [3]> out;
  i64 base = 0, kept = 0;
  int phase = 0;
  u64 seed = 0;
  double dx = 0, origin[3] = {0, 0, 0};

  KOKKOS_INLINE_FUNCTION void operator()(const i64 c, i64& update, const bool final) const {
    const int cnt = phase == 0 ? cls.surface(c) : cls.interior(c);
    if (final && cnt > 0) {
      const i64 n = cls.n;
      const i64 idx[3] = {c / (n * n), (c / n) % n, c % n};
      for (int s = 0; s < cnt; ++s) {
        const i64 p = base + update + s;
        if (p >= kept) break;
        for (int a = 0; a < 3; ++a)
          out(p, a) =
              origin[a] + (static_cast<double>(idx[a]) + hash_uniform(seed, static_cast<u64>(c), s, a)) * dx;
      }
    }
    update += cnt;
  }
};

// ---------------------------------------------------------------------------------------
// Direction hits and ray parity by line sweeps. A family of lines: cell(w, m, l) =
// base(w) + m * stride + l, m the position along the axis, l one of `lanes` contiguous
// lines processed together.

void sweep_axis(int axis, int n, int ray_dir, const DeviceView<u8*>& state, const DeviceView<u8*>& flags) {
  const i64 nn = static_cast<i64>(n) * n;
  const i64 stride = axis == 0 ? nn : (axis == 1 ? n : 1);
  const int lanes = axis == 2 ? 1 : n;
  const i64 work = axis == 2 ? nn : n;
  const bool parity_here = ray_dir >= 0 && ray_dir / 2 == axis;
  const bool plus_ray = ray_dir % 2 == 0;
  const u8 plus_bit = static_cast<u8>(1u << (2 * axis)), minus_bit = static_cast<u8>(1u << (2 * axis + 1));
  Kokkos::parallel_for(
      "fill_sweep", CellPolicy(0, work), KOKKOS_LAMBDA(const i64 w) {
        const i64 base = axis == 0 ? w * n : (axis == 1 ? w * nn : w * n);
        bool seen[kMaxFillingGrid], odd[kMaxFillingGrid], neighbour_dense[kMaxFillingGrid];
        // Walk towards -axis: what lies beyond in +axis; parity of a +axis ray.
        for (int l = 0; l < lanes; ++l)
          seen[l] = odd[l] = neighbour_dense[l] = false;
        for (int m = n - 1; m >= 0; --m)
          for (int l = 0; l < lanes; ++l) {
            const i64 c = base + m * stride + l;
            const bool sd = state(c) & kSearchDense;
            u8 f = seen[l] ? plus_bit : 0;
            // PhysGaussian's walk starts in state "outside", so a dense first cell counts
            // as an entry even when the start cell is dense itself.
            if (parity_here && plus_ray && (odd[l] != (sd && neighbour_dense[l]))) f |= kParityOdd;
            flags(c) |= f;
            seen[l] = seen[l] || sd;
            if (m >= 1) odd[l] = odd[l] != (sd && !(state(c - stride) & kSearchDense));
            neighbour_dense[l] = sd;
          }
        // Walk towards +axis: what lies beyond in -axis; parity of a -axis ray.
        for (int l = 0; l < lanes; ++l)
          seen[l] = odd[l] = neighbour_dense[l] = false;
        for (int m = 0; m < n; ++m)
          for (int l = 0; l < lanes; ++l) {
            const i64 c = base + m * stride + l;
            const bool sd = state(c) & kSearchDense;
            u8 f = seen[l] ? minus_bit : 0;
            if (parity_here && !plus_ray && (odd[l] != (sd && neighbour_dense[l]))) f |= kParityOdd;
            flags(c) |= f;
            seen[l] = seen[l] || sd;
            if (m + 1 < n) odd[l] = odd[l] != (sd && !(state(c + stride) & kSearchDense));
            neighbour_dense[l] = sd;
          }
      });
}

// ---------------------------------------------------------------------------------------
// mcubes.smooth(method="constrained") on the binarised density (state & kTouched).

// Squared Euclidean distance (in cells) of every cell to the nearest cell whose
// touched-bit equals `feature_touched`; kInfDistance where there is none.
void squared_distance_transform(int n, const DeviceView<u8*>& state, bool feature_touched,
                                const DeviceView<int*>& dist) {
  const i64 nn = static_cast<i64>(n) * n;
  // Along z: distance to the nearest feature on the line.
  Kokkos::parallel_for(
      "fill_edt_z", CellPolicy(0, nn), KOKKOS_LAMBDA(const i64 line) {
        const i64 base = line * n;
        int last = -kInfDistance;
        for (int k = 0; k < n; ++k) {
          if (bool(state(base + k) & kTouched) == feature_touched) last = k;
          dist(base + k) = last == -kInfDistance ? kInfDistance : (k - last) * (k - last);
        }
        last = kInfDistance;
        for (int k = n - 1; k >= 0; --k) {
          if (bool(state(base + k) & kTouched) == feature_touched) last = k;
          if (last != kInfDistance) {
            const int d = (last - k) * (last - k);
            if (d < dist(base + k)) dist(base + k) = d;
          }
        }
      });
  // Along y, then x: the lower envelope of parabolas (Felzenszwalb & Huttenlocher).
  for (int axis = 1; axis >= 0; --axis) {
    const i64 stride = axis == 0 ? nn : n;
    Kokkos::parallel_for(
        "fill_edt", CellPolicy(0, nn), KOKKOS_LAMBDA(const i64 line) {
          // Lines along y: (i, k) with base i n^2 + k; along x: (j, k) with base j n + k.
          const i64 base = axis == 1 ? (line / n) * nn + line % n : line;
          int f[kMaxFillingGrid], v[kMaxFillingGrid];
          double z[kMaxFillingGrid + 1];
          for (int m = 0; m < n; ++m)
            f[m] = dist(base + m * stride);
          int top = -1;
          for (int q = 0; q < n; ++q) {
            if (f[q] >= kInfDistance) continue;
            if (top < 0) {
              top = 0;
              v[0] = q;
              z[0] = -1e300;
              z[1] = 1e300;
              continue;
            }
            while (true) {
              const int p = v[top];
              const double s =
                  ((static_cast<double>(f[q]) + double(q) * q) - (static_cast<double>(f[p]) + double(p) * p)) /
                  (2.0 * (q - p));
              if (s <= z[top] && top > 0) {
                --top;
                continue;
              }
              if (s <= z[top]) { // top == 0 and z[0] = -inf: cannot happen, kept for safety
                v[0] = q;
                z[1] = 1e300;
                break;
              }
              ++top;
              v[top] = q;
              z[top] = s;
              z[top + 1] = 1e300;
              break;
            }
          }
          if (top < 0) {
            for (int m = 0; m < n; ++m)
              dist(base + m * stride) = kInfDistance;
            return;
          }
          int j = 0;
          for (int q = 0; q < n; ++q) {
            while (z[j + 1] < q)
              ++j;
            const double d = double(q - v[j]) * (q - v[j]) + f[v[j]];
            dist(base + q * stride) = d >= kInfDistance ? kInfDistance : static_cast<int>(d);
          }
        });
  }
}

KOKKOS_INLINE_FUNCTION double signed_distance(bool touched, int to_untouched, int to_touched) {
  // scipy's distance_transform_edt with PyMCubes' +-0.5 offsets.
  if (touched) return to_untouched >= kInfDistance ? 1e9 : kmath::sqrt(double(to_untouched)) - 0.5;
  return to_touched >= kInfDistance ? -1e9 : -kmath::sqrt(double(to_touched)) + 0.5;
}

// One constrained Jacobi step of PyMCubes' smooth_constrained on the band variables:
// y = F x (per variable and axis, the second difference with a missing neighbour
// replaced by the variable itself), then x <- clamp(x - (F^T y) / (2 diag(F^T F))).
struct SmoothBand {
  DeviceView<int* [6]> neighbour;
  DeviceView<double*> x, lower, upper, diag;
  DeviceView<double* [3]> y;

  // Stores y for variable b; returns its part of the energy |F x|^2 / 2.
  KOKKOS_INLINE_FUNCTION double second_differences(i64 b) const {
    double e = 0;
    for (int a = 0; a < 3; ++a) {
      const int lo = neighbour(b, 2 * a), hi = neighbour(b, 2 * a + 1);
      const double r = (lo >= 0 ? x(lo) : x(b)) - 2.0 * x(b) + (hi >= 0 ? x(hi) : x(b));
      y(b, a) = r;
      e += 0.5 * r * r;
    }
    return e;
  }
  KOKKOS_INLINE_FUNCTION void update(i64 b) const {
    if (!(diag(b) > 0)) return;
    double qx = 0;
    for (int a = 0; a < 3; ++a) {
      const int lo = neighbour(b, 2 * a), hi = neighbour(b, 2 * a + 1);
      const int present = (lo >= 0) + (hi >= 0);
      qx += (-2.0 + (2 - present)) * y(b, a);
      if (lo >= 0) qx += y(lo, a);
      if (hi >= 0) qx += y(hi, a);
    }
    double v = x(b) - 0.5 * qx / diag(b);
    v = v < lower(b) ? lower(b) : v;
    v = v > upper(b) ? upper(b) : v;
    x(b) = v;
  }
  // PyMCubes' stopping rule: every 10 iterations, stop when the energy fell by less
  // than 1 - (1 - 1e-6)^10 relative to 10 iterations before. `energy` is that of the
  // iterate after `it` updates.
  KOKKOS_INLINE_FUNCTION static bool stop(int it, double energy, double& energy_before) {
    if (it % 10 != 0) return false;
    if (it > 0) {
      if (!(energy_before > 0)) return true; // F x = 0: a fixed point
      if ((energy_before - energy) / energy_before < kSmoothStopTolerance) return true;
    }
    energy_before = energy;
    return false;
  }
};

// Rewrites the kSearchDense bit of every cell from the smoothed signed distance.
// Returns the number of Jacobi iterations done.
int smooth_search_field(int n, double threshold, int max_iterations, const DeviceView<u8*>& state) {
  const i64 ncell = static_cast<i64>(n) * n * n, nn = static_cast<i64>(n) * n;
  DeviceView<int*> to_untouched("fill_edt_a", ncell), to_touched("fill_edt_b", ncell);
  squared_distance_transform(n, state, false, to_untouched);
  squared_distance_transform(n, state, true, to_touched);

  // Outside the band the value is the signed distance itself.
  i64 band_count = 0;
  Kokkos::parallel_reduce(
      "fill_smooth_outside", CellPolicy(0, ncell),
      KOKKOS_LAMBDA(const i64 c, i64& in_band) {
        const double d = signed_distance(state(c) & kTouched, to_untouched(c), to_touched(c));
        if (kmath::fabs(d) <= kSmoothBand) {
          ++in_band;
          return;
        }
        state(c) = d > threshold ? (state(c) | kSearchDense) : (state(c) & ~kSearchDense);
      },
      band_count);
  if (band_count == 0) return 0;

  DeviceView<i64*> band_cell("fill_band_cell", band_count);
  DeviceView<double*> x("fill_band_x", band_count), lower("fill_band_lower", band_count),
      upper("fill_band_upper", band_count), diag("fill_band_diag", band_count);
  Kokkos::parallel_scan(
      "fill_smooth_band", CellPolicy(0, ncell), KOKKOS_LAMBDA(const i64 c, i64& offset, const bool final) {
        const double d = signed_distance(state(c) & kTouched, to_untouched(c), to_touched(c));
        if (kmath::fabs(d) > kSmoothBand) return;
        if (final) {
          band_cell(offset) = c;
          x(offset) = d;
          // PyMCubes: inside cells stay >= their distance (>= 0 next to the interface),
          // outside cells <= theirs (<= 0 next to it).
          const double inf = 1e300;
          lower(offset) = d > 0 ? (d < 1 ? 0.0 : d) : -inf;
          upper(offset) = d < 0 ? (d > -1 ? 0.0 : d) : inf;
        }
        ++offset;
      });
  // Band index per cell, reusing the first distance array.
  DeviceView<int*> band_index = to_untouched;
  to_touched = DeviceView<int*>();
  Kokkos::deep_copy(band_index, -1);
  Kokkos::parallel_for(
      "fill_band_index", CellPolicy(0, band_count),
      KOKKOS_LAMBDA(const i64 b) { band_index(band_cell(b)) = static_cast<int>(b); });
  DeviceView<int* [6]> neighbour("fill_band_neighbour", band_count);
  Kokkos::parallel_for(
      "fill_band_neighbours", CellPolicy(0, band_count), KOKKOS_LAMBDA(const i64 b) {
        const i64 c = band_cell(b);
        const i64 idx[3] = {c / nn, (c / n) % n, c % n};
        const i64 stride[3] = {nn, n, 1};
        double dg = 0;
        for (int a = 0; a < 3; ++a) {
          const int lo = idx[a] > 0 ? band_index(c - stride[a]) : -1;
          const int hi = idx[a] < n - 1 ? band_index(c + stride[a]) : -1;
          neighbour(b, 2 * a) = lo;
          neighbour(b, 2 * a + 1) = hi;
          // Row of the second difference along a: -2 at b, +1 at each neighbour in the
          // band, a missing neighbour replaced by b itself.
          const int present = (lo >= 0) + (hi >= 0);
          const double own = -2.0 + (2 - present);
          dg += own * own + present;
        }
        diag(b) = dg;
      });

  // Constrained weighted Jacobi (weight 1/2) on E = |F x|^2 / 2, F the second differences.
  SmoothBand band{neighbour, x, lower, upper, diag, DeviceView<double* [3]>("fill_band_fx", band_count)};
  int iterations = 0;
  if (band_count <= kSerialBand) {
    // A small band: all iterations in one kernel on one thread (the launches and
    // barriers of 2 x 500 tiny kernels cost more than the work).
    DeviceView<int*> done("fill_smooth_iterations", 1);
    Kokkos::parallel_for(
        "fill_smooth_serial", CellPolicy(0, 1), KOKKOS_LAMBDA(const i64) {
          double energy_before = 0;
          int it = 0;
          for (; it < max_iterations; ++it) {
            double energy = 0;
            for (i64 b = 0; b < band_count; ++b)
              energy += band.second_differences(b);
            if (band.stop(it, energy, energy_before)) break;
            for (i64 b = 0; b < band_count; ++b)
              band.update(b);
          }
          done(0) = it;
        });
    auto host = Kokkos::create_mirror_view(done);
    Kokkos::deep_copy(host, done);
    iterations = host(0);
  } else {
    double energy_before = 0;
    for (; iterations < max_iterations; ++iterations) {
      double energy = 0; // only needed at the checks, every 10 iterations
      if (iterations % 10 == 0)
        Kokkos::parallel_reduce(
            "fill_smooth_fx", CellPolicy(0, band_count),
            KOKKOS_LAMBDA(const i64 b, double& e) { e += band.second_differences(b); }, energy);
      else
        Kokkos::parallel_for(
            "fill_smooth_fx", CellPolicy(0, band_count),
            KOKKOS_LAMBDA(const i64 b) { band.second_differences(b); });
      if (band.stop(iterations, energy, energy_before)) break;
      Kokkos::parallel_for(
          "fill_smooth_update", CellPolicy(0, band_count), KOKKOS_LAMBDA(const i64 b) { band.update(b); });
    }
  }
  Kokkos::parallel_for(
      "fill_smooth_apply", CellPolicy(0, band_count), KOKKOS_LAMBDA(const i64 b) {
        const i64 c = band_cell(b);
        state(c) = x(b) > threshold ? (state(c) | kSearchDense) : (state(c) & ~kSearchDense);
      });
  Kokkos::fence();
  return iterations;
}

bool finite_all(const double* v, int count) {
  for (int i = 0; i < count; ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

} // namespace

void validate_filling_settings(const ParticleFillingSettings& s, double grid_lim) {
  if (!(grid_lim > 0) || !std::isfinite(grid_lim))
    invalid("grid_lim", "must be a finite number > 0, got " + str(grid_lim));
  if (s.n_grid < 1 || s.n_grid > kMaxFillingGrid)
    invalid("n_grid", "must be in [1, " + std::to_string(kMaxFillingGrid) + "], got " + std::to_string(s.n_grid));
  if (!(s.density_threshold >= 0) || !std::isfinite(s.density_threshold))
    invalid("density_threshold", "must be a finite number >= 0, got " + str(s.density_threshold));
  if (!(s.search_threshold >= 0) || !std::isfinite(s.search_threshold))
    invalid("search_threshold", "must be a finite number >= 0, got " + str(s.search_threshold));
  const char* directions = " must be -1 (none) or 0..5 (+x, -x, +y, -y, +z, -z), got ";
  if (s.search_exclude_direction < -1 || s.search_exclude_direction > 5)
    invalid("search_exclude_direction", directions + std::to_string(s.search_exclude_direction));
  if (s.ray_cast_direction < -1 || s.ray_cast_direction > 5)
    invalid("ray_cast_direction", directions + std::to_string(s.ray_cast_direction));
  if (s.max_particles_per_cell < 1 || s.max_particles_per_cell > kMaxParticlesPerCell)
    invalid("max_particles_per_cell", "must be in [1, " + std::to_string(kMaxParticlesPerCell) + "], got " +
                                          std::to_string(s.max_particles_per_cell));
  if (s.max_particles_num < 0)
    invalid("max_particles_num", "must be >= 0, got " + std::to_string(s.max_particles_num));
  if (s.has_boundary) {
    static const char* axis_name[3] = {"x", "y", "z"};
    for (int a = 0; a < 3; ++a) {
      const double lo = s.boundary[2 * a], hi = s.boundary[2 * a + 1];
      if (!std::isfinite(lo) || !std::isfinite(hi))
        invalid("boundary", std::string("non-finite bound on ") + axis_name[a]);
      if (!(lo < hi))
        invalid("boundary", std::string("empty or inverted box on ") + axis_name[a] + ": [" + str(lo) + ", " +
                                str(hi) + "] (the order is [xmin, xmax, ymin, ymax, zmin, zmax])");
    }
  }
}

std::vector<int> nearest_point_indices(const std::vector<std::array<double, 3>>& points,
                                       const std::vector<std::array<double, 3>>& queries) {
  std::vector<char> valid(points.size());
  for (std::size_t i = 0; i < points.size(); ++i)
    valid[i] = finite_all(points[i].data(), 3);
  return nearest_indices(points, valid, queries);
}

FillingResult fill_particles(const ParticleFillingSettings& settings, double grid_lim,
                             const std::vector<std::array<double, 3>>& position,
                             const std::vector<std::array<double, 9>>& covariance,
                             const std::vector<double>& opacity, unsigned seed, const FillingLimits& limits) {
  validate_filling_settings(settings, grid_lim);
  if (!(limits.sigma_floor_cells >= 0) || !std::isfinite(limits.sigma_floor_cells))
    throw std::invalid_argument("FillingLimits.sigma_floor_cells must be a finite number >= 0");
  if (limits.max_support_cells < 1 || limits.max_support_cells > kMaxSupportCells)
    throw std::invalid_argument("FillingLimits.max_support_cells must be in [1, " +
                                std::to_string(kMaxSupportCells) + "]");
  if (!(limits.max_splat_evaluations > 0))
    throw std::invalid_argument("FillingLimits.max_splat_evaluations must be > 0");
  if (limits.smooth_max_iterations < 0)
    throw std::invalid_argument("FillingLimits.smooth_max_iterations must be >= 0");
  if (covariance.size() != position.size() || opacity.size() != position.size())
    throw std::invalid_argument("fill_particles: " + std::to_string(position.size()) + " positions, " +
                                std::to_string(covariance.size()) + " covariances and " +
                                std::to_string(opacity.size()) + " opacities; the counts must agree");

  Kokkos::Timer total_timer, timer;
  FillingResult result;
  const int n = settings.n_grid;
  const i64 nn = static_cast<i64>(n) * n, ncell = nn * n;
  result.n_grid = n;
  std::array<double, 3> extent{grid_lim, grid_lim, grid_lim};
  if (settings.has_boundary) {
    double largest = 0;
    for (int a = 0; a < 3; ++a) {
      result.origin[a] = settings.boundary[2 * a];
      extent[a] = settings.boundary[2 * a + 1] - settings.boundary[2 * a];
      largest = std::max(largest, extent[a]);
    }
    result.dx = largest / n;
  } else {
    result.dx = grid_lim / n;
  }
  const double dx = result.dx, inv_dx = 1.0 / dx;
  const std::array<double, 3> origin = result.origin;

  // Host selection: finite Gaussians (all are candidates for the nearest-Gaussian
  // lookup) and, of those, the ones inside the boundary (they make the density).
  const std::size_t total = position.size();
  std::vector<char> valid(total, 0);
  std::vector<int> used;
  used.reserve(total);
  for (std::size_t g = 0; g < total; ++g) {
    if (!finite_all(position[g].data(), 3) || !finite_all(covariance[g].data(), 9) || !std::isfinite(opacity[g])) {
      ++result.gaussians_skipped;
      continue;
    }
    if (opacity[g] < 0 || opacity[g] > 1)
      throw std::invalid_argument("fill_particles: opacity[" + std::to_string(g) + "] = " + str(opacity[g]) +
                                  " is outside [0, 1] (it must be after the sigmoid)");
    valid[g] = 1;
    bool inside = true;
    if (settings.has_boundary)
      for (int a = 0; a < 3; ++a)
        inside =
            inside && position[g][a] > settings.boundary[2 * a] && position[g][a] < settings.boundary[2 * a + 1];
    if (inside) used.push_back(static_cast<int>(g));
  }
  if (result.gaussians_skipped > 0)
    result.warnings.push_back(std::to_string(result.gaussians_skipped) +
                              " Gaussian(s) with a non-finite position, covariance or opacity were skipped");
  const i64 m = static_cast<i64>(used.size());
  result.gaussians_used = m;

  DeviceView<double* [3]> gpos("fill_gpos", m);
  DeviceView<double* [9]> gcov("fill_gcov", m);
  DeviceView<double*> gop("fill_gop", m);
  {
    auto hpos = Kokkos::create_mirror_view(gpos);
    auto hcov = Kokkos::create_mirror_view(gcov);
    auto hop = Kokkos::create_mirror_view(gop);
    for (i64 u = 0; u < m; ++u) {
      const int g = used[u];
      for (int a = 0; a < 3; ++a)
        hpos(u, a) = position[g][a] - origin[a];
      for (int e = 0; e < 9; ++e)
        hcov(u, e) = covariance[g][e];
      hop(u) = opacity[g];
    }
    Kokkos::deep_copy(gpos, hpos);
    Kokkos::deep_copy(gcov, hcov);
    Kokkos::deep_copy(gop, hop);
  }

  // Inverse covariances with floored eigenvalues, and the unbounded support radii.
  DeviceView<double* [6]> ginv("fill_ginv", m);
  DeviceView<int*> gradius("fill_gradius", m);
  const double variance_floor =
      std::max(kPhysGaussianVarianceFloor, (limits.sigma_floor_cells * dx) * (limits.sigma_floor_cells * dx));
  Kokkos::parallel_for(
      "fill_prepare", CellPolicy(0, m), KOKKOS_LAMBDA(const i64 g) {
        Mat3 s;
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c)
            s.m[r][c] = 0.5 * (gcov(g, 3 * r + c) + gcov(g, 3 * c + r));
        Vec3 lambda;
        Mat3 v;
        symmetric_eigen(s, lambda, v);
        double inv_l[3], largest = 0;
        for (int a = 0; a < 3; ++a) {
          const double l = lambda[a] > variance_floor ? lambda[a] : variance_floor;
          inv_l[a] = 1.0 / l;
          largest = l > largest ? l : largest;
        }
        const int entry[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};
        for (int e = 0; e < 6; ++e) {
          const int r = entry[e][0], c = entry[e][1];
          ginv(g, e) = v.m[r][0] * inv_l[0] * v.m[c][0] + v.m[r][1] * inv_l[1] * v.m[c][1] +
                       v.m[r][2] * inv_l[2] * v.m[c][2];
        }
        const double cells = kmath::ceil(kmath::sqrt(largest) * inv_dx);
        gradius(g) = cells < 1 ? 1 : (cells > 1e6 ? 1000000 : static_cast<int>(cells));
      });

  // The support cap: limits.max_support_cells, lowered until the splat fits the budget.
  int cap = 1;
  Kokkos::parallel_reduce(
      "fill_radius_max", CellPolicy(0, m),
      KOKKOS_LAMBDA(const i64 g, int& r) { r = gradius(g) > r ? gradius(g) : r; }, Kokkos::Max<int>(cap));
  cap = std::max(1, std::min(cap, limits.max_support_cells));
  auto splat_work = [&](int radius_cap) {
    double work = 0;
    Kokkos::parallel_reduce(
        "fill_work", CellPolicy(0, m),
        KOKKOS_LAMBDA(const i64 g, double& w) {
          const i64 ci[3] = {cell_of(gpos(g, 0), inv_dx), cell_of(gpos(g, 1), inv_dx),
                             cell_of(gpos(g, 2), inv_dx)};
          w += box_corners(ci, gradius(g) < radius_cap ? gradius(g) : radius_cap, n);
        },
        work);
    return work;
  };
  double work = splat_work(cap);
  while (cap > 1 && work > limits.max_splat_evaluations)
    work = splat_work(--cap);
  result.support_cap_cells = cap;
  result.splat_evaluations = work;
  {
    i64 capped = 0;
    const int radius_cap = cap;
    Kokkos::parallel_reduce(
        "fill_capped", CellPolicy(0, m), KOKKOS_LAMBDA(const i64 g, i64& k) { k += gradius(g) > radius_cap; },
        capped);
    result.support_capped_gaussians = capped;
    if (capped > 0)
      result.warnings.push_back(
          "the density support of " + std::to_string(capped) + " Gaussian(s) was capped at " +
          std::to_string(cap) +
          " filling cell(s) (PhysGaussian: one standard deviation of the largest axis, unbounded)" +
          (cap < limits.max_support_cells ? "; the cap was lowered to fit max_splat_evaluations" : ""));
  }
  Kokkos::fence();
  result.seconds.prepare = timer.seconds();
  timer.reset();

  // Step 1: density (fixed point) and centre counts.
  DeviceView<i64*> density("fill_density", ncell);
  DeviceView<int*> count("fill_count", ncell);
  {
    const int radius_cap = cap;
    Kokkos::parallel_for(
        "fill_splat", CellPolicy(0, m), KOKKOS_LAMBDA(const i64 g) {
          const double p[3] = {gpos(g, 0), gpos(g, 1), gpos(g, 2)};
          const i64 ci[3] = {cell_of(p[0], inv_dx), cell_of(p[1], inv_dx), cell_of(p[2], inv_dx)};
          if (ci[0] >= 0 && ci[0] < n && ci[1] >= 0 && ci[1] < n && ci[2] >= 0 && ci[2] < n)
            Kokkos::atomic_add(&count((ci[0] * n + ci[1]) * n + ci[2]), 1);
          const int r = gradius(g) < radius_cap ? gradius(g) : radius_cap;
          i64 lo[3], ncorner[3];
          for (int a = 0; a < 3; ++a) {
            lo[a] = ci[a] - r < 0 ? 0 : ci[a] - r;
            const i64 hi = ci[a] + r > n - 1 ? n - 1 : ci[a] + r;
            if (lo[a] > hi) return;
            ncorner[a] = hi - lo[a] + 2;
          }
          const double a00 = ginv(g, 0), a01 = ginv(g, 1), a02 = ginv(g, 2), a11 = ginv(g, 3), a12 = ginv(g, 4),
                       a22 = ginv(g, 5);
          double corner[kCorners * kCorners * kCorners];
          for (i64 u = 0; u < ncorner[0]; ++u) {
            const double d0 = p[0] - (lo[0] + u) * dx;
            for (i64 v = 0; v < ncorner[1]; ++v) {
              const double d1 = p[1] - (lo[1] + v) * dx;
              const double part = a00 * d0 * d0 + 2.0 * a01 * d0 * d1 + a11 * d1 * d1;
              double* row = corner + (u * ncorner[1] + v) * ncorner[2];
              for (i64 w = 0; w < ncorner[2]; ++w) {
                const double d2 = p[2] - (lo[2] + w) * dx;
                const double q = part + 2.0 * (a02 * d0 + a12 * d1) * d2 + a22 * d2 * d2;
                row[w] = kmath::exp(-0.5 * q);
              }
            }
          }
          const double weight = gop(g) * (kFixedScale / 8.0);
          const i64 s1 = ncorner[2], s0 = ncorner[1] * ncorner[2];
          for (i64 u = 0; u + 1 < ncorner[0]; ++u)
            for (i64 v = 0; v + 1 < ncorner[1]; ++v)
              for (i64 w = 0; w + 1 < ncorner[2]; ++w) {
                const double* c0 = corner + u * s0 + v * s1 + w;
                const double sum =
                    c0[0] + c0[1] + c0[s1] + c0[s1 + 1] + c0[s0] + c0[s0 + 1] + c0[s0 + s1] + c0[s0 + s1 + 1];
                // A contribution that PhysGaussian's float32 keeps (>= FLT_MIN) counts at
                // least one unit, so "density > 0" binarises as there (mcubes.smooth).
                const double amount = weight * sum;
                const i64 fixed = amount >= kTouchFloor ? static_cast<i64>(amount + 0.5) + (amount < 0.5) : 0;
                if (fixed > 0) Kokkos::atomic_add(&density(((lo[0] + u) * n + lo[1] + v) * n + lo[2] + w), fixed);
              }
        });
  }
  DeviceView<u8*> state("fill_state", ncell);
  {
    const double search_thr = settings.search_threshold, density_thr = settings.density_threshold;
    i64 dense = 0;
    Kokkos::parallel_reduce(
        "fill_state", CellPolicy(0, ncell),
        KOKKOS_LAMBDA(const i64 c, i64& k) {
          const double d = static_cast<double>(density(c)) * (1.0 / kFixedScale);
          const u8 s = static_cast<u8>((d > search_thr ? kSearchDense : 0) | (d > density_thr ? kRawDense : 0) |
                                       (density(c) > 0 ? kTouched : 0));
          state(c) = s;
          k += (s & kRawDense) != 0;
        },
        dense);
    result.dense_cells = dense;
  }
  density = DeviceView<i64*>();
  Kokkos::fence();
  result.seconds.splat = timer.seconds();
  timer.reset();

  // Step 3.
  if (settings.smooth)
    result.smooth_iterations =
        smooth_search_field(n, settings.search_threshold, limits.smooth_max_iterations, state);
  Kokkos::fence();
  result.seconds.smooth = timer.seconds();
  timer.reset();

  // Step 4: hits and parity.
  DeviceView<u8*> flags("fill_flags", ncell);
  for (int axis = 0; axis < 3; ++axis)
    sweep_axis(axis, n, settings.ray_cast_direction, state, flags);
  Kokkos::fence();
  result.seconds.ray_cast = timer.seconds();
  timer.reset();

  // Steps 2 and 4: count, cap, place.
  CellClassifier cls;
  cls.state = state;
  cls.flags = flags;
  cls.count = count;
  cls.n = n;
  cls.per_cell = settings.max_particles_per_cell;
  cls.required = 0x3f;
  if (settings.search_exclude_direction >= 0)
    cls.required = static_cast<u8>(cls.required & ~(1u << settings.search_exclude_direction));
  cls.parity = settings.ray_cast_direction >= 0;
  for (int a = 0; a < 3; ++a) {
    // Cells whose centre (i + 1/2) dx lies inside the boundary box.
    int limit = n;
    if (settings.has_boundary)
      while (limit > 0 && (limit - 0.5) * dx > extent[a] * (1 + 1e-12))
        --limit;
    cls.clip[a] = limit;
  }
  {
    i64 sc = 0, sp = 0, ic = 0, ip = 0;
    Kokkos::parallel_reduce(
        "fill_count_new", CellPolicy(0, ncell),
        KOKKOS_LAMBDA(const i64 c, i64& a_sc, i64& a_sp, i64& a_ic, i64& a_ip) {
          const int s = cls.surface(c);
          if (s > 0) {
            ++a_sc;
            a_sp += s;
          }
          const int i = cls.interior(c);
          if (i > 0) {
            ++a_ic;
            a_ip += i;
          }
        },
        sc, sp, ic, ip);
    result.surface_cells = sc;
    result.surface_particles = sp;
    result.interior_cells = ic;
    result.interior_particles = ip;
  }
  const i64 wanted = result.surface_particles + result.interior_particles;
  const i64 kept = std::min<i64>(wanted, settings.max_particles_num);
  result.truncated_particles = wanted - kept;
  if (result.truncated_particles > 0)
    result.warnings.push_back("max_particles_num = " + std::to_string(settings.max_particles_num) + " kept " +
                              std::to_string(kept) + " of " + std::to_string(wanted) +
                              " new particles (surface ones first, then interior ones, each in cell order); " +
                              std::to_string(result.truncated_particles) + " were dropped");
  DeviceView<double* [3]> out("fill_positions", kept);
  for (int phase = 0; phase < 2; ++phase) {
    Placer placer;
    placer.cls = cls;
    placer.out = out;
    placer.base = phase == 0 ? 0 : result.surface_particles;
    placer.kept = kept;
    placer.phase = phase;
    placer.seed = seed;
    placer.dx = dx;
    for (int a = 0; a < 3; ++a)
      placer.origin[a] = origin[a];
    if (placer.base < kept) Kokkos::parallel_scan("fill_place", CellPolicy(0, ncell), placer);
  }
  {
    auto hout = Kokkos::create_mirror_view(out);
    Kokkos::deep_copy(hout, out);
    result.positions.resize(kept);
    for (i64 p = 0; p < kept; ++p)
      result.positions[p] = {hout(p, 0), hout(p, 1), hout(p, 2)};
  }
  Kokkos::fence();
  result.seconds.place = timer.seconds();
  timer.reset();

  // Step 6.
  if (limits.compute_nearest && kept > 0)
    result.nearest_gaussian = nearest_indices(position, valid, result.positions);
  result.seconds.nearest = timer.seconds();
  result.seconds.total = total_timer.seconds();
  return result;
}

} // namespace ipg

#pragma once
// PhysGaussian's particle filling (particle_filling/filling.py of XPandora/PhysGaussian),
// bounded: interior particles for closed objects from an opacity-weighted density grid
// and axis-aligned ray casting. Inputs and outputs are in the simulation domain frame
// (after PhysGaussian's normalisation, inside [0, grid_lim]^3).
//
// The algorithm, as PhysGaussian runs it (our bounds and deviations are marked [ipg]):
//  0. Grid. n = settings.n_grid cells per axis. Without `boundary`: origin 0, cell size
//     dx = grid_lim / n. With `boundary` [xmin, xmax, ymin, ymax, zmin, zmax]: only the
//     Gaussians strictly inside the box take part, the origin is (xmin, ymin, zmin) and
//     dx = (largest box extent) / n, so the grid is a cube that can overhang the box on
//     its shorter axes. [ipg] Filled particles are further restricted to cells whose
//     centre lies inside the box (PhysGaussian can place some in the overhang).
//  1. Density. Each Gaussian adds to the cells of the box of +-r cells around its own
//     cell, r = ceil(sigma_max / dx) (one standard deviation of its largest axis), the
//     amount opacity * (mean over the cell's 8 corners of exp(-d^T Sigma^-1 d / 2)),
//     Sigma's eigenvalues floored at 1e-8 before inverting. The number of Gaussian
//     centres per cell is counted too. [ipg] Bounds: the eigenvalues are also floored at
//     (limits.sigma_floor_cells * dx)^2 (a nearly flat Gaussian is invisible to the
//     corner sampling, and its inverse explodes; this raises the density of Gaussians
//     thinner than that above PhysGaussian's, sigma_floor_cells = 0 reproduces it); r is
//     capped at
//     limits.max_support_cells, and lowered further for all Gaussians until the total
//     number of corner evaluations fits limits.max_splat_evaluations (PhysGaussian loops
//     over (2r+1)^3 cells with r unbounded: days for wide floaters). The sum is done in
//     64-bit fixed point (2^-32), so it is exact and independent of the thread count; a
//     contribution that float32 keeps (>= FLT_MIN) counts at least one unit, so the set
//     "density > 0" is PhysGaussian's (float32) one.
//  2. Surface cells. A cell whose density > density_threshold and that holds fewer than
//     max_particles_per_cell Gaussian centres gets the difference as new particles,
//     uniform in the cell, and counts as holding max_particles_per_cell from then on.
//  3. smooth (optional). The density is replaced by PyMCubes' mcubes.smooth(density,
//     method="constrained", max_iters=500): the cells with density > 0 are binarised,
//     their signed Euclidean distance (in cells, +-0.5 at the interface, positive inside)
//     is computed and, within a band of 4 cells, smoothed by 500 (at most) constrained
//     Jacobi iterations of Lempitsky's minimal-curvature energy (PyMCubes 0.1.4, which
//     PhysGaussian pins). With smooth, the search threshold below therefore compares a
//     signed distance in cells, not a density (PhysGaussian's smooth configs use 0.2
//     and 1.0).
//  4. Interior cells. A cell still holding nothing is interior when, walking from it
//     along every axis direction except search_exclude_direction, a cell with value >
//     search_threshold is met before the grid edge, and along ray_cast_direction the
//     number of entries into such cells is odd (the walk starts "outside" even from a
//     cell inside a wall, so the first run of wall cells counts). It gets
//     max_particles_per_cell new particles. A direction outside 0..5 (PhysGaussian's
//     configs use -1) means: no direction excluded / no parity test (every enclosed cell
//     is interior). [ipg] The walks are O(n^3) line sweeps instead of O(n^4) marches;
//     the outcome is identical.
//  5. Cap. PhysGaussian stores new particles into a buffer of max_particles_num and
//     writes beyond it (undefined, thread-order dependent). [ipg] We keep the first
//     max_particles_num in PhysGaussian's order (surface particles, then interior ones;
//     each phase in cell order, x slowest) and say so in `warnings`.
//  6. visualize. PhysGaussian gives each new particle the SH, opacity and covariance of
//     the Gaussian nearest to it (brute force, Euclidean, first index on ties, over all
//     Gaussians including those outside `boundary`). `nearest_gaussian` is that index
//     (here through a k-d tree, exact, ties to the smallest index). PhysGaussian does this
//     only with visualize; limits.compute_nearest decides here.
// `positions` holds the surface particles first (surface_particles of them, unless cut
// by the cap), then the interior ones. Random positions use a counter-based hash of
// (seed, cell, particle slot), so a result depends on the seed only, not on the thread
// count or the schedule (one exception: with smooth and a band above 65536 cells, the
// smoothing's stopping test sums an energy in parallel, so its iteration count, and in
// rare cases the result, may differ between thread counts).
// Memory: about 14 bytes per filling cell (about 15 GB at n_grid 1024).
#include "core/scene.hpp"
#include <array>
#include <string>
#include <vector>

namespace ipg {

inline constexpr int kMaxSupportCells = 8;
inline constexpr int kMaxFillingGrid = 1024;
inline constexpr int kMaxParticlesPerCell = 1 << 16;

// The [ipg] bounds above; the defaults suit PhysGaussian's scenes.
struct FillingLimits {
  // Floor of every Gaussian's standard deviation, in filling cells (0: only
  // PhysGaussian's floor of the variance at 1e-8, in domain units).
  double sigma_floor_cells = 0.5;
  // Largest support radius r in cells (at most kMaxSupportCells).
  int max_support_cells = 8;
  // Total corner evaluations of the density splat; r is lowered for every Gaussian
  // (down to 1) until the work fits.
  double max_splat_evaluations = 4e8;
  // mcubes.smooth's max_iters.
  int smooth_max_iterations = 500;
  // Fill `nearest_gaussian` (needed for `visualize`; cheap).
  bool compute_nearest = true;
};

struct FillingTimings {
  double prepare = 0;  // covariance eigen-decompositions, support radii, work cap
  double splat = 0;    // density and centre counts
  double smooth = 0;   // mcubes.smooth equivalent (0 unless settings.smooth)
  double ray_cast = 0; // direction hits and parity
  double place = 0;    // classification, counting, random positions
  double nearest = 0;  // k-d tree build and queries
  double total = 0;
};

struct FillingResult {
  std::vector<std::array<double, 3>> positions; // the new particles, domain frame
  std::vector<int> nearest_gaussian;            // per new particle: index into the input
  // The filling grid.
  int n_grid = 0;
  double dx = 0;
  std::array<double, 3> origin{};
  // Statistics.
  long long gaussians_used = 0;           // inside the grid/boundary, finite
  long long gaussians_skipped = 0;        // non-finite position, covariance or opacity
  long long dense_cells = 0;              // density > density_threshold
  long long surface_cells = 0;            // cells that received surface particles (step 2)
  long long interior_cells = 0;           // cells that received interior particles (step 4)
  long long surface_particles = 0;        // before the cap
  long long interior_particles = 0;       // before the cap
  long long truncated_particles = 0;      // dropped by max_particles_num
  int support_cap_cells = 0;              // the support radius cap actually used
  long long support_capped_gaussians = 0; // Gaussians whose r was reduced by the cap
  double splat_evaluations = 0;           // corner evaluations done
  int smooth_iterations = 0;
  FillingTimings seconds;
  std::vector<std::string> warnings;
};

// Throws std::invalid_argument naming the setting when it is unusable: n_grid outside
// [1, kMaxFillingGrid], a direction outside -1..5 (-1: none), a negative or non-finite
// threshold, max_particles_per_cell outside [1, kMaxParticlesPerCell], a negative
// max_particles_num, an empty, inverted or non-finite boundary, grid_lim <= 0.
void validate_filling_settings(const ParticleFillingSettings& settings, double grid_lim);

// Steps 0-6 above. covariance is row-major 3x3 (symmetrised here); opacity is after the
// sigmoid and must lie in [0, 1] (std::invalid_argument otherwise, or when the sizes
// differ). Gaussians with a non-finite value are skipped and counted.
FillingResult fill_particles(const ParticleFillingSettings& settings, double grid_lim,
                             const std::vector<std::array<double, 3>>& position,
                             const std::vector<std::array<double, 9>>& covariance,
                             const std::vector<double>& opacity, unsigned seed, const FillingLimits& limits = {});

// For each query the index of the nearest point (Euclidean, ties to the smallest
// index; -1 when `points` is empty or the query is not finite). Points with a non-finite
// coordinate are ignored.
std::vector<int> nearest_point_indices(const std::vector<std::array<double, 3>>& points,
                                       const std::vector<std::array<double, 3>>& queries);

} // namespace ipg

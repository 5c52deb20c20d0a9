#include "core/model_preprocessing.hpp"
#include "core/gaussian_math.hpp"
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <unordered_map>

namespace ipg {
namespace {

Vec3 to_vec3(const Vec3d& v) {
  return vec3(v[0], v[1], v[2]);
}
Vec3d to_vec3d(const Vec3& v) {
  return {v[0], v[1], v[2]};
}

// The Gaussians `kept` (increasing indices) of `model`, every property carried.
GaussianModel select_gaussians(const GaussianModel& model, const std::vector<std::size_t>& kept) {
  GaussianModel out;
  out.sh_degree = model.sh_degree;
  out.extra_properties = model.extra_properties;
  out.layout = model.layout;
  out.resize(kept.size(), !model.normal.empty());
  for (std::size_t i = 0; i < kept.size(); ++i)
    out.copy_gaussian(model, kept[i], i);
  return out;
}

// Sigma = R S S^T R^T from the stored log scales and quaternion (normalised).
Sym3d model_covariance(const GaussianModel& model, std::size_t g) {
  const auto& s = model.log_scale[g];
  const auto& q = model.rotation[g];
  return to_sym3d(covariance_from_log_scale_rotation(vec3(s[0], s[1], s[2]), Quat{q[0], q[1], q[2], q[3]}));
}

} // namespace

double sigmoid(double logit) {
  return 1.0 / (1.0 + std::exp(-logit));
}

Mat3 axis_rotation(int axis, double degrees) {
  const double angle = degrees * M_PI / 180.0, c = std::cos(angle), s = std::sin(angle);
  switch (axis) {
  case 0:
    return Mat3{{{1, 0, 0}, {0, c, -s}, {0, s, c}}};
  case 1:
    return Mat3{{{c, 0, s}, {0, 1, 0}, {-s, 0, c}}};
  default:
    return Mat3{{{c, -s, 0}, {s, c, 0}, {0, 0, 1}}};
  }
}

Mat3 to_mat3(const Sym3d& s) {
  Mat3 m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      m(i, j) = s[3 * i + j];
  return m;
}

Sym3d to_sym3d(const Mat3& m) {
  Sym3d s{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      s[3 * i + j] = m(i, j);
  return s;
}

Vec3d ModelTransform::to_domain(const Vec3d& model) const {
  const Vec3 rotated = rotation * to_vec3(model);
  Vec3d x{};
  for (int d = 0; d < 3; ++d)
    x[d] = factor * (rotated[d] - center[d]) + offset[d];
  return x;
}

Vec3d ModelTransform::to_model(const Vec3d& domain) const {
  Vec3 rotated;
  for (int d = 0; d < 3; ++d)
    rotated[d] = (domain[d] - offset[d]) / factor + center[d];
  return to_vec3d(transpose(rotation) * rotated);
}

Sym3d ModelTransform::covariance_to_domain(const Sym3d& model) const {
  return to_sym3d((factor * factor) * (rotation * to_mat3(model) * transpose(rotation)));
}

Sym3d ModelTransform::covariance_to_model(const Sym3d& domain) const {
  return to_sym3d((1.0 / (factor * factor)) * (transpose(rotation) * to_mat3(domain) * rotation));
}

Mat3 ModelTransform::linear_to_model(const Mat3& domain) const {
  return transpose(rotation) * domain * rotation;
}

PreparedModel preprocess_model(GaussianModel model, const ModelPreprocessing& settings) {
  PreparedModel prepared;
  // 2. The opacity threshold removes Gaussians from everything, output included.
  std::vector<std::size_t> kept;
  for (std::size_t g = 0; g < model.count; ++g)
    if (sigmoid(model.opacity_logit[g]) > settings.opacity_threshold) kept.push_back(g);
  prepared.dropped_by_opacity = model.count - kept.size();
  if (kept.empty())
    throw SceneError("opacity_threshold", "no Gaussian of the model has an opacity above " +
                                              std::to_string(settings.opacity_threshold));
  if (kept.size() < model.count) model = select_gaussians(model, kept);
  prepared.model = std::move(model);
  const GaussianModel& m = prepared.model;

  // 3. The rotations, in the order given.
  ModelTransform& transform = prepared.transform;
  for (std::size_t i = 0; i < settings.rotation_degree.size(); ++i)
    transform.rotation =
        axis_rotation(settings.rotation_axis[i], settings.rotation_degree[i]) * transform.rotation;
  std::vector<Vec3d> rotated(m.count);
  for (std::size_t g = 0; g < m.count; ++g)
    rotated[g] = to_vec3d(transform.rotation * to_vec3(m.position[g]));

  // 4. sim_area: strictly inside the box, in the rotated frame.
  for (std::size_t g = 0; g < m.count; ++g) {
    bool inside = true;
    if (settings.has_sim_area)
      for (int d = 0; d < 3; ++d)
        inside =
            inside && rotated[g][d] > settings.sim_area[2 * d] && rotated[g][d] < settings.sim_area[2 * d + 1];
    if (inside) prepared.simulated.push_back(g);
  }
  if (prepared.simulated.empty()) throw SceneError("sim_area", "selects none of the model's Gaussians");

  // 5. Normalise the selected Gaussians' bounding box into the domain.
  Vec3d lo{}, hi{};
  lo.fill(std::numeric_limits<double>::infinity());
  hi.fill(-std::numeric_limits<double>::infinity());
  for (std::size_t g : prepared.simulated)
    for (int d = 0; d < 3; ++d) {
      lo[d] = std::min(lo[d], rotated[g][d]);
      hi[d] = std::max(hi[d], rotated[g][d]);
    }
  const double extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
  if (!(extent > 0)) throw SceneError("sim_area", "the selected Gaussians all sit at one point");
  for (int d = 0; d < 3; ++d)
    transform.center[d] = 0.5 * (lo[d] + hi[d]);
  transform.factor = settings.scale / extent;

  const std::size_t n = prepared.simulated.size();
  prepared.position.resize(n);
  prepared.covariance.resize(n);
  prepared.opacity.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t g = prepared.simulated[i];
    prepared.position[i] = transform.to_domain(m.position[g]);
    // 1. The covariance from the stored log scales and quaternion.
    prepared.covariance[i] = transform.covariance_to_domain(model_covariance(m, g));
    prepared.opacity[i] = sigmoid(m.opacity_logit[g]);
  }
  return prepared;
}

std::vector<double> cell_count_volumes(const std::vector<Vec3d>& position, int n_grid, double grid_lim,
                                       bool mean_over_particles) {
  const double h = grid_lim / n_grid;
  auto cell_of = [&](const Vec3d& x) {
    long long key = 0;
    for (int d = 0; d < 3; ++d) {
      const long long c = std::clamp(static_cast<long long>(std::floor(x[d] / h)), 0LL, n_grid - 1LL);
      key = key * n_grid + c;
    }
    return key;
  };
  std::unordered_map<long long, int> count;
  count.reserve(position.size());
  for (const Vec3d& x : position)
    ++count[cell_of(x)];
  std::vector<double> volume(position.size());
  const double cell_volume = h * h * h;
  double sum = 0;
  for (std::size_t p = 0; p < position.size(); ++p) {
    volume[p] = cell_volume / count[cell_of(position[p])];
    sum += volume[p];
  }
  if (mean_over_particles && !position.empty()) std::fill(volume.begin(), volume.end(), sum / position.size());
  return volume;
}

} // namespace ipg

#include "solvers/model_input.hpp"
#include "core/gaussian_math.hpp"
#include "kernels/particle_filling.hpp"
#include "solvers/simulation_state.hpp"
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>

namespace ipg {
namespace {

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

} // namespace

PlyFormat ply_format(const std::string& name) {
  if (name == "big_endian") return PlyFormat::BinaryBigEndian;
  if (name == "ascii") return PlyFormat::Ascii;
  return PlyFormat::BinaryLittleEndian; // "binary"; validate_scene refuses anything else
}

std::shared_ptr<ModelInput> load_model_input(const std::string& path, const SceneDescription& scene,
                                             bool progress) {
  auto input = std::make_shared<ModelInput>();
  const auto start = std::chrono::steady_clock::now();
  input->ply_path = find_model_ply(path);
  GaussianModel model = read_gaussian_ply(input->ply_path);
  const std::size_t read_count = model.count;
  input->load_seconds = seconds_since(start);
  input->prepared = preprocess_model(std::move(model), scene.preprocessing);
  const PreparedModel& prepared = input->prepared;
  if (progress)
    std::fprintf(stderr,
                 "[ipg] model %s: %zu Gaussians (SH degree %d) read in %.2f s; %zu below opacity_threshold, "
                 "%zu simulated, %zu unmoved (outside sim_area)\n",
                 input->ply_path.c_str(), read_count, prepared.model.sh_degree, input->load_seconds,
                 prepared.dropped_by_opacity, prepared.simulated.size(),
                 prepared.model.count - prepared.simulated.size());

  if (const auto& filling = scene.preprocessing.particle_filling) {
    const auto fill_start = std::chrono::steady_clock::now();
    FillingLimits limits;
    limits.compute_nearest = filling->visualize; // only a visible particle needs a neighbour's look
    FillingResult result = fill_particles(*filling, scene.grid_lim, prepared.position, prepared.covariance,
                                          prepared.opacity, 0u, limits);
    for (const std::string& warning : result.warnings)
      std::fprintf(stderr, "warning: particle_filling: %s\n", warning.c_str());
    input->filled_position = std::move(result.positions);
    input->filled_nearest = std::move(result.nearest_gaussian);
    input->filled_visible = filling->visualize;
    input->filling_seconds = seconds_since(fill_start);
    if (progress)
      std::fprintf(stderr, "[ipg] particle_filling: %zu interior particles in %.2f s%s\n",
                   input->filled_position.size(), input->filling_seconds,
                   filling->visualize ? " (visualize: written with the nearest Gaussian's appearance)" : "");
  }
  return input;
}

ParticleSet model_particle_set(ModelInput& input, const SceneDescription& scene) {
  const PreparedModel& prepared = input.prepared;
  const std::size_t simulated = prepared.position.size();
  std::vector<Vec3d> position(prepared.position);
  position.insert(position.end(), input.filled_position.begin(), input.filled_position.end());
  // PhysGaussian's sand takes the mean volume; every other material the cell's share.
  const bool mean_volume = scene.materials[0].name == "sand";
  const std::vector<double> volume = cell_count_volumes(position, scene.n_grid, scene.grid_lim, mean_volume);

  // Filled particles nobody sees stand for Gaussians of half the filling spacing.
  const double filling_spacing =
      scene.preprocessing.particle_filling ? scene.grid_lim / scene.preprocessing.particle_filling->n_grid : 0;
  std::vector<ParticleSeed> seeds(position.size());
  for (std::size_t p = 0; p < position.size(); ++p) {
    ParticleSeed& seed = seeds[p];
    seed.x = position[p];
    seed.volume = volume[p];
    if (p < simulated || input.filled_visible) {
      const std::size_t source = p < simulated ? p : static_cast<std::size_t>(input.filled_nearest[p - simulated]);
      seed.cov0 = prepared.covariance[source];
      seed.opacity = static_cast<float>(prepared.opacity[source]);
      const auto& f_dc = prepared.model.f_dc[prepared.simulated[source]];
      seed.colour = {sh_dc_colour(f_dc[0]), sh_dc_colour(f_dc[1]), sh_dc_colour(f_dc[2])};
    } else {
      const double variance = 0.25 * filling_spacing * filling_spacing;
      seed.cov0 = {variance, 0, 0, 0, variance, 0, 0, 0, variance};
      seed.opacity = 0.0f; // simulated only, never drawn
    }
  }
  ParticleSet set = make_particle_set(scene, seeds, "--model (after normalisation with scale and grid_lim)");
  input.particle_seed = set.seed_index;
  return set;
}

ModelFrameWriter::ModelFrameWriter(std::shared_ptr<const ModelInput> input, const std::string& out_dir,
                                   PlyFormat format)
    : input_(std::move(input)), directory_(out_dir + "/ply"), format_(format) {
  const GaussianModel& model = input_->prepared.model;
  output_ = model;
  if (input_->filled_visible && !input_->filled_position.empty()) {
    const std::size_t filled = input_->filled_position.size();
    output_.resize(model.count + filled, !model.normal.empty());
    for (std::size_t j = 0; j < filled; ++j)
      output_.copy_gaussian(model, input_->prepared.simulated[input_->filled_nearest[j]], model.count + j);
    // At rest a filled particle sits at its own place with its neighbour's look.
    for (std::size_t j = 0; j < filled; ++j)
      output_.position[model.count + j] = input_->prepared.transform.to_model(input_->filled_position[j]);
  }
}

void ModelFrameWriter::write(const SimulationState& state, int frame_index) {
  update(state.particles, frame_index);
  write_ply(frame_index);
}

void ModelFrameWriter::write_ply(int frame_index) const {
  std::filesystem::create_directories(directory_);
  char name[64];
  std::snprintf(name, sizeof name, "/frame_%06d.ply", frame_index);
  write_gaussian_ply(directory_ + name, output_, format_);
}

void ModelFrameWriter::update(const Particles& particles, int frame_index) {
  const ModelInput& input = *input_;
  const PreparedModel& prepared = input.prepared;
  const GaussianModel& model = prepared.model;
  const std::size_t simulated = prepared.position.size();
  if (static_cast<std::size_t>(particles.count) != input.simulated_count())
    throw std::logic_error("ModelFrameWriter: the state's particles are not this model's");
  if (frame_index > 0) {
    auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.x);
    auto f = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.F);
    auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.id);
    const std::vector<int>& seed_of = input.particle_seed;
    const int degree = model.sh_degree;
    const std::size_t rest_count = model.rest_per_gaussian();
    GaussianModel& out = output_;
    Kokkos::parallel_for(
        "ipg::model_frame", Kokkos::RangePolicy<Kokkos::DefaultHostExecutionSpace>(0, particles.count),
        [&](const int p) {
          const std::size_t seed = static_cast<std::size_t>(seed_of[id(p)]);
          const bool filled = seed >= simulated;
          if (filled && !input.filled_visible) return;
          // Where this particle is written and whose rest shape and appearance it carries
          // (a visible filled particle: its nearest Gaussian's, as in model_particle_set).
          const std::size_t slot = filled ? model.count + (seed - simulated) : prepared.simulated[seed];
          const std::size_t source =
              filled ? static_cast<std::size_t>(input.filled_nearest[seed - simulated]) : seed;
          const std::size_t look = prepared.simulated[source];
          Mat3 deformation;
          for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b)
              deformation(a, b) = f(p, a, b);
          const Mat3 covariance = deformation * to_mat3(prepared.covariance[source]) * transpose(deformation);
          out.position[slot] = prepared.transform.to_model({x(p, 0), x(p, 1), x(p, 2)});
          Vec3 log_scale;
          Quat rotation;
          log_scale_rotation_from_covariance(to_mat3(prepared.transform.covariance_to_model(to_sym3d(covariance))),
                                             log_scale, rotation);
          out.log_scale[slot] = {log_scale[0], log_scale[1], log_scale[2]};
          out.rotation[slot] = {rotation.w, rotation.x, rotation.y, rotation.z};
          // The appearance turns with the material: the rotation part of F, in the model frame.
          const Mat3 turn = prepared.transform.linear_to_model(polar_rotation(deformation));
          if (!model.normal.empty()) {
            const auto& n0 = model.normal[look];
            const Vec3 n = turn * vec3(n0[0], n0[1], n0[2]);
            out.normal[slot] = {n[0], n[1], n[2]};
          }
          if (degree > 0) {
            double* rest = &out.f_rest[slot * rest_count];
            std::copy_n(&model.f_rest[look * rest_count], rest_count, rest);
            rotate_sh_rest_rgb(turn, degree, rest);
          }
        });
  }
}

} // namespace ipg

#pragma once
// A 3DGS model as a run's particles, and the model back out, every frame, as a 3DGS
// PLY: PhysGaussian's pipeline (PHYSGAUSSIAN_CONFIG.md) composed from the reader
// (core/gaussian_ply), the preprocessing (core/model_preprocessing), the filling
// kernel (kernels/particle_filling) and the Gaussian math (core/gaussian_math).
#include "core/gaussian_ply.hpp"
#include "core/model_preprocessing.hpp"
#include "core/particle_builder.hpp"
#include "core/scene.hpp"
#include <memory>
#include <string>
#include <vector>

namespace ipg {

struct SimulationState;

struct ModelInput {
  std::string ply_path;
  PreparedModel prepared;
  // Interior particles from particle_filling (domain frame) and, per filled particle,
  // the simulated Gaussian (index into prepared.position) whose appearance it takes.
  std::vector<Vec3d> filled_position;
  std::vector<int> filled_nearest;
  bool filled_visible = false; // particle_filling.visualize: filled particles are written too
  double load_seconds = 0, filling_seconds = 0;
  // The particle with id i came from seed particle_seed[i] (simulated Gaussians in
  // order, then filled ones); set by model_particle_set.
  std::vector<int> particle_seed;

  std::size_t simulated_count() const { return prepared.position.size() + filled_position.size(); }
};

// Reads PATH (a .ply or a model folder: the largest point_cloud/iteration_N) and runs
// the scene's preprocessing and filling. Throws PlyError or SceneError.
std::shared_ptr<ModelInput> load_model_input(const std::string& path, const SceneDescription& scene,
                                             bool progress);

// The particles: simulated Gaussians in model order, then the filled ones; volumes
// from the simulation grid's cell counts, masses from the density (and the
// additional_material_params boxes).
ParticleSet model_particle_set(ModelInput& input, const SceneDescription& scene);

// Writes DIR/ply/frame_NNNNNN.ply: every Gaussian of the thresholded model, the
// simulated ones moved (position back in the model's frame, covariance F Sigma0 F^T
// as log scales and a unit quaternion, SH of degree >= 1 rotated by the rotation part
// of F; opacity, f_dc and extra properties unchanged), the others unmoved, then the
// visible filled particles. Frame 0 is the input itself, bit for bit.
// "binary" | "big_endian" | "ascii" (OutputSettings::ply_format).
PlyFormat ply_format(const std::string& name);

class ModelFrameWriter {
public:
  ModelFrameWriter(std::shared_ptr<const ModelInput> input, const std::string& out_dir, PlyFormat format);
  // update, then write_ply.
  void write(const SimulationState& state, int frame_index);
  // The moved model for these particles (every one of the run, in any order; frame 0:
  // the input itself), for the PLY and the render.
  void update(const Particles& particles, int frame_index);
  const GaussianModel& model() const { return output_; }
  void write_ply(int frame_index) const;

private:
  std::shared_ptr<const ModelInput> input_;
  std::string directory_;
  PlyFormat format_;
  GaussianModel output_; // the unmoved Gaussians stay as they are between frames
};

} // namespace ipg

#pragma once
// The run's pictures: every frame rendered by the splat renderer (kernels/
// splat_renderer) from the scene's camera into out_dir/images/frame_NNNNNN.png, and
// out_dir/video.mp4 from them (ffmpeg). Built only when a scene asks for images.
//
// Cameras: with a 3DGS model, default_camera_index >= 0 takes that camera of the
// model's cameras.json, -1 PhysGaussian's orbit camera (init_* and delta_* keys) around
// mpm_space_viewpoint_center, carried back into the model's frame; without a model
// (primitive scenes, world = simulation space) the orbit camera, by default at
// azimuth 135, elevation 15 degrees, radius 2 grid_lim around the domain centre.
#include "core/camera.hpp"
#include "core/scene.hpp"
#include "kernels/splat_renderer.hpp"
#include <string>

namespace ipg {

struct ModelInput;

// Where a model's cameras.json is: the model folder's, or for a .ply path the nearest
// of its parent folders' (point_cloud/iteration_N/point_cloud.ply sits 3 below).
// Empty if there is none.
std::string find_cameras_json(const std::string& model_path);

class FrameRenderer {
public:
  // Throws SceneError naming the key when the camera cannot be set up (no
  // cameras.json, an index past its end).
  FrameRenderer(const SceneDescription& scene, const ModelInput* model, std::string out_dir, bool progress);

  // The camera of image `frame_index` (the orbit moves with it).
  Camera camera(int frame_index) const;
  // Renders image `frame_index`: the moved 3DGS model, or (a scene without one) the
  // particles' own Gaussians.
  void render(const GaussianModel& model, int frame_index);
  void render(const SplatInput& particles, int frame_index);
  // out_dir/video.mp4 at one image per frame_dt (ffmpeg, libx264, yuv420p). Throws
  // std::runtime_error when ffmpeg is missing or fails; no partial file is left.
  void compile_video(double frame_dt) const;

  double seconds() const { return seconds_; } // time spent rendering

private:
  void draw(const SplatCloud& cloud, int frame_index);
  SplatRenderer renderer_;
  RenderSettings settings_;
  CameraSettings keys_;
  Camera intrinsics_; // the camera whose intrinsics (and, for index >= 0, pose) are used
  bool orbit_ = false;
  OrbitFrame frame_;
  std::string out_dir_;
  double seconds_ = 0;
};

} // namespace ipg

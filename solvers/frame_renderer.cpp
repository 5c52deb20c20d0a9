#include "solvers/frame_renderer.hpp"
#include "core/png_writer.hpp"
#include "solvers/model_input.hpp"
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

namespace ipg {
namespace fs = std::filesystem;

std::string find_cameras_json(const std::string& model_path) {
  if (model_path.empty()) return "";
  fs::path dir = fs::is_directory(model_path) ? fs::path(model_path) : fs::path(model_path).parent_path();
  for (int up = 0; up < 4 && !dir.empty(); ++up, dir = dir.parent_path()) {
    if (fs::is_regular_file(dir / "cameras.json")) return (dir / "cameras.json").string();
    if (dir == dir.parent_path()) break;
  }
  return "";
}

namespace {

// A point and a direction of the simulation space in the model's frame.
Vec3d point_to_model(const ModelInput* model, const Vec3d& p) {
  return model ? model->prepared.transform.to_model(p) : p;
}
Vec3d direction_to_model(const ModelInput* model, const Vec3d& centre, const Vec3d& d) {
  if (!model) return d;
  const Vec3d a = point_to_model(model, centre);
  const Vec3d b = point_to_model(model, {centre[0] + d[0], centre[1] + d[1], centre[2] + d[2]});
  return {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
}

} // namespace

FrameRenderer::FrameRenderer(const SceneDescription& scene, const ModelInput* model, std::string out_dir,
                             bool progress)
    : keys_(scene.camera), out_dir_(std::move(out_dir)) {
  const OutputSettings& output = scene.output;
  if (output.white_bg) settings_.background = {1, 1, 1};
  // Without a model the world is the simulation space, and the default view sees the
  // whole domain from the front (PhysGaussian's frame puts azimuth 135 at -y for z up).
  Vec3d centre = keys_.viewpoint_center;
  if (!model) {
    intrinsics_ = pinhole_camera(512, 512, 45.0);
    if (!keys_.has_orbit) {
      keys_.init_azimuth = 135;
      keys_.init_elevation = 15;
      keys_.init_radius = 2.0 * scene.grid_lim;
      // The default centre, PhysGaussian's (1, 1, 1), is the middle of its 2 m domain.
      if (centre == CameraSettings{}.viewpoint_center)
        centre = {0.5 * scene.grid_lim, 0.5 * scene.grid_lim, 0.5 * scene.grid_lim};
    }
    orbit_ = true;
  } else {
    const std::string path = find_cameras_json(scene.model_path);
    std::vector<Camera> cameras;
    if (!path.empty()) cameras = read_cameras_json(path);
    const int index = keys_.default_camera_index;
    if (index >= 0 && cameras.empty())
      throw SceneError("default_camera_index",
                       "no cameras.json beside the model " + scene.model_path +
                           ": give the orbit camera instead (default_camera_index -1 with init_azimuthm, "
                           "init_elevation, init_radius)");
    if (index >= static_cast<int>(cameras.size()))
      throw SceneError("default_camera_index", std::to_string(index) + " is past the " +
                                                   std::to_string(cameras.size()) + " cameras of " + path);
    // The orbit takes its intrinsics from the first camera (as PhysGaussian does).
    intrinsics_ =
        cameras.empty() ? pinhole_camera(800, 800, 45.0) : cameras[static_cast<std::size_t>(std::max(index, 0))];
    orbit_ = index < 0;
  }
  frame_ =
      orbit_frame(point_to_model(model, centre), direction_to_model(model, centre, keys_.vertical_upward_axis));
  if (keys_.show_hint) {
    const Vec3d rae = orbit_coordinates(frame_, intrinsics_.centre);
    std::fprintf(stderr,
                 "[ipg] camera %d sits at azimuth %.2f, elevation %.2f, radius %.4g around the viewpoint centre "
                 "(init_azimuthm, init_elevation, init_radius)\n",
                 std::max(keys_.default_camera_index, 0), rae[1], rae[2], rae[0]);
  }
  if (output.image_width > 0 || output.image_height > 0) {
    const int w = output.image_width > 0 ? output.image_width : intrinsics_.width;
    const int h = output.image_height > 0 ? output.image_height : intrinsics_.height;
    intrinsics_ = resized(intrinsics_, w, h);
  }
  if (output.fov_degrees > 0) intrinsics_ = with_vertical_fov(intrinsics_, output.fov_degrees);
  camera(0); // a degenerate orbit (looking along the upward axis) is an error now, not at frame 1
  fs::create_directories(out_dir_ + "/images");
  if (progress)
    std::fprintf(stderr, "[ipg] rendering %d x %d images (%s camera) into %s/images\n", intrinsics_.width,
                 intrinsics_.height, orbit_ ? "orbit" : "cameras.json", out_dir_.c_str());
}

Camera FrameRenderer::camera(int frame_index) const {
  if (!orbit_) return intrinsics_;
  const double k = keys_.move_camera ? frame_index : 0.0;
  try {
    return orbit_camera(frame_, keys_.init_azimuth + k * keys_.delta_a, keys_.init_elevation + k * keys_.delta_e,
                        keys_.init_radius + k * keys_.delta_r, intrinsics_);
  } catch (const std::invalid_argument& e) {
    throw SceneError("init_azimuthm",
                     std::string("the orbit camera of frame ") + std::to_string(frame_index) + ": " + e.what());
  }
}

void FrameRenderer::render(const GaussianModel& model, int frame_index) {
  draw(splat_cloud_from_model(model), frame_index);
}

void FrameRenderer::render(const SplatInput& particles, int frame_index) {
  draw(splat_cloud_from_particles(particles), frame_index);
}

void FrameRenderer::draw(const SplatCloud& cloud, int frame_index) {
  const auto start = std::chrono::steady_clock::now();
  const Camera view = camera(frame_index);
  const std::vector<unsigned char> rgb = to_rgb8(renderer_.render(cloud, view, settings_));
  char name[64];
  std::snprintf(name, sizeof name, "/images/frame_%06d.png", frame_index);
  write_png_rgb(out_dir_ + name, view.width, view.height, rgb);
  seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

void FrameRenderer::compile_video(double frame_dt) const {
  if (std::system("command -v ffmpeg > /dev/null 2>&1") != 0)
    throw std::runtime_error("--compile_video: ffmpeg is not installed (scripts/setup_deps.sh installs it)");
  const double rate = std::clamp(1.0 / frame_dt, 1.0, 240.0);
  const std::string video = out_dir_ + "/video.mp4", partial = out_dir_ + "/video.partial.mp4";
  // Single quotes keep the shell from reading the directory name; yuv420p needs even
  // sizes, so odd ones are padded by a pixel.
  auto quoted = [](const std::string& s) {
    std::string q = "'";
    for (char c : s)
      q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
  };
  char rate_text[32];
  std::snprintf(rate_text, sizeof rate_text, "%.6g", rate);
  const std::string command = "ffmpeg -y -loglevel error -framerate " + std::string(rate_text) +
                              " -start_number 0 -i " + quoted(out_dir_ + "/images/frame_%06d.png") +
                              " -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' -c:v libx264 -pix_fmt yuv420p -f mp4 " +
                              quoted(partial);
  const int status = std::system(command.c_str());
  if (status != 0) {
    fs::remove(partial);
    throw std::runtime_error("--compile_video: ffmpeg failed (exit status " + std::to_string(status) +
                             ") making " + video);
  }
  fs::rename(partial, video);
}

} // namespace ipg

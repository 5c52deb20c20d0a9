#pragma once
// Pinhole cameras for the splat renderer, in the COLMAP / 3DGS convention (camera x
// right, y down, z forward; pixel rows top to bottom): a model folder's cameras.json,
// and PhysGaussian's orbit camera around a viewpoint centre (its camera keys).
#include <array>
#include <string>
#include <vector>

namespace ipg {

using Vec3d = std::array<double, 3>;

struct Camera {
  // World to camera: row r is the camera's axis r (right, down, forward) in world
  // coordinates, i.e. the transpose of cameras.json's camera-to-world "rotation".
  std::array<Vec3d, 3> axes{{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
  Vec3d centre{0, 0, 0}; // camera centre, world coordinates
  double fx = 1, fy = 1; // focal lengths in pixels
  double cx = 0, cy = 0; // principal point in pixels (3DGS: the image centre)
  int width = 0, height = 0;
};

// Reads a 3DGS cameras.json (a list of {id, img_name, width, height, position,
// rotation (3x3, camera to world, row-major), fx, fy}). Throws std::runtime_error naming
// the file and the entry for anything malformed.
std::vector<Camera> read_cameras_json(const std::string& path);

// A camera at the origin looking along +z with a vertical field of view, square pixels
// and the principal point at the image centre.
Camera pinhole_camera(int width, int height, double fov_degrees);
// The same camera at another image size: the field of view is kept.
Camera resized(const Camera& camera, int width, int height);
// The same camera with a vertical field of view of `fov_degrees` (square pixels).
Camera with_vertical_fov(const Camera& camera, double fov_degrees);

// PhysGaussian's orbit (utils/camera_view_utils.py): a frame (h1, h2, up) from the
// upward axis, a point at (azimuth, elevation, radius) around `centre` in it, and a
// camera there looking at the centre with its y axis toward -up. Angles in degrees.
struct OrbitFrame {
  Vec3d centre{0, 0, 0};
  Vec3d h1{1, 0, 0}, h2{0, 1, 0}, up{0, 0, 1};
};
OrbitFrame orbit_frame(const Vec3d& centre, const Vec3d& upward_axis);
// Throws std::invalid_argument if the camera would sit at the centre (radius 0) or
// look along the upward axis (elevation +-90 degrees).
Camera orbit_camera(const OrbitFrame& frame, double azimuth, double elevation, double radius, Camera intrinsics);
// Where `position` is in the orbit's coordinates: {radius, azimuth, elevation}.
Vec3d orbit_coordinates(const OrbitFrame& frame, const Vec3d& position);

} // namespace ipg

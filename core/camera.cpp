#include "core/camera.hpp"
#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace ipg {
namespace {

constexpr double kPi = 3.14159265358979323846;

double dot(const Vec3d& a, const Vec3d& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
Vec3d cross(const Vec3d& a, const Vec3d& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3d axpy(double s, const Vec3d& x, const Vec3d& y) {
  return {s * x[0] + y[0], s * x[1] + y[1], s * x[2] + y[2]};
}
Vec3d unit(const Vec3d& a, const char* what) {
  const double n = std::sqrt(dot(a, a));
  if (!(n > 0) || !std::isfinite(n)) throw std::invalid_argument(std::string(what) + " has no direction");
  return {a[0] / n, a[1] / n, a[2] / n};
}

double number(const nlohmann::json& entry, const char* key, const std::string& where) {
  const auto it = entry.find(key);
  if (it == entry.end() || !it->is_number() || !std::isfinite(it->get<double>()))
    throw std::runtime_error(where + ": '" + key + "' must be a finite number");
  return it->get<double>();
}

} // namespace

std::vector<Camera> read_cameras_json(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open the camera file");
  std::stringstream text;
  text << in.rdbuf();
  nlohmann::json root;
  try {
    root = nlohmann::json::parse(text.str());
  } catch (const nlohmann::json::parse_error& e) {
    throw std::runtime_error(path + ": not valid JSON (" + e.what() + ")");
  }
  if (!root.is_array() || root.empty()) throw std::runtime_error(path + ": expected a non-empty list of cameras");
  std::vector<Camera> cameras;
  for (std::size_t k = 0; k < root.size(); ++k) {
    const nlohmann::json& entry = root[k];
    const std::string where = path + ": camera " + std::to_string(k);
    if (!entry.is_object()) throw std::runtime_error(where + ": expected an object");
    Camera c;
    const double width = number(entry, "width", where), height = number(entry, "height", where);
    if (width < 1 || height < 1 || width > 16384 || height > 16384 || std::floor(width) != width ||
        std::floor(height) != height)
      throw std::runtime_error(where + ": width and height must be integers in [1, 16384]");
    c.width = static_cast<int>(width);
    c.height = static_cast<int>(height);
    c.fx = number(entry, "fx", where);
    c.fy = number(entry, "fy", where);
    if (!(c.fx > 0 && c.fy > 0)) throw std::runtime_error(where + ": fx and fy must be > 0");
    c.cx = 0.5 * c.width;
    c.cy = 0.5 * c.height;
    const auto position = entry.find("position");
    const auto rotation = entry.find("rotation");
    if (position == entry.end() || !position->is_array() || position->size() != 3)
      throw std::runtime_error(where + ": 'position' must be 3 numbers");
    if (rotation == entry.end() || !rotation->is_array() || rotation->size() != 3)
      throw std::runtime_error(where + ": 'rotation' must be a 3x3 matrix");
    for (int r = 0; r < 3; ++r) {
      const nlohmann::json& p = (*position)[r];
      const nlohmann::json& row = (*rotation)[r];
      if (!p.is_number() || !row.is_array() || row.size() != 3)
        throw std::runtime_error(where + ": 'position' must be 3 numbers and 'rotation' a 3x3 matrix");
      c.centre[r] = p.get<double>();
      for (int col = 0; col < 3; ++col) {
        if (!row[col].is_number()) throw std::runtime_error(where + ": 'rotation' must hold numbers");
        c.axes[col][r] = row[col].get<double>(); // camera axis col, world component r
      }
    }
    // The rotation must be one (a scaled or sheared matrix would distort the view).
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        if (std::abs(dot(c.axes[a], c.axes[b]) - (a == b ? 1.0 : 0.0)) > 1e-4)
          throw std::runtime_error(where + ": 'rotation' is not a rotation matrix");
    cameras.push_back(c);
  }
  return cameras;
}

Camera pinhole_camera(int width, int height, double fov_degrees) {
  Camera c;
  c.width = width;
  c.height = height;
  c.cx = 0.5 * width;
  c.cy = 0.5 * height;
  return with_vertical_fov(c, fov_degrees);
}

Camera resized(const Camera& camera, int width, int height) {
  if (width < 1 || height < 1) throw std::invalid_argument("image size must be at least 1 x 1");
  Camera c = camera;
  c.fx *= static_cast<double>(width) / camera.width;
  c.fy *= static_cast<double>(height) / camera.height;
  c.cx *= static_cast<double>(width) / camera.width;
  c.cy *= static_cast<double>(height) / camera.height;
  c.width = width;
  c.height = height;
  return c;
}

Camera with_vertical_fov(const Camera& camera, double fov_degrees) {
  if (!(fov_degrees > 0 && fov_degrees < 180))
    throw std::invalid_argument("field of view must be in (0, 180) degrees");
  Camera c = camera;
  c.fy = 0.5 * c.height / std::tan(0.5 * fov_degrees * kPi / 180.0);
  c.fx = c.fy;
  return c;
}

OrbitFrame orbit_frame(const Vec3d& centre, const Vec3d& upward_axis) {
  OrbitFrame f;
  f.centre = centre;
  f.up = unit(upward_axis, "the upward axis");
  // PhysGaussian's first horizontal axis: (1, 1, 1) made orthogonal to the upward one.
  Vec3d h1{1, 1, 1};
  if (std::abs(dot(h1, f.up)) < 0.01) h1 = {0.72, 0.37, -0.67};
  f.h1 = unit(axpy(-dot(h1, f.up), f.up, h1), "the horizontal axis");
  f.h2 = cross(f.h1, f.up);
  return f;
}

Camera orbit_camera(const OrbitFrame& frame, double azimuth, double elevation, double radius, Camera intrinsics) {
  if (!(radius > 0) || !std::isfinite(radius)) throw std::invalid_argument("the orbit radius must be > 0");
  const double a = azimuth * kPi / 180.0, e = elevation * kPi / 180.0;
  Vec3d position = frame.centre;
  position = axpy(radius * std::cos(a) * std::cos(e), frame.h1, position);
  position = axpy(radius * std::sin(a) * std::cos(e), frame.h2, position);
  position = axpy(radius * std::sin(e), frame.up, position);
  const Vec3d forward = unit(axpy(-1.0, position, frame.centre), "the view direction");
  const Vec3d down_raw = axpy(dot(frame.up, forward), forward, {-frame.up[0], -frame.up[1], -frame.up[2]});
  if (std::sqrt(dot(down_raw, down_raw)) < 1e-9)
    throw std::invalid_argument("the orbit camera looks along the upward axis (elevation +-90 degrees)");
  const Vec3d down = unit(down_raw, "the camera's down axis");
  Camera c = intrinsics;
  c.axes = {cross(down, forward), down, forward};
  c.centre = position;
  return c;
}

Vec3d orbit_coordinates(const OrbitFrame& frame, const Vec3d& position) {
  const Vec3d offset = axpy(-1.0, frame.centre, position);
  const double radius = std::sqrt(dot(offset, offset));
  if (!(radius > 0)) return {0, 0, 0};
  const double along_up = dot(offset, frame.up);
  const double elevation = 90.0 - std::acos(std::clamp(along_up / radius, -1.0, 1.0)) * 180.0 / kPi;
  const double azimuth = std::atan2(dot(offset, frame.h2), dot(offset, frame.h1)) * 180.0 / kPi;
  return {radius, azimuth, elevation};
}

} // namespace ipg

#include "kernels/splat_renderer.hpp"
#include "core/gaussian_math.hpp"
#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

namespace ipg {
namespace {

constexpr int kTile = 16;
constexpr int kTilePixels = kTile * kTile;
// 3DGS's compositing constants: alpha saturates at 0.99, contributions under 1/255 are
// skipped, and a pixel stops once its transmittance would fall below 1e-4.
constexpr float kMaxAlpha = 0.99f, kMinAlpha = 1.0f / 255.0f, kMinTransmittance = 1e-4f;

template <class View> void ensure_size(View& view, std::size_t n, const char* label) {
  if (view.extent(0) < n) view = View(Kokkos::view_alloc(Kokkos::WithoutInitializing, std::string(label)), n);
}

} // namespace

SplatCloud::SplatCloud(int n, int degree)
    : count(n), sh_degree(degree), mean("splat.mean", n), covariance("splat.covariance", n),
      opacity("splat.opacity", n), sh("splat.sh", n, 3 * (degree + 1) * (degree + 1)) {
  if (degree < 0 || degree > kMaxShDegree) throw std::invalid_argument("SH degree must be in 0..3");
}

SplatCloud splat_cloud_from_model(const GaussianModel& model) {
  const int n = static_cast<int>(model.count);
  SplatCloud cloud(n, model.sh_degree);
  auto mean = Kokkos::create_mirror_view(cloud.mean);
  auto cov = Kokkos::create_mirror_view(cloud.covariance);
  auto opacity = Kokkos::create_mirror_view(cloud.opacity);
  auto sh = Kokkos::create_mirror_view(cloud.sh);
  const int k = cloud.coefficients();
  Kokkos::parallel_for(
      "ipg::splat_cloud_from_model", Kokkos::RangePolicy<Kokkos::DefaultHostExecutionSpace>(0, n),
      [&](const int g) {
        const auto& ls = model.log_scale[g];
        const auto& q = model.rotation[g];
        const Mat3 s = covariance_from_log_scale_rotation(vec3(ls[0], ls[1], ls[2]), Quat{q[0], q[1], q[2], q[3]});
        for (int d = 0; d < 3; ++d)
          mean(g, d) = model.position[g][d];
        cov(g, 0) = s(0, 0);
        cov(g, 1) = s(0, 1);
        cov(g, 2) = s(0, 2);
        cov(g, 3) = s(1, 1);
        cov(g, 4) = s(1, 2);
        cov(g, 5) = s(2, 2);
        opacity(g) = static_cast<float>(1.0 / (1.0 + std::exp(-model.opacity_logit[g])));
        for (int c = 0; c < 3; ++c) {
          sh(g, c * k) = static_cast<float>(model.f_dc[g][c]);
          for (int j = 1; j < k; ++j)
            sh(g, c * k + j) = static_cast<float>(model.rest(g, c, j));
        }
      });
  Kokkos::deep_copy(cloud.mean, mean);
  Kokkos::deep_copy(cloud.covariance, cov);
  Kokkos::deep_copy(cloud.opacity, opacity);
  Kokkos::deep_copy(cloud.sh, sh);
  return cloud;
}

SplatCloud splat_cloud_from_particles(const SplatInput& input) {
  SplatCloud cloud(input.count, 0);
  auto mean = Kokkos::create_mirror_view(cloud.mean);
  auto cov = Kokkos::create_mirror_view(cloud.covariance);
  auto opacity = Kokkos::create_mirror_view(cloud.opacity);
  auto sh = Kokkos::create_mirror_view(cloud.sh);
  const int symmetric[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};
  for (int g = 0; g < input.count; ++g) {
    for (int d = 0; d < 3; ++d)
      mean(g, d) = input.x[3 * g + d];
    for (int e = 0; e < 6; ++e)
      cov(g, e) = input.cov[9 * g + 3 * symmetric[e][0] + symmetric[e][1]];
    opacity(g) = input.opacity[g];
    for (int c = 0; c < 3; ++c) // colour = C0 dc + 0.5
      sh(g, c) = static_cast<float>((input.colour[g * input.colour_stride + c] - 0.5) / kShC0);
  }
  Kokkos::deep_copy(cloud.mean, mean);
  Kokkos::deep_copy(cloud.covariance, cov);
  Kokkos::deep_copy(cloud.opacity, opacity);
  Kokkos::deep_copy(cloud.sh, sh);
  return cloud;
}

std::vector<float> SplatRenderer::render(const SplatCloud& cloud, const Camera& camera,
                                         const RenderSettings& settings) {
  const int width = camera.width, height = camera.height, n = cloud.count;
  if (width < 1 || height < 1) throw std::invalid_argument("render: the image must be at least 1 x 1");
  const int tiles_x = (width + kTile - 1) / kTile, tiles_y = (height + kTile - 1) / kTile;
  const int tiles = tiles_x * tiles_y;
  ensure_size(centre_, n, "render.centre");
  ensure_size(conic_, n, "render.conic");
  ensure_size(colour_, n, "render.colour");
  ensure_size(depth_, n, "render.depth");
  ensure_size(tile_rect_, n, "render.tile_rect");
  ensure_size(pixel_rect_, n, "render.pixel_rect");
  ensure_size(tile_count_, tiles, "render.tile_count");
  ensure_size(tile_start_, tiles + 1, "render.tile_start");
  ensure_size(tile_cursor_, tiles, "render.tile_cursor");

  auto clock = std::chrono::steady_clock::now();
  const auto lap = [&clock]() {
    Kokkos::fence();
    const auto now = std::chrono::steady_clock::now();
    const double seconds = std::chrono::duration<double>(now - clock).count();
    clock = now;
    return seconds;
  };
  // 1. Per Gaussian: camera frame, EWA 2D covariance, tile rectangle, colour.
  double axes[3][3], centre[3];
  for (int r = 0; r < 3; ++r) {
    centre[r] = camera.centre[r];
    for (int c = 0; c < 3; ++c)
      axes[r][c] = camera.axes[r][c];
  }
  const double fx = camera.fx, fy = camera.fy, cx = camera.cx, cy = camera.cy;
  // The Jacobian is taken at the mean clamped to 1.3x the half field of view (3DGS),
  // which keeps Gaussians far outside the view from exploding in size.
  const double limit_x = 1.3 * 0.5 * width / fx, limit_y = 1.3 * 0.5 * height / fy;
  const double low_pass = settings.low_pass, near_plane = settings.near_plane;
  const int degree = cloud.sh_degree, k = cloud.coefficients();
  auto mean = cloud.mean;
  auto cov = cloud.covariance;
  auto opacity = cloud.opacity;
  auto sh = cloud.sh;
  auto pix = centre_;
  auto conic = conic_;
  auto colour = colour_;
  auto depth = depth_;
  auto rect = tile_rect_;
  auto pixels = pixel_rect_;
  Kokkos::parallel_for(
      "ipg::splat_preprocess", Kokkos::RangePolicy<ExecSpace>(0, n), KOKKOS_LAMBDA(const int g) {
        for (int e = 0; e < 4; ++e)
          rect(g, e) = 0;
        const double d[3] = {mean(g, 0) - centre[0], mean(g, 1) - centre[1], mean(g, 2) - centre[2]};
        double t[3];
        for (int r = 0; r < 3; ++r)
          t[r] = axes[r][0] * d[0] + axes[r][1] * d[1] + axes[r][2] * d[2];
        if (!(t[2] > near_plane)) return;
        const double tx = kmath::fmin(limit_x, kmath::fmax(-limit_x, t[0] / t[2])) * t[2];
        const double ty = kmath::fmin(limit_y, kmath::fmax(-limit_y, t[1] / t[2])) * t[2];
        // Rows of J W: the screen-space gradient of the projection in world terms.
        double j0[3], j1[3];
        for (int c = 0; c < 3; ++c) {
          j0[c] = fx / t[2] * axes[0][c] - fx * tx / (t[2] * t[2]) * axes[2][c];
          j1[c] = fy / t[2] * axes[1][c] - fy * ty / (t[2] * t[2]) * axes[2][c];
        }
        const double s[3][3] = {{cov(g, 0), cov(g, 1), cov(g, 2)},
                                {cov(g, 1), cov(g, 3), cov(g, 4)},
                                {cov(g, 2), cov(g, 4), cov(g, 5)}};
        double s0[3], s1[3];
        for (int r = 0; r < 3; ++r) {
          s0[r] = s[r][0] * j0[0] + s[r][1] * j0[1] + s[r][2] * j0[2];
          s1[r] = s[r][0] * j1[0] + s[r][1] * j1[1] + s[r][2] * j1[2];
        }
        const double a = j0[0] * s0[0] + j0[1] * s0[1] + j0[2] * s0[2] + low_pass;
        const double b = j0[0] * s1[0] + j0[1] * s1[1] + j0[2] * s1[2];
        const double c2 = j1[0] * s1[0] + j1[1] * s1[1] + j1[2] * s1[2] + low_pass;
        const double det = a * c2 - b * b;
        if (!(det > 0)) return;
        const double mid = 0.5 * (a + c2);
        const double largest = mid + kmath::sqrt(kmath::fmax(0.1, mid * mid - det));
        const double radius = kmath::ceil(3.0 * kmath::sqrt(largest));
        const double u = fx * t[0] / t[2] + cx, v = fy * t[1] / t[2] + cy;
        const int x0 = static_cast<int>(kmath::fmax(0.0, kmath::floor((u - radius) / kTile)));
        const int x1 = static_cast<int>(kmath::fmin(double(tiles_x), kmath::floor((u + radius) / kTile) + 1));
        const int y0 = static_cast<int>(kmath::fmax(0.0, kmath::floor((v - radius) / kTile)));
        const int y1 = static_cast<int>(kmath::fmin(double(tiles_y), kmath::floor((v + radius) / kTile) + 1));
        // Where alpha = opacity exp(-d^T Sigma^-1 d / 2) can reach 1/255 (an ellipse; its
        // bounding box, a pixel wider against round-off): the only pixels compositing
        // can change, so the loop over a tile skips the rest with the same result.
        const double level = 2.0 * kmath::log(255.0 * opacity(g));
        if (x0 >= x1 || y0 >= y1 || !(level > 0)) return;
        const double reach_x = kmath::sqrt(level * a) + 1.0, reach_y = kmath::sqrt(level * c2) + 1.0;
        pixels(g, 0) = static_cast<int>(kmath::fmax(0.0, kmath::ceil(u - reach_x - 0.5)));
        pixels(g, 1) = static_cast<int>(kmath::fmin(double(width), kmath::floor(u + reach_x - 0.5) + 1));
        pixels(g, 2) = static_cast<int>(kmath::fmax(0.0, kmath::ceil(v - reach_y - 0.5)));
        pixels(g, 3) = static_cast<int>(kmath::fmin(double(height), kmath::floor(v + reach_y - 0.5) + 1));
        rect(g, 0) = x0;
        rect(g, 1) = x1;
        rect(g, 2) = y0;
        rect(g, 3) = y1;
        pix(g, 0) = static_cast<float>(u);
        pix(g, 1) = static_cast<float>(v);
        conic(g, 0) = static_cast<float>(c2 / det);
        conic(g, 1) = static_cast<float>(-b / det);
        conic(g, 2) = static_cast<float>(a / det);
        depth(g) = t[2];
        const double norm = kmath::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        double basis[16];
        sh_basis(degree, vec3(d[0] / norm, d[1] / norm, d[2] / norm), basis);
        for (int ch = 0; ch < 3; ++ch) {
          double value = 0.5;
          for (int j = 0; j < k; ++j)
            value += sh(g, ch * k + j) * basis[j];
          colour(g, ch) = static_cast<float>(kmath::fmax(value, 0.0));
        }
      });

  stats_.project_seconds = lap();
  // 2. Bin: count per tile, scan, fill (a counting sort by tile).
  auto count = tile_count_, start = tile_start_, cursor = tile_cursor_;
  Kokkos::deep_copy(count, 0);
  Kokkos::parallel_for(
      "ipg::splat_count_tiles", Kokkos::RangePolicy<ExecSpace>(0, n), KOKKOS_LAMBDA(const int g) {
        for (int ty = rect(g, 2); ty < rect(g, 3); ++ty)
          for (int tx = rect(g, 0); tx < rect(g, 1); ++tx)
            Kokkos::atomic_increment(&count(ty * tiles_x + tx));
      });
  long long entries = 0;
  Kokkos::parallel_scan(
      "ipg::splat_tile_offsets", Kokkos::RangePolicy<ExecSpace>(0, tiles + 1),
      KOKKOS_LAMBDA(const int t, long long& sum, const bool final) {
        if (final) start(t) = static_cast<int>(sum);
        if (t < tiles) sum += count(t);
      },
      entries);
  if (entries > 2000000000LL) throw std::runtime_error("render: over 2e9 (Gaussian, tile) pairs");
  ensure_size(tile_list_, static_cast<std::size_t>(entries), "render.tile_list");
  auto list = tile_list_;
  Kokkos::deep_copy(cursor, Kokkos::subview(start, Kokkos::make_pair(0, tiles)));
  Kokkos::parallel_for(
      "ipg::splat_fill_tiles", Kokkos::RangePolicy<ExecSpace>(0, n), KOKKOS_LAMBDA(const int g) {
        for (int ty = rect(g, 2); ty < rect(g, 3); ++ty)
          for (int tx = rect(g, 0); tx < rect(g, 1); ++tx)
            list(Kokkos::atomic_fetch_add(&cursor(ty * tiles_x + tx), 1)) = g;
      });
  int visible = 0;
  Kokkos::parallel_reduce(
      "ipg::splat_visible", Kokkos::RangePolicy<ExecSpace>(0, n),
      KOKKOS_LAMBDA(const int g, int& sum) { sum += rect(g, 1) > rect(g, 0) ? 1 : 0; }, visible);
  stats_.visible = visible;
  stats_.tile_entries = entries;

  stats_.bin_seconds = lap();
  // 3. Depth order within each tile; ties by index, so the picture does not depend on
  // the order the atomics filled the lists in.
  static_assert(Kokkos::SpaceAccessibility<Kokkos::HostSpace, MemSpace>::accessible,
                "the per-tile depth sort needs host-accessible memory (a device build needs a segmented sort)");
  Kokkos::parallel_for(
      "ipg::splat_sort_tiles",
      Kokkos::RangePolicy<Kokkos::DefaultHostExecutionSpace, Kokkos::Schedule<Kokkos::Dynamic>>(0, tiles),
      [&](const int t) {
        std::sort(list.data() + start(t), list.data() + start(t + 1),
                  [&](int p, int q) { return depth(p) < depth(q) || (depth(p) == depth(q) && p < q); });
      });

  stats_.sort_seconds = lap();
  // 4. Composite each tile front to back.
  Kokkos::View<float* [3], Kokkos::LayoutRight, MemSpace> image(
      Kokkos::view_alloc(Kokkos::WithoutInitializing, std::string("render.image")),
      static_cast<std::size_t>(width) * height);
  const float bg[3] = {settings.background[0], settings.background[1], settings.background[2]};
  Kokkos::parallel_for(
      "ipg::splat_composite", Kokkos::RangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Dynamic>>(0, tiles),
      KOKKOS_LAMBDA(const int t) {
        const int tx = t % tiles_x, ty = t / tiles_x;
        float transmittance[kTilePixels], rgb[kTilePixels][3];
        bool done[kTilePixels];
        const int px0 = tx * kTile, py0 = ty * kTile;
        const int w = width - px0 < kTile ? width - px0 : kTile, h = height - py0 < kTile ? height - py0 : kTile;
        for (int p = 0; p < kTilePixels; ++p) {
          transmittance[p] = 1.0f;
          rgb[p][0] = rgb[p][1] = rgb[p][2] = 0.0f;
          done[p] = p % kTile >= w || p / kTile >= h; // outside the image
        }
        int remaining = w * h;
        for (int e = start(t); e < start(t + 1) && remaining > 0; ++e) {
          const int g = list(e);
          const float u = pix(g, 0), v = pix(g, 1);
          const float ca = conic(g, 0), cb = conic(g, 1), cc = conic(g, 2), op = opacity(g);
          const float cr = colour(g, 0), cgr = colour(g, 1), cbl = colour(g, 2);
          const int qx0 = pixels(g, 0) > px0 ? pixels(g, 0) - px0 : 0;
          const int qx1 = pixels(g, 1) - px0 < kTile ? pixels(g, 1) - px0 : kTile;
          const int qy0 = pixels(g, 2) > py0 ? pixels(g, 2) - py0 : 0;
          const int qy1 = pixels(g, 3) - py0 < kTile ? pixels(g, 3) - py0 : kTile;
          for (int qy = qy0; qy < qy1; ++qy)
            for (int qx = qx0; qx < qx1; ++qx) {
              const int p = qy * kTile + qx;
              if (done[p]) continue;
              const float dx = u - (px0 + qx + 0.5f), dy = v - (py0 + qy + 0.5f);
              const float power = -0.5f * (ca * dx * dx + cc * dy * dy) - cb * dx * dy;
              if (power > 0.0f) continue;
              const float a = kmath::fmin(kMaxAlpha, op * kmath::exp(power));
              if (a < kMinAlpha) continue;
              const float next = transmittance[p] * (1.0f - a);
              if (next < kMinTransmittance) {
                done[p] = true;
                --remaining;
                continue;
              }
              const float weight = a * transmittance[p];
              rgb[p][0] += cr * weight;
              rgb[p][1] += cgr * weight;
              rgb[p][2] += cbl * weight;
              transmittance[p] = next;
            }
        }
        for (int p = 0; p < kTilePixels; ++p) {
          if (p % kTile >= w || p / kTile >= h) continue;
          const std::size_t pixel = static_cast<std::size_t>(py0 + p / kTile) * width + px0 + p % kTile;
          for (int ch = 0; ch < 3; ++ch)
            image(pixel, ch) = rgb[p][ch] + transmittance[p] * bg[ch];
        }
      });
  stats_.composite_seconds = lap();
  auto host = Kokkos::create_mirror_view(image);
  Kokkos::deep_copy(host, image);
  return std::vector<float>(host.data(), host.data() + host.size());
}

std::vector<unsigned char> to_rgb8(const std::vector<float>& image) {
  std::vector<unsigned char> out(image.size());
  for (std::size_t i = 0; i < image.size(); ++i)
    out[i] = static_cast<unsigned char>(std::floor(255.0f * std::clamp(image[i], 0.0f, 1.0f) + 0.5f));
  return out;
}

} // namespace ipg

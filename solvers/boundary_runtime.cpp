#include "solvers/boundary_runtime.hpp"
#include <algorithm>
#include <cmath>

namespace ipg {
namespace {

DeviceView<int*> select_in_box(const Particles& particles, const BoundaryCondition& bc, bool all) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.x);
  std::vector<int> chosen;
  for (int p = 0; p < particles.count; ++p) {
    bool inside = true;
    for (int d = 0; d < 3 && !all; ++d)
      inside = inside && std::abs(x(p, d) - bc.point[d]) <= bc.size[d];
    if (inside) chosen.push_back(p);
  }
  DeviceView<int*> list("boundary.selection", chosen.size());
  auto host = Kokkos::create_mirror_view(list);
  for (std::size_t i = 0; i < chosen.size(); ++i)
    host(i) = chosen[i];
  Kokkos::deep_copy(list, host);
  return list;
}

bool in_window(const BoundaryCondition& bc, double t) {
  return t >= bc.start_time - 1e-12 && t <= bc.end_time;
}

} // namespace

BoundaryRuntime::BoundaryRuntime(const SceneDescription& scene, const Particles& particles)
    : base_dt_(scene.substep_dt) {
  for (const BoundaryCondition& bc : scene.boundary_conditions) {
    switch (bc.kind) {
    case BoundaryKind::ParticleImpulse:
      impulses_.push_back({bc, select_in_box(particles, bc, !bc.has_box)});
      break;
    case BoundaryKind::EnforceParticleTranslation:
      translations_.push_back({bc, select_in_box(particles, bc, false)});
      break;
    default:
      grid_conditions_.push_back(bc);
    }
  }
  active_list_ = GridBoundaryList("boundary.active", grid_conditions_.size());
  active_mask_.assign(grid_conditions_.size(), false);
}

BoundaryRuntime::ParticleState BoundaryRuntime::prepare_particles(Particles& particles, double t, double dt) {
  ParticleState state;
  // An impulse acts over a window fixed in seconds (num_dt of the scene's base steps),
  // whatever step the integrator takes, so a retried (halved) or a longer step
  // delivers the same momentum over the same window.
  auto covered = [&](const BoundaryCondition& bc, double& from, double& to) {
    const double duration = bc.duration > 0 ? bc.duration : bc.num_dt * base_dt_;
    from = std::max(t, bc.start_time);
    to = std::min(t + dt, bc.start_time + duration);
    return to - from > 1e-9 * dt;
  };
  double covered_time = 0, lever_sum = 0;
  for (const Selection& s : impulses_) {
    double from, to;
    if (!covered(s.condition, from, to)) continue;
    state.impulse = true;
    covered_time += to - from;
    lever_sum += (to - from) * (t + dt - 0.5 * (from + to)) / dt;
  }
  if (state.impulse) state.impulse_lever = lever_sum / covered_time;
  if (state.impulse || impulse_was_active_) Kokkos::deep_copy(particles.external_force, 0.0);
  if (state.impulse) {
    auto force = particles.external_force;
    for (const Selection& s : impulses_) {
      double from, to;
      if (!covered(s.condition, from, to)) continue;
      const double share = (to - from) / dt;
      const double f[3] = {share * s.condition.force[0], share * s.condition.force[1],
                           share * s.condition.force[2]};
      auto list = s.particles;
      Kokkos::parallel_for(
          "ipg::apply_particle_impulse", Kokkos::RangePolicy<ExecSpace>(0, list.extent(0)),
          KOKKOS_LAMBDA(const int i) {
            for (int d = 0; d < 3; ++d)
              force(list(i), d) += f[d];
          });
    }
  }
  impulse_was_active_ = state.impulse;

  for (const Selection& s : translations_)
    if (in_window(s.condition, t)) state.prescribed = true;
  if (state.prescribed || prescribed_was_active_) Kokkos::deep_copy(particles.prescribed, 0);
  if (state.prescribed) {
    auto flag = particles.prescribed;
    auto pv = particles.prescribed_velocity;
    auto v = particles.v;
    auto c_apic = particles.C;
    for (const Selection& s : translations_) {
      if (!in_window(s.condition, t)) continue;
      const double vel[3] = {s.condition.velocity[0], s.condition.velocity[1], s.condition.velocity[2]};
      auto list = s.particles;
      Kokkos::parallel_for(
          "ipg::enforce_particle_translation", Kokkos::RangePolicy<ExecSpace>(0, list.extent(0)),
          KOKKOS_LAMBDA(const int i) {
            const int p = list(i);
            flag(p) = 1;
            for (int d = 0; d < 3; ++d) {
              pv(p, d) = vel[d];
              v(p, d) = vel[d];
              for (int e = 0; e < 3; ++e)
                c_apic(p, d, e) = 0.0;
            }
          });
    }
  }
  prescribed_was_active_ = state.prescribed;
  return state;
}

const GridBoundaryList& BoundaryRuntime::grid_boundaries(double t, int& count) {
  std::vector<bool> mask(grid_conditions_.size());
  for (std::size_t i = 0; i < grid_conditions_.size(); ++i)
    mask[i] = in_window(grid_conditions_[i], t);
  if (mask != active_mask_ || t == 0.0) {
    auto host = Kokkos::create_mirror_view(active_list_);
    int n = 0;
    for (std::size_t i = 0; i < grid_conditions_.size(); ++i) {
      if (!mask[i]) continue;
      const BoundaryCondition& bc = grid_conditions_[i];
      GridBoundary g;
      g.kind = static_cast<int>(bc.kind);
      for (int d = 0; d < 3; ++d) {
        g.point[d] = bc.point[d];
        g.size[d] = bc.size[d];
        g.normal[d] = bc.normal[d];
        g.velocity[d] = bc.velocity[d];
      }
      const double norm =
          std::sqrt(g.normal[0] * g.normal[0] + g.normal[1] * g.normal[1] + g.normal[2] * g.normal[2]);
      for (int d = 0; d < 3 && norm > 0; ++d)
        g.normal[d] /= norm;
      g.surface = static_cast<int>(bc.surface);
      g.friction = bc.friction;
      g.layer_cells = bc.layer_cells;
      host(n++) = g;
    }
    Kokkos::deep_copy(active_list_, host);
    active_mask_ = mask;
    active_count_ = n;
  }
  count = active_count_;
  return active_list_;
}

} // namespace ipg

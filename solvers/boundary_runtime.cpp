#include "solvers/boundary_runtime.hpp"
#include "core/math3.hpp"
#include <algorithm>
#include <cmath>

namespace ipg {
namespace {

std::vector<int> select_in_box(const Particles& particles, const BoundaryCondition& bc, bool all) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.x);
  std::vector<int> chosen;
  for (int p = 0; p < particles.count; ++p) {
    bool inside = true;
    for (int d = 0; d < 3 && !all; ++d)
      inside = inside && std::abs(x(p, d) - bc.point[d]) <= bc.size[d];
    if (inside) chosen.push_back(p);
  }
  return chosen;
}

// The ids of particles `chosen` (indices), ascending.
std::vector<int> ids_of(const Particles& particles, const std::vector<int>& chosen) {
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.id);
  std::vector<int> ids;
  ids.reserve(chosen.size());
  for (int p : chosen)
    ids.push_back(id(p));
  std::sort(ids.begin(), ids.end());
  return ids;
}

// The particles initially inside the cylinder of an enforce_particle_velocity_rotation.
std::vector<int> select_in_cylinder(const Particles& particles, const BoundaryCondition& bc) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.x);
  std::vector<int> chosen;
  for (int p = 0; p < particles.count; ++p) {
    double r[3], along = 0;
    for (int d = 0; d < 3; ++d) {
      r[d] = x(p, d) - bc.point[d];
      along += r[d] * bc.normal[d];
    }
    double radial2 = 0;
    for (int d = 0; d < 3; ++d)
      radial2 += (r[d] - along * bc.normal[d]) * (r[d] - along * bc.normal[d]);
    if (std::abs(along) <= bc.half_height && radial2 <= bc.radius * bc.radius) chosen.push_back(p);
  }
  return chosen;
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
      impulses_.push_back({bc, ids_of(particles, select_in_box(particles, bc, !bc.has_box)), {}});
      break;
    case BoundaryKind::EnforceParticleTranslation:
      translations_.push_back({bc, ids_of(particles, select_in_box(particles, bc, false)), {}});
      break;
    case BoundaryKind::EnforceParticleVelocityRotation:
      rotations_.push_back({bc, ids_of(particles, select_in_cylinder(particles, bc)), {}});
      break;
    case BoundaryKind::ReleaseParticlesSequentially: {
      // Layer i (0 = the one at start_position) spans distances from end_position
      // along the axis in (L - i - 1, L - i] layer widths and is released at
      // start + (end - start) (i + 1) / L; particles beyond the span are free.
      int axis = 0;
      for (int d = 0; d < 3; ++d)
        if (bc.normal[d] != 0) axis = d;
      const double span = std::abs(bc.start_position - bc.end_position), width = span / bc.num_layers;
      auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.x);
      const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.id);
      Release release{bc, {}, {}, {}};
      for (int p = 0; p < particles.count; ++p) {
        const double distance = std::abs(x(p, axis) - bc.end_position);
        if (distance > span) continue;
        const int layer =
            std::min(bc.num_layers - 1, std::max(0, bc.num_layers - 1 - static_cast<int>(distance / width)));
        release.time_of_id[id(p)] = bc.start_time + (bc.end_time - bc.start_time) * (layer + 1) / bc.num_layers;
      }
      releases_.push_back(release);
      break;
    }
    default:
      grid_conditions_.push_back(bc);
    }
  }
  active_list_ = GridBoundaryList("boundary.active", grid_conditions_.size());
  active_mask_.assign(grid_conditions_.size(), false);
  select_local(particles);
}

void BoundaryRuntime::select_local(const Particles& particles) {
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.id);
  for (std::vector<Selection>* kind : {&impulses_, &translations_, &rotations_})
    for (Selection& s : *kind) {
      std::vector<int> local;
      for (int p = 0; p < particles.count; ++p)
        if (std::binary_search(s.ids.begin(), s.ids.end(), id(p))) local.push_back(p);
      s.particles = to_device(local, "boundary.selection");
    }
  for (Release& r : releases_) {
    std::vector<int> local;
    std::vector<double> times;
    for (int p = 0; p < particles.count; ++p)
      if (const auto it = r.time_of_id.find(id(p)); it != r.time_of_id.end()) {
        local.push_back(p);
        times.push_back(it->second);
      }
    r.particles = to_device(local, "boundary.release");
    r.release_time = to_device(times, "boundary.release_time");
  }
}

void BoundaryRuntime::share_selections(MPI_Comm comm) {
  auto share = [&](auto& values, MPI_Datatype type) {
    long long size = static_cast<long long>(values.size());
    MPI_Bcast(&size, 1, MPI_LONG_LONG, 0, comm);
    values.resize(size);
    MPI_Bcast(values.data(), static_cast<int>(size), type, 0, comm);
  };
  for (std::vector<Selection>* kind : {&impulses_, &translations_, &rotations_})
    for (Selection& s : *kind)
      share(s.ids, MPI_INT);
  for (Release& r : releases_) {
    std::vector<int> ids;
    std::vector<double> times;
    for (const auto& [id, time] : r.time_of_id) {
      ids.push_back(id);
      times.push_back(time);
    }
    share(ids, MPI_INT);
    share(times, MPI_DOUBLE);
    r.time_of_id.clear();
    for (std::size_t i = 0; i < ids.size(); ++i)
      r.time_of_id[ids[i]] = times[i];
  }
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
  for (const Selection& s : rotations_)
    if (in_window(s.condition, t)) state.prescribed = true;
  for (const Release& r : releases_)
    if (t >= r.condition.start_time - 1e-12 && t < r.condition.end_time) state.prescribed = true;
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
  if (state.prescribed) {
    auto flag = particles.prescribed;
    auto pv = particles.prescribed_velocity;
    auto v = particles.v, x = particles.x;
    auto c_apic = particles.C;
    // Rigid rotation about the axis plus translation along it: v = w n x (x - point) + s n,
    // with the rotation's velocity gradient w [n]x as the APIC matrix.
    for (const Selection& s : rotations_) {
      if (!in_window(s.condition, t)) continue;
      const BoundaryCondition& bc = s.condition;
      const Vec3 n = vec3(bc.normal[0], bc.normal[1], bc.normal[2]),
                 centre = vec3(bc.point[0], bc.point[1], bc.point[2]);
      const double omega = bc.rotation_scale, along = bc.translation_scale;
      const Mat3 spin = omega * skew(n);
      auto list = s.particles;
      Kokkos::parallel_for(
          "ipg::enforce_particle_velocity_rotation", Kokkos::RangePolicy<ExecSpace>(0, list.extent(0)),
          KOKKOS_LAMBDA(const int i) {
            const int p = list(i);
            const Vec3 r = vec3(x(p, 0), x(p, 1), x(p, 2)) - centre;
            const Vec3 vel = spin * r + along * n;
            flag(p) = 1;
            for (int d = 0; d < 3; ++d) {
              pv(p, d) = v(p, d) = vel[d];
              for (int e = 0; e < 3; ++e)
                c_apic(p, d, e) = spin(d, e);
            }
          });
    }
    // Particles of layers not yet released stay at rest.
    for (const Release& r : releases_) {
      auto list = r.particles;
      auto release_time = r.release_time;
      Kokkos::parallel_for(
          "ipg::release_particles_sequentially", Kokkos::RangePolicy<ExecSpace>(0, list.extent(0)),
          KOKKOS_LAMBDA(const int i) {
            if (t >= release_time(i)) return;
            const int p = list(i);
            flag(p) = 1;
            for (int d = 0; d < 3; ++d) {
              pv(p, d) = v(p, d) = 0;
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
  // A cuboid moves with its velocity inside its window (PhysGaussian's moving
  // Dirichlet box); with `reset` its nodes are then held at rest, where it stopped,
  // for 15 base steps.
  const double reset_span = 15.0 * base_dt_;
  auto resetting = [&](const BoundaryCondition& bc) {
    return bc.kind == BoundaryKind::Cuboid && bc.reset && t > bc.end_time && t <= bc.end_time + reset_span;
  };
  auto moving = [&](const BoundaryCondition& bc) {
    return bc.kind == BoundaryKind::Cuboid && (bc.velocity[0] != 0 || bc.velocity[1] != 0 || bc.velocity[2] != 0);
  };
  std::vector<bool> mask(grid_conditions_.size());
  bool changes_in_time = false;
  for (std::size_t i = 0; i < grid_conditions_.size(); ++i) {
    const BoundaryCondition& bc = grid_conditions_[i];
    mask[i] = in_window(bc, t) || resetting(bc);
    changes_in_time = changes_in_time || (mask[i] && moving(bc));
  }
  if (mask != active_mask_ || t == 0.0 || changes_in_time) {
    auto host = Kokkos::create_mirror_view(active_list_);
    int n = 0;
    for (std::size_t i = 0; i < grid_conditions_.size(); ++i) {
      if (!mask[i]) continue;
      const BoundaryCondition& bc = grid_conditions_[i];
      const bool at_rest = resetting(bc);
      const double travel = (at_rest ? bc.end_time : std::max(t, bc.start_time)) - bc.start_time;
      GridBoundary g;
      g.kind = static_cast<int>(bc.kind);
      for (int d = 0; d < 3; ++d) {
        g.point[d] = bc.point[d] + (moving(bc) ? travel * bc.velocity[d] : 0.0);
        g.size[d] = bc.size[d];
        g.normal[d] = bc.normal[d];
        g.velocity[d] = at_rest ? 0.0 : bc.velocity[d];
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

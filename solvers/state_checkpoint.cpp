#include "solvers/state_checkpoint.hpp"
#include "kernels/transfers.hpp"
#include <cstdio>
#include <stdexcept>

namespace ipg {
namespace {

template <class View> std::vector<double> host_values(const View& view) {
  const auto host = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
  return std::vector<double>(host.data(), host.data() + host.size());
}

// Visits the evolving per-particle arrays with their checkpoint names.
template <class Particle, class Visit> void for_each_evolving(Particle& p, const Visit& visit) {
  visit("x", p.x);
  visit("v", p.v);
  visit("a", p.a);
  visit("C", p.C);
  visit("F", p.F);
  if (p.has_plastic_state) {
    visit("plastic", p.plastic);
    visit("plastic_stress", p.plastic_stress);
  }
}

std::vector<int> host_ids(const Particles& p) {
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.id);
  return std::vector<int>(id.data(), id.data() + id.size());
}

// Rows of the checkpoint's array `name` (input order) into the particles of these ids.
template <class View>
void restore_rows(const Checkpoint& c, const std::string& name, const std::vector<int>& ids, long long total,
                  const View& view) {
  const auto it = c.real_arrays.find(name);
  if (it == c.real_arrays.end()) throw std::runtime_error("checkpoint has no particle array '" + name + "'");
  std::size_t width = 1;
  for (unsigned r = 1; r < View::rank; ++r)
    width *= view.extent(r);
  if (it->second.size() != static_cast<std::size_t>(total) * width)
    throw std::runtime_error("checkpoint's particle array '" + name + "' has " +
                             std::to_string(it->second.size()) + " values, this run needs " +
                             std::to_string(total * width));
  auto host = Kokkos::create_mirror_view(view);
  for (std::size_t p = 0; p < ids.size(); ++p)
    std::copy_n(it->second.data() + static_cast<std::size_t>(ids[p]) * width, width, host.data() + p * width);
  Kokkos::deep_copy(view, host);
}

} // namespace

void save_particle_state(const Particles& in_input_order, Checkpoint& c) {
  for_each_evolving(in_input_order,
                    [&](const char* name, const auto& view) { c.real_arrays[name] = host_values(view); });
  c.integer_arrays["id"] = host_ids(in_input_order);
}

void restore_particle_state(const Checkpoint& c, SimulationState& state) {
  const auto ids = c.integer_arrays.find("id");
  const long long total = state.global_particle_count;
  bool in_order = ids != c.integer_arrays.end() && static_cast<long long>(ids->second.size()) == total;
  for (long long i = 0; in_order && i < total; ++i)
    in_order = ids->second[i] == i;
  if (!in_order)
    throw std::runtime_error("checkpoint's particles are not this scene's (their count or ids differ: " +
                             std::to_string(ids == c.integer_arrays.end() ? 0 : ids->second.size()) + " against " +
                             std::to_string(total) + ")");
  const std::vector<int> local = host_ids(state.particles);
  bool stress_missing = false;
  for_each_evolving(state.particles, [&](const char* name, const auto& view) {
    // Checkpoints written before the stress was stored: it follows from F.
    if (std::string(name) == "plastic_stress" && !c.real_arrays.count(name))
      stress_missing = true;
    else
      restore_rows(c, name, local, total, view);
  });
  if (stress_missing) refresh_plastic_stress(state.particles, state.materials);
}

std::string run_signature(const SimulationState& state, const std::string& integrator) {
  // A wrapping sum of per-particle hashes: the same for any order and any ranks.
  const Particles& p = state.particles;
  const auto mass = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.mass);
  const auto mu = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.mu);
  const auto lambda = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.lambda);
  const auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  const auto material = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.material);
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.id);
  std::uint64_t sum = 0;
  for (int q = 0; q < p.count; ++q) {
    Fnv1a hash;
    const double values[6] = {mass(q), mu(q), lambda(q), x(q, 0), x(q, 1), x(q, 2)};
    const int labels[2] = {material(q), id(q)};
    hash.add(values, sizeof values);
    hash.add(labels, sizeof labels);
    sum += hash.value();
  }
  if (state.domain) sum = state.domain->wrapping_sum(sum);
  const SceneDescription& s = state.scene;
  char text[512];
  std::snprintf(text, sizeof text, "%s|%s|dt %.17g|frame_dt %.17g|n_grid %d|grid_lim %.17g|particles %lld|%016llx",
                s.name.c_str(), integrator.c_str(), s.substep_dt, s.frame_dt, s.n_grid, s.grid_lim,
                state.global_particle_count, static_cast<unsigned long long>(sum));
  return text;
}

} // namespace ipg

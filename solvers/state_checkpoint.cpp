#include "solvers/state_checkpoint.hpp"
#include <cstdio>
#include <stdexcept>

namespace ipg {
namespace {

template <class View> std::vector<double> host_values(const View& view) {
  const auto host = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
  return std::vector<double>(host.data(), host.data() + host.size());
}

template <class View> void restore_values(const Checkpoint& c, const std::string& name, const View& view) {
  const auto it = c.real_arrays.find(name);
  if (it == c.real_arrays.end()) throw std::runtime_error("checkpoint has no particle array '" + name + "'");
  if (it->second.size() != view.size())
    throw std::runtime_error("checkpoint's particle array '" + name + "' has " +
                             std::to_string(it->second.size()) + " values, this run needs " +
                             std::to_string(view.size()));
  auto host = Kokkos::create_mirror_view(view);
  std::copy(it->second.begin(), it->second.end(), host.data());
  Kokkos::deep_copy(view, host);
}

// Visits the evolving per-particle arrays with their checkpoint names.
template <class Particle, class Visit> void for_each_evolving(Particle& p, const Visit& visit) {
  visit("x", p.x);
  visit("v", p.v);
  visit("a", p.a);
  visit("C", p.C);
  visit("F", p.F);
  if (p.plastic.extent(0) > 0) visit("plastic", p.plastic);
}

std::vector<int> host_ids(const Particles& p) {
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.id);
  return std::vector<int>(id.data(), id.data() + id.size());
}

template <class View> void add_view(Fnv1a& hash, const View& view) {
  const auto host = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
  hash.add(host.data(), host.size() * sizeof(typename View::value_type));
}

} // namespace

void save_particle_state(const SimulationState& state, Checkpoint& c) {
  for_each_evolving(state.particles,
                    [&](const char* name, const auto& view) { c.real_arrays[name] = host_values(view); });
  c.integer_arrays["id"] = host_ids(state.particles);
}

void restore_particle_state(const Checkpoint& c, SimulationState& state) {
  const auto ids = c.integer_arrays.find("id");
  if (ids == c.integer_arrays.end() || ids->second != host_ids(state.particles))
    throw std::runtime_error("checkpoint's particles are not this scene's (their ids or order differ)");
  for_each_evolving(state.particles, [&](const char* name, const auto& view) { restore_values(c, name, view); });
}

std::string run_signature(const SimulationState& state, const std::string& integrator) {
  const Particles& p = state.particles;
  Fnv1a hash;
  for (const auto& view : {p.mass, p.mu, p.lambda})
    add_view(hash, view);
  add_view(hash, p.x);
  add_view(hash, p.material);
  add_view(hash, p.id);
  const SceneDescription& s = state.scene;
  char text[512];
  std::snprintf(text, sizeof text, "%s|%s|dt %.17g|frame_dt %.17g|n_grid %d|grid_lim %.17g|particles %d|%016llx",
                s.name.c_str(), integrator.c_str(), s.substep_dt, s.frame_dt, s.n_grid, s.grid_lim, p.count,
                static_cast<unsigned long long>(hash.value()));
  return text;
}

} // namespace ipg

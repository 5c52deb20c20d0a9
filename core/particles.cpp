#include "core/particles.hpp"
#include <stdexcept>

namespace ipg {

void Particles::allocate(int n, int n_colour) {
  count = n;
  colour_coefficients = n_colour;
  x = decltype(x)("particles.x", n);
  v = decltype(v)("particles.v", n);
  a = decltype(a)("particles.a", n);
  C = decltype(C)("particles.C", n);
  F = decltype(F)("particles.F", n);
  plastic = decltype(plastic)();
  plastic_stress = decltype(plastic_stress)();
  has_plastic_state = false;
  volume0 = decltype(volume0)("particles.volume0", n);
  mass = decltype(mass)("particles.mass", n);
  mu = decltype(mu)("particles.mu", n);
  lambda = decltype(lambda)("particles.lambda", n);
  material = decltype(material)("particles.material", n);
  cov0 = decltype(cov0)("particles.cov0", n);
  opacity = decltype(opacity)("particles.opacity", n);
  colour = decltype(colour)("particles.colour", n, n_colour);
  external_force = decltype(external_force)("particles.external_force", n);
  prescribed = decltype(prescribed)("particles.prescribed", n);
  prescribed_velocity = decltype(prescribed_velocity)("particles.prescribed_velocity", n);
  id = decltype(id)("particles.id", n);
  auto ids = id;
  Kokkos::parallel_for(
      "ipg::particle_ids", Kokkos::RangePolicy<ExecSpace>(0, n), KOKKOS_LAMBDA(const int p) { ids(p) = p; });
}

void Particles::allocate_plastic_state() {
  plastic = decltype(plastic)("particles.plastic", count);
  plastic_stress = decltype(plastic_stress)("particles.plastic_stress", count);
  has_plastic_state = true;
}

namespace {
template <class View> void permute_view(View& view, const DeviceView<int*>& order, int count) {
  if (view.extent(0) != static_cast<std::size_t>(count))
    return; // not allocated (an elastic scene's plastic state)
  const auto alloc = Kokkos::view_alloc(Kokkos::WithoutInitializing, view.label());
  View out;
  if constexpr (View::rank_dynamic == 2)
    out = View(alloc, order.extent(0), view.extent(1));
  else
    out = View(alloc, order.extent(0));
  auto in = view;
  Kokkos::parallel_for(
      "ipg::permute_particles", Kokkos::RangePolicy<ExecSpace>(0, order.extent(0)), KOKKOS_LAMBDA(const int q) {
        const int from = order(q);
        if constexpr (View::rank == 1) {
          out(q) = in(from);
        } else if constexpr (View::rank == 2) {
          for (std::size_t a = 0; a < in.extent(1); ++a)
            out(q, a) = in(from, a);
        } else {
          for (std::size_t a = 0; a < in.extent(1); ++a)
            for (std::size_t b = 0; b < in.extent(2); ++b)
              out(q, a, b) = in(from, a, b);
        }
      });
  view = out;
}
} // namespace

void Particles::permute_in_place(const DeviceView<int*>& order, DeviceView<double*>& scratch) {
  if (static_cast<int>(order.extent(0)) != count)
    throw std::logic_error("Particles::permute_in_place: the order is not a permutation of all particles");
  for_each_particle_array(
      [&](const char*, auto& view) {
        using Value = typename std::decay_t<decltype(view)>::value_type;
        if (view.extent(0) != static_cast<std::size_t>(count) || count == 0) return; // not allocated
        const std::size_t width = view.size() / count;
        const std::size_t doubles = (view.size() * sizeof(Value) + sizeof(double) - 1) / sizeof(double);
        if (scratch.extent(0) < doubles)
          scratch = DeviceView<double*>(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::permute_scratch"),
                                        doubles);
        Value* data = view.data();
        Value* copy = reinterpret_cast<Value*>(scratch.data());
        Kokkos::parallel_for(
            "ipg::permute_gather", Kokkos::RangePolicy<ExecSpace>(0, count), KOKKOS_LAMBDA(const int q) {
              const Value* from = data + static_cast<std::size_t>(order(q)) * width;
              for (std::size_t e = 0; e < width; ++e)
                copy[q * width + e] = from[e];
            });
        Kokkos::parallel_for(
            "ipg::permute_store", Kokkos::RangePolicy<ExecSpace>(0, count), KOKKOS_LAMBDA(const int q) {
              for (std::size_t e = 0; e < width; ++e)
                data[q * width + e] = copy[q * width + e];
            });
      },
      *this);
}

void Particles::permute(const DeviceView<int*>& order) {
  for_each_particle_array([&](const char*, auto& view) { permute_view(view, order, count); }, *this);
  count = static_cast<int>(order.extent(0));
}

} // namespace ipg

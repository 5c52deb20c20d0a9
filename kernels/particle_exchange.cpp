#include "kernels/particle_exchange.hpp"
#include "core/math3.hpp"
#include <stdexcept>
#include <string>

namespace ipg {
namespace {

// Doubles per particle of one array (a row of a LayoutRight view is contiguous).
template <class View> int element_width(const View& view) {
  int width = 1;
  for (unsigned r = 1; r < View::rank; ++r)
    width *= static_cast<int>(view.extent(r));
  return width;
}

bool present(const char* name, const Particles& particles) {
  return !is_plastic_array(name) || particles.has_plastic_state;
}

} // namespace

int particle_row_width(const Particles& particles) {
  int width = 0;
  for_each_particle_array(
      [&](const char* name, const auto& view) {
        if (present(name, particles)) width += element_width(view);
      },
      particles);
  return width;
}

void pack_particle_rows(const Particles& particles, const DeviceView<int*>& rows,
                        const DeviceView<double*>& buffer) {
  const int row_width = particle_row_width(particles);
  int offset = 0;
  for_each_particle_array(
      [&](const char* name, const auto& view) {
        if (!present(name, particles)) return;
        const int width = element_width(view), at = offset;
        const auto* data = view.data();
        Kokkos::parallel_for(
            "ipg::pack_particles", Kokkos::RangePolicy<ExecSpace>(0, rows.extent(0)), KOKKOS_LAMBDA(const int i) {
              const std::size_t from = static_cast<std::size_t>(rows(i)) * width;
              for (int e = 0; e < width; ++e)
                buffer(static_cast<std::size_t>(i) * row_width + at + e) = static_cast<double>(data[from + e]);
            });
        offset += width;
      },
      particles);
}

Particles unpack_particle_rows(const DeviceView<double*>& buffer, int count, const Particles& like) {
  Particles out;
  out.allocate(count, like.colour_coefficients);
  if (like.has_plastic_state) out.allocate_plastic_state();
  const int row_width = particle_row_width(out);
  int offset = 0;
  for_each_particle_array(
      [&](const char* name, auto& view) {
        if (!present(name, out)) return;
        using Value = typename std::decay_t<decltype(view)>::value_type;
        const int width = element_width(view), at = offset;
        Value* data = view.data();
        Kokkos::parallel_for(
            "ipg::unpack_particles", Kokkos::RangePolicy<ExecSpace>(0, count), KOKKOS_LAMBDA(const int i) {
              for (int e = 0; e < width; ++e)
                data[static_cast<std::size_t>(i) * width + e] =
                    static_cast<Value>(buffer(static_cast<std::size_t>(i) * row_width + at + e));
            });
        offset += width;
      },
      out);
  return out;
}

Particles pick_particles(const Particles& a, const Particles& b, const DeviceView<int*>& order) {
  if (a.colour_coefficients != b.colour_coefficients || a.has_plastic_state != b.has_plastic_state)
    throw std::logic_error("pick_particles: the two sets are laid out differently");
  Particles out;
  out.allocate(static_cast<int>(order.extent(0)), a.colour_coefficients);
  if (a.has_plastic_state) out.allocate_plastic_state();
  const int split = a.count;
  for_each_particle_array(
      [&](const char* name, auto& to, const auto& first, const auto& second) {
        if (!present(name, out)) return;
        const int width = element_width(to);
        auto* data = to.data();
        const auto* head = first.data();
        const auto* tail = second.data();
        Kokkos::parallel_for(
            "ipg::pick_particles", Kokkos::RangePolicy<ExecSpace>(0, out.count), KOKKOS_LAMBDA(const int q) {
              const int from = order(q);
              const auto* row = from < split ? head + static_cast<std::size_t>(from) * width
                                             : tail + static_cast<std::size_t>(from - split) * width;
              for (int e = 0; e < width; ++e)
                data[static_cast<std::size_t>(q) * width + e] = row[e];
            });
      },
      out, a, b);
  return out;
}

namespace {
// A particle's cell, clamped into the grid (a non-finite position goes to cell 0; the
// step reports it).
KOKKOS_INLINE_FUNCTION void clamped_cell(double x, double y, double z, double inv_h, int last_cell, int cell[3]) {
  const double scaled[3] = {x * inv_h, y * inv_h, z * inv_h};
  for (int a = 0; a < 3; ++a)
    cell[a] = scaled[a] >= 0 && scaled[a] < last_cell ? static_cast<int>(scaled[a])
              : scaled[a] >= 0                        ? last_cell
                                                      : 0;
}
} // namespace

std::vector<long long> particles_per_layer(const Grid& grid, const Particles& particles, int axis,
                                           const CellBox* within) {
  DeviceView<long long*> counts("ipg::layer_counts", grid.n);
  auto x = particles.x;
  const double inv_h = grid.inv_h;
  const int last_cell = grid.n - 1;
  CellBox box;
  for (int a = 0; a < 3; ++a)
    box.hi[a] = grid.n;
  if (within) box = *within;
  Kokkos::parallel_for(
      "ipg::count_layers", Kokkos::RangePolicy<ExecSpace>(0, particles.count), KOKKOS_LAMBDA(const int p) {
        int cell[3];
        clamped_cell(x(p, 0), x(p, 1), x(p, 2), inv_h, last_cell, cell);
        if (box.contains(cell)) Kokkos::atomic_add(&counts(cell[axis]), 1LL);
      });
  const auto host = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), counts);
  return std::vector<long long>(host.data(), host.data() + host.extent(0));
}

std::vector<int> particle_destinations(const Grid& grid, const Particles& particles,
                                       const DeviceView<CellBox*>& boxes, DeviceView<int*>& destination) {
  const int ranks = static_cast<int>(boxes.extent(0));
  if (destination.extent(0) < static_cast<std::size_t>(particles.count))
    destination = DeviceView<int*>(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::particle_destinations"),
                                   particles.count);
  DeviceView<int*> counts("ipg::destination_counts", ranks);
  auto x = particles.x;
  auto out = destination;
  const double inv_h = grid.inv_h;
  const int last_cell = grid.n - 1;
  Kokkos::parallel_for(
      "ipg::particle_destinations", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
      KOKKOS_LAMBDA(const int p) {
        int cell[3];
        clamped_cell(x(p, 0), x(p, 1), x(p, 2), inv_h, last_cell, cell);
        int owner = 0; // the boxes tile the grid; a linear search is enough for a few dozen ranks
        while (owner + 1 < ranks && !boxes(owner).contains(cell))
          ++owner;
        out(p) = owner;
        Kokkos::atomic_add(&counts(owner), 1);
      });
  const auto host = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), counts);
  return std::vector<int>(host.data(), host.data() + ranks);
}

DeviceView<int*> rows_leaving(const DeviceView<int*>& destination, int me, const std::vector<int>& first) {
  const auto host_destination = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), destination);
  std::vector<int> next(first);
  int leaving = 0;
  for (std::size_t r = 0; r + 1 < first.size(); ++r)
    leaving += first[r + 1] - first[r];
  DeviceView<int*> rows(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::rows_leaving"), leaving);
  auto host_rows = Kokkos::create_mirror_view(rows);
  for (std::size_t p = 0; p < host_destination.extent(0) && leaving > 0; ++p)
    if (host_destination(p) != me) host_rows(next[host_destination(p)]++) = static_cast<int>(p);
  Kokkos::deep_copy(rows, host_rows);
  return rows;
}

void staying_and_arrived(const Particles& mine, const Particles& arrived, const DeviceView<int*>& destination,
                         int me, DeviceView<int*>& keep, DeviceView<int*>& material) {
  const int n = mine.count, total = mine.count + arrived.count;
  keep = DeviceView<int*>(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::keep"), total);
  material = DeviceView<int*>(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::material"), total);
  auto kept = keep, of = material;
  auto here = mine.material, there = arrived.material;
  Kokkos::parallel_for(
      "ipg::staying_and_arrived", Kokkos::RangePolicy<ExecSpace>(0, total), KOKKOS_LAMBDA(const int q) {
        kept(q) = q >= n || destination(q) == me;
        of(q) = q < n ? here(q) : there(q - n);
      });
}

DeviceView<int*> group_by_material(const DeviceView<int*>& material_of, const DeviceView<int*>& keep,
                                   std::vector<MaterialRange>& materials) {
  const auto material = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), material_of);
  const auto kept = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), keep);
  int largest = 0;
  for (const MaterialRange& range : materials)
    largest = std::max(largest, range.material);
  std::vector<int> range_of(largest + 1, -1);
  for (std::size_t r = 0; r < materials.size(); ++r) {
    if (range_of[materials[r].material] >= 0)
      throw std::logic_error("group_by_material: material " + std::to_string(materials[r].material) +
                             " has two particle ranges");
    range_of[materials[r].material] = static_cast<int>(r);
  }
  std::vector<std::vector<int>> rows(materials.size());
  if (material.extent(0) < kept.extent(0)) throw std::logic_error("group_by_material: fewer materials than flags");
  for (std::size_t q = 0; q < kept.extent(0); ++q) {
    if (!kept(q)) continue;
    const int m = material(q);
    if (m < 0 || m > largest || range_of[m] < 0)
      throw std::logic_error("group_by_material: particle of unknown material " + std::to_string(m));
    rows[range_of[m]].push_back(static_cast<int>(q));
  }
  std::size_t total = 0;
  for (const auto& r : rows)
    total += r.size();
  DeviceView<int*> order(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::material_order"), total);
  auto host = Kokkos::create_mirror_view(order);
  int next = 0;
  for (std::size_t r = 0; r < materials.size(); ++r) {
    materials[r].begin = next;
    for (int q : rows[r])
      host(next++) = q;
    materials[r].end = next;
  }
  Kokkos::deep_copy(order, host);
  return order;
}

} // namespace ipg

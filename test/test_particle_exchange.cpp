// Whole particles as rows (kernels/particle_exchange.hpp), as migration and gathering
// use them: every array survives a round trip bit for bit, concatenation and grouping by
// material keep order, a permutation may pick a subset.
#include "kernels/particle_exchange.hpp"
#include "test/test_helpers.hpp"
#include <gtest/gtest.h>
#include <string>

namespace ipg {
namespace {

// Random particles with every array filled (two materials, plastic state, 4 colour
// coefficients), so a dropped or shifted array shows.
Particles rich_particles(int n, unsigned seed) {
  Particles p = test_support::random_particles(n, 0.2, 1.8, seed);
  Particles out;
  out.allocate(n, 4);
  out.allocate_plastic_state();
  for_each_particle_array(
      [&](const char* name, auto& to, const auto& from) {
        const std::string array(name);
        auto host = Kokkos::create_mirror_view(to);
        const auto source = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), from);
        for (std::size_t i = 0; i < host.size(); ++i) {
          using Value = typename decltype(host)::value_type;
          const bool copied = array == "x" || array == "v" || array == "C" || array == "F" || array == "mass";
          host.data()[i] =
              copied && i < source.size() ? source.data()[i] : static_cast<Value>((i * 7 + seed) % 97) / Value(8);
        }
        if (array == "material")
          for (int q = 0; q < n; ++q)
            host.data()[q] = (q * 5 + static_cast<int>(seed)) % 3 == 0 ? 1 : 0;
        if (array == "id")
          for (int q = 0; q < n; ++q)
            host.data()[q] = q;
        Kokkos::deep_copy(to, host);
      },
      out, p);
  return out;
}

template <class A, class B>
void expect_rows_equal(const A& a, int row_a, const B& b, int row_b, const char* name) {
  const auto ha = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), a);
  const auto hb = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), b);
  const std::size_t width = ha.extent(0) > 0 ? ha.size() / ha.extent(0) : 0;
  for (std::size_t e = 0; e < width; ++e)
    ASSERT_EQ(ha.data()[row_a * width + e], hb.data()[row_b * width + e]) << name << " element " << e;
}

// Particle row_a of a equals particle row_b of b in every array.
void expect_particle_equal(const Particles& a, int row_a, const Particles& b, int row_b) {
  for_each_particle_array(
      [&](const char* name, const auto& va, const auto& vb) { expect_rows_equal(va, row_a, vb, row_b, name); }, a,
      b);
}

TEST(ParticleExchange, RowsRoundTripEveryArray) {
  const Particles p = rich_particles(500, 3);
  // x v a, C F, plastic, plastic_stress, volume0 mass mu lambda material, cov0, opacity,
  // colour, external_force, prescribed, prescribed_velocity, id
  EXPECT_EQ(particle_row_width(p), 9 + 18 + 1 + 6 + 5 + 9 + 1 + 4 + 3 + 1 + 3 + 1);
  const std::vector<int> picked = {499, 0, 17, 17, 250};
  DeviceView<int*> rows("rows", picked.size());
  auto host = Kokkos::create_mirror_view(rows);
  for (std::size_t i = 0; i < picked.size(); ++i)
    host(i) = picked[i];
  Kokkos::deep_copy(rows, host);
  DeviceView<double*> buffer("buffer", picked.size() * particle_row_width(p));
  pack_particle_rows(p, rows, buffer);
  const Particles back = unpack_particle_rows(buffer, static_cast<int>(picked.size()), p);
  ASSERT_EQ(back.count, 5);
  EXPECT_TRUE(back.has_plastic_state);
  EXPECT_EQ(back.colour_coefficients, 4);
  for (std::size_t i = 0; i < picked.size(); ++i)
    expect_particle_equal(back, static_cast<int>(i), p, picked[i]);
}

// Every particle of a, then b's.
Particles concatenate(const Particles& a, const Particles& b) {
  DeviceView<int*> order("order", a.count + b.count);
  Kokkos::parallel_for(
      "test::iota", Kokkos::RangePolicy<ExecSpace>(0, a.count + b.count),
      KOKKOS_LAMBDA(const int q) { order(q) = q; });
  return pick_particles(a, b, order);
}

TEST(ParticleExchange, PickFromTwoSetsThenGroupByMaterialKeepsOrderAndDropsTheUnkept) {
  const Particles a = rich_particles(300, 5), b = rich_particles(200, 9);
  const Particles both = concatenate(a, b);
  ASSERT_EQ(both.count, 500);
  expect_particle_equal(both, 0, a, 0);
  expect_particle_equal(both, 299, a, 299);
  expect_particle_equal(both, 300, b, 0);
  expect_particle_equal(both, 499, b, 199);

  // Keep every particle but each third; material 0's range, then material 1's.
  DeviceView<int*> keep("keep", both.count);
  auto host_keep = Kokkos::create_mirror_view(keep);
  for (int q = 0; q < both.count; ++q)
    host_keep(q) = q % 3 != 0;
  Kokkos::deep_copy(keep, host_keep);
  std::vector<MaterialRange> materials(2);
  materials[0].material = 0;
  materials[1].material = 1;
  Particles grouped = both;
  grouped.permute(group_by_material(both.material, keep, materials));
  const auto material = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), both.material);
  std::vector<int> expected;
  for (int m = 0; m < 2; ++m)
    for (int q = 0; q < both.count; ++q)
      if (host_keep(q) && material(q) == m) expected.push_back(q);
  ASSERT_EQ(grouped.count, static_cast<int>(expected.size()));
  EXPECT_EQ(materials[0].begin, 0);
  EXPECT_EQ(materials[0].end, materials[1].begin);
  EXPECT_EQ(materials[1].end, grouped.count);
  EXPECT_GT(materials[0].end, 0);
  EXPECT_LT(materials[0].end, grouped.count);
  for (int q = 0; q < grouped.count; ++q)
    expect_particle_equal(grouped, q, both, expected[q]);
  // The same order picked straight from the two sets.
  std::vector<MaterialRange> again = materials;
  const Particles picked = pick_particles(a, b, group_by_material(both.material, keep, again));
  ASSERT_EQ(picked.count, grouped.count);
  for (int q = 0; q < picked.count; ++q)
    expect_particle_equal(picked, q, grouped, q);
}

TEST(ParticleExchange, LayersCountEveryParticleOnce) {
  const Particles p = rich_particles(1000, 11);
  const Grid grid(40, 2.0);
  const auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  for (int axis = 0; axis < 3; ++axis) {
    const std::vector<long long> per_layer = particles_per_layer(grid, p, axis);
    ASSERT_EQ(static_cast<int>(per_layer.size()), grid.n);
    std::vector<long long> expected(grid.n, 0);
    for (int q = 0; q < p.count; ++q)
      ++expected[static_cast<int>(x(q, axis) / grid.h)];
    EXPECT_EQ(per_layer, expected) << "axis " << axis;
  }
  // Within a box: only its particles, by layer along y.
  CellBox box;
  box.lo[0] = 5, box.lo[1] = 0, box.lo[2] = 10;
  box.hi[0] = 30, box.hi[1] = 40, box.hi[2] = 25;
  const std::vector<long long> inside = particles_per_layer(grid, p, 1, &box);
  std::vector<long long> expected(grid.n, 0);
  for (int q = 0; q < p.count; ++q) {
    const int cell[3] = {static_cast<int>(x(q, 0) / grid.h), static_cast<int>(x(q, 1) / grid.h),
                         static_cast<int>(x(q, 2) / grid.h)};
    if (box.contains(cell)) ++expected[cell[1]];
  }
  EXPECT_EQ(inside, expected);
}

TEST(ParticleExchange, DestinationsAreTheBoxesHoldingTheCells) {
  const Particles p = rich_particles(1000, 12);
  const Grid grid(40, 2.0);
  // Four boxes tiling the grid: x < 20 | x >= 20, then y < 10 | y >= 10 on the right.
  DeviceView<CellBox*> boxes("test.boxes", 3);
  auto host_boxes = Kokkos::create_mirror_view(boxes);
  for (int b = 0; b < 3; ++b)
    for (int a = 0; a < 3; ++a)
      host_boxes(b).lo[a] = 0, host_boxes(b).hi[a] = grid.n;
  host_boxes(0).hi[0] = 20;
  host_boxes(1).lo[0] = 20, host_boxes(1).hi[1] = 10;
  host_boxes(2).lo[0] = 20, host_boxes(2).lo[1] = 10;
  Kokkos::deep_copy(boxes, host_boxes);
  DeviceView<int*> destination;
  const std::vector<int> counts = particle_destinations(grid, p, boxes, destination);
  const auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  const auto to = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), destination);
  std::vector<int> expected(3, 0);
  for (int q = 0; q < p.count; ++q) {
    const int i = static_cast<int>(x(q, 0) / grid.h), j = static_cast<int>(x(q, 1) / grid.h);
    const int owner = i < 20 ? 0 : j < 10 ? 1 : 2;
    ASSERT_EQ(to(q), owner) << "particle " << q;
    ++expected[owner];
  }
  EXPECT_EQ(counts, expected);
}

} // namespace
} // namespace ipg

#include "kernels/implicit_kernels.hpp"
#include "kernels/boundary_rules.hpp"
#include "kernels/bspline.hpp"
#include "kernels/material_point.hpp"
#include "kernels/view_access.hpp"
#include <algorithm>
#include <cmath>
#include <cstddef>

namespace ipg {
namespace {

// Calls body(node, local_i, local_j, local_k, w, grad) over a particle's stencil.
template <class Shape, class Body>
KOKKOS_INLINE_FUNCTION void for_stencil(const Grid& grid, const Stencil<Shape>& st, Body&& body) {
  constexpr int S = Shape::support;
  int line[S][S];
  grid.stencil_lines<S>(st.base, line);
  for (int i = 0; i < S; ++i)
    for (int j = 0; j < S; ++j)
      for (int k = 0; k < S; ++k)
        body(line[i][j] + k, i, j, k, st.weight(i, j, k), st.gradient(i, j, k));
}

template <class Function> void dispatch_shape(ShapeFunction shape, Function&& f) {
  if (shape == ShapeFunction::CubicBSpline)
    f(CubicBSpline{});
  else
    f(QuadraticBSpline{});
}

// The sum over a node's 3 x 3 neighbour blocks (9 consecutive values each, column
// after column: block k at v + 9 k) times the three consecutive entries of p they
// multiply (at p + column[3 k]): y = sum_k B_k p_k. Four-wide vectors hold a block's
// column (the fourth lane is ignored), and six sums (two blocks per pass) keep the
// adds' latency off the critical path: the scalar loop was bound by its loads and by
// one chain of adds per row.
typedef double Lane4 __attribute__((vector_size(32)));
KOKKOS_INLINE_FUNCTION Lane4 load4(const double* x) {
  Lane4 r;
  __builtin_memcpy(&r, x, sizeof(r));
  return r;
}
KOKKOS_INLINE_FUNCTION void block_row_sums(const double* v, const int* column, const double* p, std::size_t blocks,
                                           double y[3]) {
  Lane4 a0 = {0, 0, 0, 0}, a1 = a0, a2 = a0, b0 = a0, b1 = a0, b2 = a0;
  std::size_t k = 0;
  for (; k + 2 <= blocks; k += 2) {
    const double* u = v + 9 * k;
    const double* pu = p + column[3 * k];
    const double* pw = p + column[3 * k + 3];
    a0 += load4(u) * pu[0];
    a1 += load4(u + 3) * pu[1];
    a2 += load4(u + 6) * pu[2];
    b0 += load4(u + 9) * pw[0];
    b1 += load4(u + 12) * pw[1];
    // The last column via values 14..17, shifted: value 18 may lie past the array.
    b2 += __builtin_shufflevector(load4(u + 14), load4(u + 14), 1, 2, 3, 3) * pw[2];
  }
  if (k < blocks) {
    const double* u = v + 9 * k;
    const double* pu = p + column[3 * k];
    a0 += load4(u) * pu[0];
    a1 += load4(u + 3) * pu[1];
    a2 += __builtin_shufflevector(load4(u + 5), load4(u + 5), 1, 2, 3, 3) * pu[2];
  }
  const Lane4 sum = (a0 + b0) + (a1 + b1) + (a2 + b2);
  y[0] = sum[0];
  y[1] = sum[1];
  y[2] = sum[2];
}

// Where the rows of one free node keep their values in an assembled H: the entry of
// component a's row at column position m (within the node's column list) is
// values(start[a] + stride * m); start[a] = -1 where component a has no row (fixed, in
// the free-DOF layout). `count`: the node's rows, `first_row` the first of them.
struct NodeRowEntries {
  std::ptrdiff_t start[3];
  int stride = 1, count = 0, first_row = -1;
};
template <class Dof, class Rows>
KOKKOS_INLINE_FUNCTION NodeRowEntries node_row_entries(const Dof& dof, const Rows& rows, bool blocks,
                                                       bool interleaved, int node, int fi) {
  NodeRowEntries e;
  int row[3];
  for (int a = 0; a < 3; ++a) {
    row[a] = blocks ? 3 * fi + a : dof(node, a);
    e.start[a] = row[a] < 0 ? -1 : e.count++;
  }
  e.first_row = blocks ? 3 * fi : row[0] >= 0 ? row[0] : row[1] >= 0 ? row[1] : row[2];
  const std::ptrdiff_t group = static_cast<std::ptrdiff_t>(rows(e.first_row));
  e.stride = interleaved ? e.count : 1;
  for (int a = 0; a < 3; ++a)
    if (e.start[a] >= 0) e.start[a] = interleaved ? group + e.start[a] : static_cast<std::ptrdiff_t>(rows(row[a]));
  return e;
}

void scatter_free_to_nodes(const ImplicitGrid& ig, const ConstFreeVector& x,
                           const DeviceView<double* [3]>& field) {
  auto node = ig.free_dof_node, comp = ig.free_dof_component;
  Kokkos::parallel_for(
      "ipg::scatter_free_to_nodes", Kokkos::RangePolicy<ExecSpace>(0, ig.free_dofs),
      KOKKOS_LAMBDA(const int i) { field(node(i), comp(i)) = x(i); });
}

// Zeroes a node field at the free DOFs only: scatters may leave other entries
// stale, but nothing reads them.
void zero_free_entries(const ImplicitGrid& ig, const DeviceView<double* [3]>& field) {
  auto node = ig.free_dof_node, comp = ig.free_dof_component;
  Kokkos::parallel_for(
      "ipg::zero_free_entries", Kokkos::RangePolicy<ExecSpace>(0, ig.free_dofs),
      KOKKOS_LAMBDA(const int i) { field(node(i), comp(i)) = 0.0; });
}

// field <- P field at the oblique slip nodes (P = I - n n^T).
void project_oblique_nodes(const ImplicitGrid& ig, const DeviceView<double* [3]>& field) {
  if (ig.oblique_count == 0) return;
  auto list = ig.oblique_nodes;
  auto normal = ig.slip_normal;
  Kokkos::parallel_for(
      "ipg::project_oblique_nodes", Kokkos::RangePolicy<ExecSpace>(0, ig.oblique_count),
      KOKKOS_LAMBDA(const int o) {
        const int node = list(o);
        double along = 0;
        for (int d = 0; d < 3; ++d)
          along += field(node, d) * normal(node, d);
        for (int d = 0; d < 3; ++d)
          field(node, d) -= along * normal(node, d);
      });
}

// The normal displacement at an oblique slip node that gives zero normal velocity at
// the step's end: (v_hist + S du) . n = 0.
KOKKOS_INLINE_FUNCTION double oblique_target(const DeviceView<double* [3]>& v_hist,
                                             const DeviceView<double* [3]>& normal, int node, double s) {
  double target = 0;
  for (int d = 0; d < 3; ++d)
    target -= v_hist(node, d) * normal(node, d) / s;
  return target;
}

// At every oblique slip node of a free-DOF vector: y <- P y + value(node) n, the
// tangential part kept and the normal one replaced.
template <class Value>
void replace_oblique_normal(const ImplicitGrid& ig, const char* label, const FreeVector& y, const Value& value) {
  if (ig.oblique_count == 0) return;
  auto list = ig.oblique_nodes;
  auto normal = ig.slip_normal;
  auto dof = ig.dof;
  Kokkos::parallel_for(
      label, Kokkos::RangePolicy<ExecSpace>(0, ig.oblique_count), KOKKOS_LAMBDA(const int o) {
        const int node = list(o);
        double along = 0;
        for (int d = 0; d < 3; ++d)
          along += y(dof(node, d)) * normal(node, d);
        const double replacement = value(node);
        for (int d = 0; d < 3; ++d)
          y(dof(node, d)) += (replacement - along) * normal(node, d);
      });
}

} // namespace

void ImplicitGrid::fit(const Grid& grid) {
  if (static_cast<int>(dof.extent(0)) >= grid.node_count()) return;
  const int n = grown_capacity(grid.node_count());
  v_n = decltype(v_n)("implicit.v_n", n);
  a_n = decltype(a_n)("implicit.a_n", n);
  f_ext = decltype(f_ext)("implicit.f_ext", n);
  du_star = decltype(du_star)("implicit.du_star", n);
  v_hist = decltype(v_hist)("implicit.v_hist", n);
  du = decltype(du)("implicit.du", n);
  direction = decltype(direction)("implicit.direction", n);
  force = decltype(force)("implicit.force", n);
  dof = decltype(dof)("implicit.dof", n);
  Kokkos::deep_copy(dof, kInactiveDof);
  previous_dof = decltype(previous_dof)("implicit.previous_dof", n);
  free_node_index = decltype(free_node_index)("implicit.free_node_index", n);
  block_inverse = decltype(block_inverse)("implicit.block_inverse", n);
  slip_normal = decltype(slip_normal)("implicit.slip_normal", n);
  contact_normal = decltype(contact_normal)("implicit.contact_normal", n);
  friction_force = decltype(friction_force)("implicit.friction_force", n);
  contact_kind = decltype(contact_kind)("implicit.contact_kind", n);
  contact_state = decltype(contact_state)("implicit.contact_state", n);
  contact_friction = decltype(contact_friction)("implicit.contact_friction", n);
  paper_diagonal = decltype(paper_diagonal)("implicit.paper_diagonal", n);
}

void ImplicitParticles::allocate(int count) {
  F_trial = decltype(F_trial)("implicit.F_trial", count);
  base_gradient = decltype(base_gradient)("implicit.base_gradient", count);
  tangent = decltype(tangent)("implicit.tangent", count);
}

void implicit_prepare_grid(const Grid& grid, const GridFields& fields, ImplicitGrid& ig,
                           const NewmarkParameters& nm, const Vec3& gravity) {
  auto mass = fields.mass;
  auto momentum = fields.momentum, particle_force = fields.force, ma = fields.acceleration;
  ig.mass = fields.mass;
  auto v_n = ig.v_n, a_n = ig.a_n, f_ext = ig.f_ext, du_star = ig.du_star, v_hist = ig.v_hist, du = ig.du;
  const double dt = nm.dt, beta = nm.beta, gamma = nm.gamma, lever = nm.impulse_lever;
  const bool carry = nm.carry_acceleration, recompute = nm.recompute_acceleration;
  Kokkos::parallel_for(
      "ipg::implicit_prepare_grid", Kokkos::RangePolicy<ExecSpace>(0, grid.node_count()),
      KOKKOS_LAMBDA(const int node) {
        const double m = mass(node);
        for (int d = 0; d < 3; ++d) {
          if (m <= 0) {
            v_n(node, d) = a_n(node, d) = f_ext(node, d) = du_star(node, d) = v_hist(node, d) = 0;
            du(node, d) = 0;
            continue;
          }
          // An impulse is not a force constant over the step (that would place its
          // momentum at the step's middle): v_n is the velocity after it, and the
          // displacement carries it only for the lever's share of the step.
          const double jump = dt * particle_force(node, d) / m;
          const double v = momentum(node, d) / m + jump;
          f_ext(node, d) = m * gravity[d];
          const double a = recompute ? (ma(node, d) + f_ext(node, d)) / m : carry ? ma(node, d) / m : 0.0;
          v_n(node, d) = v;
          a_n(node, d) = a;
          du_star(node, d) = dt * (v - (1.0 - lever) * jump) + dt * dt * (0.5 - beta) * a;
          v_hist(node, d) = v + dt * (1.0 - gamma) * a - gamma / (beta * dt) * du_star(node, d);
        }
      });
}

bool classify_dofs(const Grid& grid, const GridFields& fields, ImplicitGrid& ig, const NewmarkParameters& nm,
                   const GridBoundaryList& boundaries, int boundary_count, bool prescribed) {
  const int nodes = grid.node_count();
  Kokkos::deep_copy(ig.previous_dof, ig.dof);
  auto previous = ig.previous_dof;
  // Directions are scattered onto free DOFs only; the rest stay zero all step.
  Kokkos::deep_copy(ig.direction, 0.0);
  auto mass = fields.mass, pmass = fields.prescribed_mass;
  auto pmomentum = fields.prescribed_momentum;
  auto v_n = ig.v_n, f_ext = ig.f_ext, v_hist = ig.v_hist, du = ig.du;
  auto dof = ig.dof;
  auto slip = ig.slip_normal;
  auto contact_kind = ig.contact_kind, contact_state = ig.contact_state;
  auto contact_normal = ig.contact_normal;
  auto contact_friction = ig.contact_friction;
  const double dt = nm.dt, s = nm.velocity_scale(), mass_floor = nm.mass_floor;
  Kokkos::parallel_for(
      "ipg::classify_dofs", Kokkos::RangePolicy<ExecSpace>(0, nodes), KOKKOS_LAMBDA(const int node) {
        const double m = mass(node);
        if (m <= mass_floor) {
          // No displacement either: a node below the floor still sits in its
          // particles' stencils (with round-off weights), and a du left from an earlier
          // step would make this step depend on that history.
          for (int d = 0; d < 3; ++d) {
            dof(node, d) = kInactiveDof;
            slip(node, d) = 0;
            du(node, d) = 0;
          }
          contact_kind(node) = 0;
          return;
        }
        int i, j, k;
        grid.node_ijk(node, i, j, k);
        bool fixed[3] = {false, false, false};
        double target[3] = {0, 0, 0};
        double predicted[3];
        for (int d = 0; d < 3; ++d)
          predicted[d] = v_n(node, d) + dt * f_ext(node, d) / m;
        double oblique[3] = {0, 0, 0};
        ConstraintMix mix;
        for (int b = 0; b < boundary_count; ++b) {
          const NodeConstraint c = node_constraint(grid, i, j, k, boundaries(b), predicted);
          mix.add(c);
          if (c.kind == NodeConstraint::kVelocity) {
            for (int d = 0; d < 3; ++d) {
              fixed[d] = true;
              target[d] = c.target[d];
            }
          } else if (c.kind == NodeConstraint::kAxes) {
            for (int d = 0; d < 3; ++d)
              if (c.axes & (1 << d)) {
                fixed[d] = true;
                target[d] = 0;
              }
          } else if (c.kind == NodeConstraint::kNormal) {
            const int axis = normal_axis(c.normal);
            if (axis >= 0) {
              fixed[axis] = true;
              target[axis] = 0;
            } else {
              for (int d = 0; d < 3; ++d)
                oblique[d] = c.normal[d];
            }
          }
        }
        if (mix.hold())
          for (int d = 0; d < 3; ++d)
            if (!fixed[d]) {
              fixed[d] = true;
              target[d] = 0;
            }
        // Contact with slip / separate colliders: what the active set decided last.
        int kind = 0;
        double contact_n[3] = {0, 0, 0}, mu = 0;
        for (int b = 0; b < boundary_count; ++b) {
          const GridBoundary& bc = boundaries(b);
          if (static_cast<BoundaryKind>(bc.kind) != BoundaryKind::SurfaceCollider) continue;
          const auto surface = static_cast<SurfaceType>(bc.surface);
          if (surface == SurfaceType::Sticky) continue;
          if (!in_collider_layer(grid, i, j, k, bc)) continue;
          kind = surface == SurfaceType::Separate ? 2 : 1;
          mu = bc.friction;
          for (int d = 0; d < 3; ++d)
            contact_n[d] = bc.normal[d];
        }
        const int state = kind ? contact_state(node) : static_cast<int>(kContactRule);
        if (state != kContactRule) {
          const int axis = normal_axis(contact_n);
          if (state == kContactStuck) {
            for (int d = 0; d < 3; ++d) {
              fixed[d] = true;
              target[d] = 0;
            }
          } else if (axis >= 0) {
            fixed[axis] = state == kContactHeld;
            target[axis] = 0;
          } else {
            for (int d = 0; d < 3; ++d)
              oblique[d] = state == kContactHeld ? contact_n[d] : 0.0;
          }
        }
        contact_kind(node) = kind;
        contact_friction(node) = mu;
        for (int d = 0; d < 3; ++d)
          contact_normal(node, d) = contact_n[d];
        // An oblique plane needs all three components free (else it is moot).
        const bool any_fixed = fixed[0] || fixed[1] || fixed[2];
        for (int d = 0; d < 3; ++d)
          slip(node, d) = any_fixed ? 0.0 : oblique[d];
        if (prescribed && pmass(node) >= 0.5 * m)
          for (int d = 0; d < 3; ++d) {
            fixed[d] = true;
            target[d] = pmomentum(node, d) / pmass(node);
          }
        for (int d = 0; d < 3; ++d) {
          dof(node, d) = fixed[d] ? kFixedDof : 0;
          // v^{n+1} = v_hist + S du, so du = (target - v_hist) / S on a fixed DOF.
          if (fixed[d]) du(node, d) = (target[d] - v_hist(node, d)) / s;
        }
      });

  // Number the free DOFs node by node (consecutive within a node, ascending with
  // the node id, so that matrix columns come out sorted).
  int free_total = 0;
  Kokkos::parallel_scan(
      "ipg::number_free_dofs", Kokkos::RangePolicy<ExecSpace>(0, nodes * 3),
      KOKKOS_LAMBDA(const int flat, int& offset, const bool final) {
        const int node = flat / 3, d = flat % 3;
        const bool is_free = dof(node, d) >= 0;
        if (final && is_free) dof(node, d) = offset;
        if (is_free) ++offset;
      },
      free_total);
  int changed = 0;
  Kokkos::parallel_reduce(
      "ipg::compare_dof_layout", Kokkos::RangePolicy<ExecSpace>(0, nodes),
      KOKKOS_LAMBDA(const int node, int& diff) {
        for (int d = 0; d < 3; ++d)
          diff += (dof(node, d) >= 0) != (previous(node, d) >= 0);
      },
      changed);
  // Node ids name other nodes once the grid's blocks change.
  const bool layout_changed =
      changed != 0 || free_total != ig.free_dofs || ig.grid_layout_version != grid.layout_version;
  ig.grid_layout_version = grid.layout_version;
  ig.free_dofs = free_total;
  if (layout_changed || ig.free_dof_node.extent(0) != static_cast<std::size_t>(free_total)) {
    ig.free_dof_node = DeviceView<int*>("implicit.free_dof_node", free_total);
    ig.free_dof_component = DeviceView<int*>("implicit.free_dof_component", free_total);
  }
  auto free_node = ig.free_dof_node, free_comp = ig.free_dof_component;
  Kokkos::parallel_for(
      "ipg::list_free_dofs", Kokkos::RangePolicy<ExecSpace>(0, nodes), KOKKOS_LAMBDA(const int node) {
        for (int d = 0; d < 3; ++d) {
          const int i = dof(node, d);
          if (i >= 0) {
            free_node(i) = node;
            free_comp(i) = d;
          }
        }
      });
  // Nodes with at least one free DOF, in ascending order.
  auto free_node_index = ig.free_node_index;
  int free_nodes = 0;
  Kokkos::parallel_scan(
      "ipg::number_free_nodes", Kokkos::RangePolicy<ExecSpace>(0, nodes),
      KOKKOS_LAMBDA(const int node, int& offset, const bool final) {
        const bool has_free = dof(node, 0) >= 0 || dof(node, 1) >= 0 || dof(node, 2) >= 0;
        if (final) free_node_index(node) = has_free ? offset : -1;
        if (has_free) ++offset;
      },
      free_nodes);
  ig.free_node_count = free_nodes;
  if (ig.free_nodes.extent(0) != static_cast<std::size_t>(free_nodes))
    ig.free_nodes = DeviceView<int*>("implicit.free_nodes", free_nodes);
  auto list = ig.free_nodes;
  Kokkos::parallel_for(
      "ipg::list_free_nodes", Kokkos::RangePolicy<ExecSpace>(0, nodes), KOKKOS_LAMBDA(const int node) {
        if (free_node_index(node) >= 0) list(free_node_index(node)) = node;
      });
  int oblique = 0;
  Kokkos::parallel_reduce(
      "ipg::count_oblique_nodes", Kokkos::RangePolicy<ExecSpace>(0, nodes),
      KOKKOS_LAMBDA(const int node, int& n) {
        n += slip(node, 0) != 0 || slip(node, 1) != 0 || slip(node, 2) != 0;
      },
      oblique);
  ig.oblique_count = oblique;
  if (static_cast<int>(ig.oblique_nodes.extent(0)) < oblique)
    ig.oblique_nodes = DeviceView<int*>("implicit.oblique_nodes", oblique);
  if (oblique > 0) {
    auto oblique_list = ig.oblique_nodes;
    Kokkos::parallel_scan(
        "ipg::list_oblique_nodes", Kokkos::RangePolicy<ExecSpace>(0, nodes),
        KOKKOS_LAMBDA(const int node, int& offset, const bool final) {
          const bool is_oblique = slip(node, 0) != 0 || slip(node, 1) != 0 || slip(node, 2) != 0;
          if (final && is_oblique) oblique_list(offset) = node;
          if (is_oblique) ++offset;
        });
  }
  return layout_changed;
}

void implicit_predictor(const ImplicitGrid& ig, const NewmarkParameters& nm, const FreeVector& x) {
  auto node = ig.free_dof_node, comp = ig.free_dof_component;
  auto du_star = ig.du_star, a_n = ig.a_n;
  // du* = dt v + dt^2 (1/2 - beta) a^n (v: the velocity the step's motion sees).
  const double dt = nm.dt, w = nm.predictor_acceleration ? nm.beta * dt * dt : -(0.5 - nm.beta) * dt * dt;
  Kokkos::parallel_for(
      "ipg::implicit_predictor", Kokkos::RangePolicy<ExecSpace>(0, ig.free_dofs),
      KOKKOS_LAMBDA(const int i) { x(i) = du_star(node(i), comp(i)) + w * a_n(node(i), comp(i)); });
  constrain_oblique(ig, nm, x);
}

void reset_contacts(ImplicitGrid& ig) {
  Kokkos::deep_copy(ig.contact_state, static_cast<int>(kContactRule));
  Kokkos::deep_copy(ig.friction_force, 0.0);
}

int update_contacts(const ImplicitGrid& ig, const NewmarkParameters& nm, const ConstFreeVector& du_free,
                    double tolerance) {
  scatter_free_to_nodes(ig, du_free, ig.du);
  auto kind = ig.contact_kind, state = ig.contact_state;
  auto normal = ig.contact_normal, friction = ig.friction_force, slip = ig.slip_normal;
  auto mu = ig.contact_friction;
  auto mass = ig.mass;
  auto du = ig.du, du_star = ig.du_star, force = ig.force, f_ext = ig.f_ext, v_hist = ig.v_hist;
  auto dof = ig.dof;
  const double ms = nm.mass_scale(), s = nm.velocity_scale(), response = nm.gamma * nm.dt;
  const double mass_floor = nm.mass_floor;
  int changed = 0;
  Kokkos::parallel_reduce(
      "ipg::update_contacts", Kokkos::RangePolicy<ExecSpace>(0, static_cast<int>(kind.extent(0))),
      KOKKOS_LAMBDA(const int node, int& count) {
        if (kind(node) == 0 || !(mass(node) > mass_floor)) return;
        const double m = mass(node);
        Vec3 n, w, v, old_friction;
        double n_array[3];
        for (int d = 0; d < 3; ++d) {
          n_array[d] = n[d] = normal(node, d);
          old_friction[d] = friction(node, d);
          // The wall's force: what the node's momentum balance lacks.
          w[d] = m * ms * (du(node, d) - du_star(node, d)) + force(node, d) - f_ext(node, d) - old_friction[d];
          v[d] = v_hist(node, d) + s * du(node, d);
        }
        const double wn = dot(w, n), vn = dot(v, n);
        const int axis = normal_axis(n_array);
        const int old_state = state(node);
        const bool constrained = old_state == kContactStuck ||
                                 (axis >= 0 ? dof(node, axis) == kFixedDof : dot(row3(slip, node), n) != 0);
        int next = old_state;
        Vec3 next_friction = zero_vec3();
        const double scale = kmath::fabs(wn) + m * kmath::fabs(vn) / response + 1e-300;
        if (kind(node) == 2) {
          if (constrained && wn < -1e-9 * scale) next = kContactReleased; // the wall would pull
          if (!constrained && vn < -1e-12) next = kContactHeld;           // moved into the wall
        }
        const double limit = mu(node) * wn;
        if (mu(node) > 0 && constrained && next != kContactReleased && wn > 0) {
          if (old_state == kContactStuck) {
            const Vec3 wt = w - wn * n;
            const double wt_norm = kmath::sqrt(dot(wt, wt));
            if (wt_norm > limit) {
              next = kContactHeld;
              next_friction = (limit / wt_norm) * wt;
            }
          } else {
            // The tangential force that would stop the node: the friction it has plus
            // m dv / (gamma dt) for dv = -v_t.
            const Vec3 vt = v - vn * n;
            const Vec3 need = (old_friction - dot(old_friction, n) * n) - (m / response) * vt;
            const double need_norm = kmath::sqrt(dot(need, need));
            if (need_norm <= limit)
              next = kContactStuck;
            else
              next_friction = (limit / need_norm) * need;
          }
        }
        const Vec3 jump = next_friction - old_friction;
        if (next != old_state || kmath::sqrt(dot(jump, jump)) > tolerance * (limit > 0 ? limit : 0.0) + 1e-300)
          ++count;
        state(node) = next;
        for (int d = 0; d < 3; ++d)
          friction(node, d) = next_friction[d];
      },
      changed);
  return changed;
}

void constrain_oblique(const ImplicitGrid& ig, const NewmarkParameters& nm, const FreeVector& x) {
  auto normal = ig.slip_normal, v_hist = ig.v_hist;
  const double s = nm.velocity_scale();
  replace_oblique_normal(
      ig, "ipg::constrain_oblique", x,
      KOKKOS_LAMBDA(const int node) { return oblique_target(v_hist, normal, node, s); });
}

void constrain_oblique_product(const ImplicitGrid& ig, const NewmarkParameters& nm, const ConstFreeVector& p,
                               const FreeVector& y) {
  auto normal = ig.slip_normal;
  auto dof = ig.dof;
  auto mass = ig.mass;
  const double ms = nm.mass_scale();
  replace_oblique_normal(
      ig, "ipg::constrain_oblique_product", y, KOKKOS_LAMBDA(const int node) {
        double pn = 0;
        for (int d = 0; d < 3; ++d)
          pn += p(dof(node, d)) * normal(node, d);
        return mass(node) * ms * pn;
      });
}

void compute_base_gradient(const Grid& grid, ShapeFunction shape, const Particles& particles,
                           const ImplicitGrid& ig, ImplicitParticles& ip, double dt) {
  auto x = particles.x;
  auto v_hist = ig.v_hist;
  auto base = ip.base_gradient;
  dispatch_shape(shape, [&](auto shape_tag) {
    using Shape = decltype(shape_tag);
    Kokkos::parallel_for(
        "ipg::compute_base_gradient", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
        KOKKOS_LAMBDA(const int p) {
          const Stencil<Shape> st(row3(x, p), grid.inv_h);
          Mat3 g = zero_mat3();
          for_stencil<Shape>(grid, st, [&](int node, int, int, int, double, const Vec3& grad) {
            g = g + outer(row3(v_hist, node), grad);
          });
          store_mat3(base, p, dt * g);
        });
  });
}

namespace {

// One particle pass of the gradient for particles [begin, end) of one material.
template <class Shape, class Point>
double internal_force_pass(const Grid grid, const Particles& particles, const ParticleBins* bins, int range_index,
                           const MaterialRange& range, const Point point, ImplicitGrid& ig, ImplicitParticles& ip,
                           const NewmarkParameters& nm, bool want_energy, double& energy) {
  constexpr int S = Shape::support;
  auto x = particles.x;
  auto f_n = particles.F, f_trial = ip.F_trial, base = ip.base_gradient;
  auto volume0 = particles.volume0;
  auto du = ig.du, force = ig.force;
  const double c = nm.velocity_kinematics ? nm.deformation_scale() : 1.0;
  const bool with_base = nm.velocity_kinematics;
  // F_trial = (I + c grad du [+ base]) F_n, -f_int_I = V0 P F_n^T grad w_I; du and the
  // force are the grid's fields or a block's tiles.
  auto particle = KOKKOS_LAMBDA(auto atomic, const int p, const auto& displacement, const auto& internal_force,
                                const auto& lines, double& local_min, double& local_energy) {
    const Stencil<Shape> st(row3(x, p), grid.inv_h);
    int line[S][S];
    lines.template stencil_lines<S>(st.base, line);
    Mat3 incr = identity_mat3() + c * stencil_gradient(st, line, displacement);
    if (with_base) incr = incr + mat3_at(base, p);
    const Mat3 fn = mat3_at(f_n, p);
    const Mat3 ft = incr * fn;
    store_mat3(f_trial, p, ft);
    const double j = determinant(ft);
    if (j < local_min) local_min = j;
    double psi = 0;
    const Mat3 stress =
        want_energy ? point.trial_first_piola_and_energy(p, ft, psi) : point.trial_first_piola(p, ft);
    local_energy += volume0(p) * psi;
    scatter_stencil_divergence<decltype(atomic)::value>(st, line, volume0(p) * (stress * transpose(fn)),
                                                        internal_force);
  };
  double min_j = 1e300;
  if (!bins) {
    double sum = 0;
    Kokkos::parallel_reduce(
        "ipg::implicit_internal_force", Kokkos::RangePolicy<ExecSpace>(range.begin, range.end),
        KOKKOS_LAMBDA(const int p, double& local_min, double& local_energy) {
          particle(std::true_type{}, p, du, force, grid, local_min, local_energy);
        },
        Kokkos::Min<double>(min_j), sum);
    energy += sum;
    return min_j;
  }
  // Block by block through tiles of du and the force, colour by colour; each block
  // reduces its particles, then a static-schedule pass sums the blocks: the sum's
  // rounding is then the same on every run at a thread count (a reduction over the
  // dynamic schedule would depend on which thread took which block, and so would a line
  // search deciding by it).
  auto order = bins->order;
  for (int colour = 0; colour < 8; ++colour) {
    const BlockColour blocks(*bins, range_index, colour);
    if (blocks.count() == 0) continue;
    DeviceView<double* [2]> partial("ipg::block_partials", blocks.count()); // empty blocks: (min, 0)
    Kokkos::deep_copy(Kokkos::subview(partial, Kokkos::ALL, 0), Kokkos::reduction_identity<double>::min());
    for_each_tile(
        "ipg::implicit_internal_force", grid, *bins, blocks.key(0), blocks.count(),
        KOKKOS_LAMBDA(const BlockTile& tile, int q_begin, int q_end, int w) {
          double du_tile[3 * BlockTile::nodes], force_tile[3 * BlockTile::nodes];
          for (int n = 0; n < 3 * BlockTile::nodes; ++n)
            du_tile[n] = force_tile[n] = 0;
          tile.load(grid, du, du_tile, 3, 0);
          double lm = Kokkos::reduction_identity<double>::min(), ls = 0;
          for (int q = q_begin; q < q_end; ++q)
            particle(std::false_type{}, order(q), TileVectors{du_tile}, TileVectors{force_tile}, tile, lm, ls);
          tile.add_into(grid, force_tile, 3, 0, force);
          partial(w, 0) = lm;
          partial(w, 1) = ls;
        });
    double m = min_j, sum = 0;
    Kokkos::parallel_reduce(
        "ipg::implicit_internal_force_blocks", Kokkos::RangePolicy<ExecSpace>(0, blocks.count()),
        KOKKOS_LAMBDA(const int w, double& lm, double& ls) {
          lm = partial(w, 0) < lm ? partial(w, 0) : lm;
          ls += partial(w, 1);
        },
        Kokkos::Min<double>(m), sum);
    min_j = m < min_j ? m : min_j;
    energy += sum;
  }
  return min_j;
}

} // namespace

InternalForceResult implicit_gradient(const Grid& grid, ShapeFunction shape, const Particles& particles,
                                      const std::vector<MaterialRange>& materials, const ParticleBins* bins,
                                      ImplicitGrid& ig, ImplicitParticles& ip, const NewmarkParameters& nm,
                                      const ConstFreeVector& du_free, const FreeVector& gradient, bool want_energy,
                                      bool all_nodes) {
  scatter_free_to_nodes(ig, du_free, ig.du);
  if (all_nodes)
    Kokkos::deep_copy(ig.force, 0.0);
  else
    zero_free_entries(ig, ig.force);
  InternalForceResult result;
  result.min_J = 1e300;
  for (std::size_t r = 0; r < materials.size(); ++r) {
    const MaterialRange& range = materials[r];
    dispatch_shape(shape, [&](auto shape_tag) {
      with_material_point(particles, range, nm.dt, [&](const auto& point) {
        using Shape = decltype(shape_tag);
        const double min_j = internal_force_pass<Shape>(grid, particles, bins, static_cast<int>(r), range, point,
                                                        ig, ip, nm, want_energy, result.elastic_energy);
        result.min_J = std::min(result.min_J, min_j);
      });
    });
  }
  if (ig.shared.vectors) ig.shared.vectors(ig.force);
  auto node = ig.free_dof_node, comp = ig.free_dof_component;
  auto du = ig.du, du_star = ig.du_star, force = ig.force, f_ext = ig.f_ext, friction = ig.friction_force;
  auto m_field = ig.mass;
  const double ms = nm.mass_scale();
  int nonfinite = 0;
  Kokkos::parallel_reduce(
      "ipg::implicit_gradient_nodes", Kokkos::RangePolicy<ExecSpace>(0, ig.free_dofs),
      KOKKOS_LAMBDA(const int i, int& bad) {
        const int n = node(i), d = comp(i);
        const double g = m_field(n) * ms * (du(n, d) - du_star(n, d)) + force(n, d) - f_ext(n, d) - friction(n, d);
        gradient(i) = g;
        if (!(g - g == 0.0)) ++bad;
      },
      nonfinite);
  // Oblique slip: G <- P G + m / (beta dt^2) (n . du - target) n, the tangential
  // balance with the normal displacement held at its zero-normal-velocity target.
  auto normal = ig.slip_normal, v_hist = ig.v_hist;
  const double s = nm.velocity_scale();
  replace_oblique_normal(
      ig, "ipg::implicit_gradient_oblique", gradient, KOKKOS_LAMBDA(const int n) {
        double along = 0;
        for (int d = 0; d < 3; ++d)
          along += du(n, d) * normal(n, d);
        return m_field(n) * ms * (along - oblique_target(v_hist, normal, n, s));
      });
  result.finite = nonfinite == 0 && std::isfinite(result.min_J) && std::isfinite(result.elastic_energy);
  return result;
}

double incremental_potential(const ImplicitGrid& ig, const NewmarkParameters& nm, const ConstFreeVector& du_free,
                             double elastic_energy, const DeviceView<const int*>* counted_dofs) {
  auto node = ig.free_dof_node, comp = ig.free_dof_component;
  auto du_star = ig.du_star, f_ext = ig.f_ext;
  auto mass = ig.mass;
  const double ms = nm.mass_scale();
  const bool all = counted_dofs == nullptr;
  const DeviceView<const int*> counted = all ? DeviceView<const int*>() : *counted_dofs;
  const int terms = all ? ig.free_dofs : static_cast<int>(counted.extent(0));
  double kinetic = 0;
  Kokkos::parallel_reduce(
      "ipg::incremental_potential", Kokkos::RangePolicy<ExecSpace>(0, terms),
      KOKKOS_LAMBDA(const int t, double& sum) {
        const int i = all ? t : counted(t);
        const int n = node(i), d = comp(i);
        const double r = du_free(i) - du_star(n, d);
        sum += 0.5 * mass(n) * ms * r * r - f_ext(n, d) * du_free(i);
      },
      kinetic);
  return kinetic + elastic_energy;
}

void compute_tangents(const Particles& particles, const std::vector<MaterialRange>& materials,
                      ImplicitParticles& ip, double dt, bool project_spd, bool also_projected) {
  if (also_projected && ip.projected_tangent.extent(0) != ip.tangent.extent(0))
    ip.projected_tangent = decltype(ip.projected_tangent)("implicit.projected_tangent", ip.tangent.extent(0));
  auto f_trial = ip.F_trial;
  auto tangent = ip.tangent, projected = ip.projected_tangent;
  for (const MaterialRange& range : materials)
    with_material_point(particles, range, dt, [&](const auto& point) {
      Kokkos::parallel_for(
          "ipg::compute_tangents", Kokkos::RangePolicy<ExecSpace>(range.begin, range.end),
          KOKKOS_LAMBDA(const int p) {
            double a[9][9];
            const Mat3 f = mat3_at(f_trial, p);
            point.trial_tangent(p, f, project_spd, a);
            for (int r = 0; r < 9; ++r)
              for (int c = 0; c < 9; ++c)
                tangent(p, r, c) = a[r][c];
            if (!also_projected) return;
            if (!project_spd) point.trial_tangent(p, f, true, a);
            for (int r = 0; r < 9; ++r)
              for (int c = 0; c < 9; ++c)
                projected(p, r, c) = a[r][c];
          });
    });
}

namespace {
// dP = A : dF with A the stored 9x9 tangent of particle p.
KOKKOS_INLINE_FUNCTION Mat3 tangent_times(const DeviceView<double* [9][9]>& tangent, int p, const Mat3& df) {
  Mat3 dp;
  for (int r = 0; r < 9; ++r) {
    double s = 0;
    for (int c = 0; c < 9; ++c)
      s += tangent(p, r, c) * df.m[c / 3][c % 3];
    dp.m[r / 3][r % 3] = s;
  }
  return dp;
}
} // namespace

void apply_hessian(const Grid& grid, ShapeFunction shape, const Particles& particles,
                   const std::vector<MaterialRange>& materials, const ParticleBins* bins, ImplicitGrid& ig,
                   const ImplicitParticles& ip, const NewmarkParameters& nm, const ConstFreeVector& p_free,
                   const FreeVector& y) {
  scatter_free_to_nodes(ig, p_free, ig.direction); // zero elsewhere (classify_dofs)
  project_oblique_nodes(ig, ig.direction);
  zero_free_entries(ig, ig.force);
  auto x = particles.x;
  auto f_n = particles.F;
  auto volume0 = particles.volume0;
  auto tangent = ip.tangent;
  auto dir = ig.direction, force = ig.force;
  const double c = nm.deformation_scale();
  dispatch_shape(shape, [&](auto shape_tag) {
    using Shape = decltype(shape_tag);
    constexpr int S = Shape::support;
    // dF = c grad(p) F_n, dP = A : dF, f_I += V0 dP F_n^T grad w_I; direction and force
    // are the grid's fields or a block's tiles.
    auto product = KOKKOS_LAMBDA(auto atomic, const int p, const auto& direction, const auto& product_force,
                                 const auto& lines) {
      const Stencil<Shape> st(row3(x, p), grid.inv_h);
      int line[S][S];
      lines.template stencil_lines<S>(st.base, line);
      const Mat3 fn = mat3_at(f_n, p);
      const Mat3 dp = tangent_times(tangent, p, c * (stencil_gradient(st, line, direction) * fn));
      scatter_stencil_divergence<decltype(atomic)::value>(st, line, volume0(p) * (dp * transpose(fn)),
                                                          product_force);
    };
    if (!bins) {
      Kokkos::parallel_for(
          "ipg::apply_hessian_particles", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
          KOKKOS_LAMBDA(const int p) { product(std::true_type{}, p, dir, force, grid); });
      return;
    }
    // Block by block through tiles of the direction and the force, colour by colour;
    // a block's tile serves the particles of every material (the tangents carry the
    // material), so one pass per colour.
    auto order = bins->order, offsets = bins->offsets, rank_slot = bins->rank_slot;
    const int active = bins->active_blocks, ranges = static_cast<int>(materials.size());
    for (int colour = 0; colour < 8; ++colour) {
      const int first = bins->colour_begin[colour];
      Kokkos::parallel_for(
          "ipg::apply_hessian_particles", ColourPolicy(0, bins->colour_begin[colour + 1] - first),
          KOKKOS_LAMBDA(const int w) {
            const int rank = first + w;
            bool any = false;
            for (int r = 0; r < ranges && !any; ++r)
              any = offsets(r * active + rank) != offsets(r * active + rank + 1);
            if (!any) return;
            const BlockTile tile(grid, rank_slot(rank));
            double dir_tile[3 * BlockTile::nodes], force_tile[3 * BlockTile::nodes];
            for (int n = 0; n < 3 * BlockTile::nodes; ++n)
              dir_tile[n] = force_tile[n] = 0;
            tile.load(grid, dir, dir_tile, 3, 0);
            for (int r = 0; r < ranges; ++r)
              for (int q = offsets(r * active + rank); q < offsets(r * active + rank + 1); ++q)
                product(std::false_type{}, order(q), TileVectors{dir_tile}, TileVectors{force_tile}, tile);
            tile.add_into(grid, force_tile, 3, 0, force);
          });
    }
  });
  if (ig.shared.vectors) ig.shared.vectors(ig.force);
  auto node = ig.free_dof_node, comp = ig.free_dof_component;
  auto mass = ig.mass;
  const double ms = nm.mass_scale();
  Kokkos::parallel_for(
      "ipg::apply_hessian_nodes", Kokkos::RangePolicy<ExecSpace>(0, ig.free_dofs),
      KOKKOS_LAMBDA(const int i) { y(i) = mass(node(i)) * ms * p_free(i) + force(node(i), comp(i)); });
  constrain_oblique_product(ig, nm, p_free, y);
}

void compute_paper_diagonal(const Grid& grid, ShapeFunction shape, const Particles& particles,
                            const std::vector<MaterialRange>& materials, const ParticleBins* bins,
                            ImplicitGrid& ig, const NewmarkParameters& nm) {
  auto w = ig.paper_diagonal;
  Kokkos::deep_copy(w, 0.0);
  auto x = particles.x;
  auto f_n = particles.F;
  auto volume0 = particles.volume0, mu = particles.mu, lambda = particles.lambda;
  const double c = nm.deformation_scale();
  dispatch_shape(shape, [&](auto shape_tag) {
    using Shape = decltype(shape_tag);
    auto body = KOKKOS_LAMBDA(auto atomic, const int p) {
      const Stencil<Shape> st(row3(x, p), grid.inv_h);
      const Mat3 fnt = transpose(mat3_at(f_n, p));
      const double stiffness = c * volume0(p) * (lambda(p) + 2.0 * mu(p));
      for_stencil<Shape>(grid, st, [&](int node, int, int, int, double, const Vec3& grad) {
        const Vec3 g = fnt * grad;
        scatter_add<decltype(atomic)::value>(w(node), stiffness * dot(g, g));
      });
    };
    for_all_scattering("ipg::paper_diagonal", bins, materials, body);
  });
  if (ig.shared.scalars) ig.shared.scalars(w);
  auto mass = ig.mass;
  const double ms = nm.mass_scale();
  Kokkos::parallel_for(
      "ipg::paper_diagonal_mass", Kokkos::RangePolicy<ExecSpace>(0, grid.node_count()),
      KOKKOS_LAMBDA(const int node) { w(node) += mass(node) * ms; });
}

void compute_block_diagonal_inverse(const Grid& grid, ShapeFunction shape, const Particles& particles,
                                    const std::vector<MaterialRange>& materials, const ParticleBins* bins,
                                    ImplicitGrid& ig, const ImplicitParticles& ip, const NewmarkParameters& nm) {
  auto block = ig.block_inverse;
  Kokkos::deep_copy(block, 0.0);
  auto x = particles.x;
  auto f_n = particles.F;
  auto volume0 = particles.volume0;
  auto tangent = ip.tangent;
  const double c = nm.deformation_scale();
  dispatch_shape(shape, [&](auto shape_tag) {
    using Shape = decltype(shape_tag);
    auto body = KOKKOS_LAMBDA(auto atomic, const int p) {
      const Stencil<Shape> st(row3(x, p), grid.inv_h);
      const Mat3 fnt = transpose(mat3_at(f_n, p));
      const double scale = c * volume0(p);
      for_stencil<Shape>(grid, st, [&](int node, int, int, int, double, const Vec3& grad) {
        const Vec3 g = fnt * grad;
        // B^{ac} = c V0 sum_bd A[3a+b][3c+d] g_b g_d
        for (int a = 0; a < 3; ++a)
          for (int cc = 0; cc < 3; ++cc) {
            double s = 0;
            for (int b = 0; b < 3; ++b)
              for (int d = 0; d < 3; ++d)
                s += tangent(p, 3 * a + b, 3 * cc + d) * g[b] * g[d];
            scatter_add<decltype(atomic)::value>(block(node, a, cc), scale * s);
          }
      });
    };
    for_all_scattering("ipg::block_diagonal", bins, materials, body);
  });
  if (ig.shared.tensors) ig.shared.tensors(block);
  auto mass = ig.mass;
  auto dof = ig.dof;
  auto free_nodes = ig.free_nodes;
  auto slip = ig.slip_normal;
  const double ms = nm.mass_scale();
  Kokkos::parallel_for(
      "ipg::block_diagonal_invert", Kokkos::RangePolicy<ExecSpace>(0, ig.free_node_count),
      KOKKOS_LAMBDA(const int fi) {
        const int node = free_nodes(fi);
        Mat3 b = mat3_at(block, node);
        for (int a = 0; a < 3; ++a)
          b(a, a) += mass(node) * ms;
        const Vec3 n = row3(slip, node);
        if (dot(n, n) > 0) { // oblique slip: the projected block, P B P + m / (beta dt^2) n n^T
          const Mat3 projector = identity_mat3() - outer(n, n);
          b = projector * b * projector + (mass(node) * ms) * outer(n, n);
        }
        // Fixed components decouple: identity rows and columns.
        for (int a = 0; a < 3; ++a)
          if (dof(node, a) < 0)
            for (int e = 0; e < 3; ++e)
              b(a, e) = b(e, a) = (a == e ? 1.0 : 0.0);
        store_mat3(block, node, inverse(b));
      });
}

void apply_paper_diagonal_inverse(const ImplicitGrid& ig, const ConstFreeVector& x, const FreeVector& y) {
  auto node = ig.free_dof_node;
  auto w = ig.paper_diagonal;
  Kokkos::parallel_for(
      "ipg::apply_paper_diagonal", Kokkos::RangePolicy<ExecSpace>(0, ig.free_dofs),
      KOKKOS_LAMBDA(const int i) { y(i) = x(i) / w(node(i)); });
}

void apply_block_diagonal_inverse(const ImplicitGrid& ig, const ConstFreeVector& x, const FreeVector& y) {
  auto free_nodes = ig.free_nodes;
  auto dof = ig.dof;
  auto block = ig.block_inverse;
  Kokkos::parallel_for(
      "ipg::apply_block_diagonal", Kokkos::RangePolicy<ExecSpace>(0, ig.free_node_count),
      KOKKOS_LAMBDA(const int fi) {
        const int node = free_nodes(fi);
        double in[3];
        for (int a = 0; a < 3; ++a)
          in[a] = dof(node, a) >= 0 ? x(dof(node, a)) : 0.0;
        for (int a = 0; a < 3; ++a) {
          if (dof(node, a) < 0) continue;
          y(dof(node, a)) = block(node, a, 0) * in[0] + block(node, a, 1) * in[1] + block(node, a, 2) * in[2];
        }
      });
}

void block_diagonal_inverse_from_tangent(const ImplicitGrid& ig, const TangentPattern& pattern,
                                         const DeviceView<const double*>& values) {
  if (pattern.layout != MatrixLayout::FreeDofs)
    throw std::invalid_argument("block_diagonal_inverse_from_tangent: needs the free-DOF layout");
  auto block = ig.block_inverse;
  auto dof = ig.dof;
  auto free_nodes = ig.free_nodes;
  auto rows = pattern.row_offsets;
  auto offsets = pattern.neighbour_offset;
  const int centre = pattern.centre_slot();
  const bool interleaved = pattern.interleaved;
  Kokkos::parallel_for(
      "ipg::block_diagonal_from_tangent", Kokkos::RangePolicy<ExecSpace>(0, ig.free_node_count),
      KOKKOS_LAMBDA(const int fi) {
        const int node = free_nodes(fi);
        const NodeRowEntries e = node_row_entries(dof, rows, false, interleaved, node, fi);
        // The node's own columns start at its centre slot, one per free component.
        int position[3], rank = 0;
        for (int a = 0; a < 3; ++a)
          position[a] = dof(node, a) < 0 ? -1 : rank++;
        Mat3 b;
        for (int a = 0; a < 3; ++a)
          for (int cc = 0; cc < 3; ++cc) {
            if (position[a] < 0 || position[cc] < 0) { // fixed components decouple
              b(a, cc) = a == cc ? 1.0 : 0.0;
              continue;
            }
            b(a, cc) = values(e.start[a] + e.stride * (offsets(fi, centre) + position[cc]));
          }
        store_mat3(block, node, inverse(b));
      });
}

void apply_tangent_matrix(const ImplicitGrid& ig, const TangentPattern& pattern,
                          const DeviceView<const double*>& values, const ConstFreeVector& p, const FreeVector& y) {
  if (pattern.layout != MatrixLayout::FreeDofs)
    throw std::invalid_argument("apply_tangent_matrix: needs the free-DOF layout");
  auto dof = ig.dof;
  auto free_nodes = ig.free_nodes;
  auto rows = pattern.row_offsets;
  auto columns = pattern.columns;
  auto triples = pattern.column_triples;
  const bool interleaved = pattern.interleaved;
  Kokkos::parallel_for(
      "ipg::apply_tangent_matrix", Kokkos::RangePolicy<ExecSpace>(0, ig.free_node_count),
      KOKKOS_LAMBDA(const int fi) {
        const int node = free_nodes(fi);
        const NodeRowEntries e = node_row_entries(dof, rows, false, interleaved, node, fi);
        const std::size_t first = rows(e.first_row), length = rows(e.first_row + 1) - first;
        if (interleaved && e.count == 3) {
          const double* v = &values(first);
          const int* c = &columns(first);
          double s0 = 0, s1 = 0, s2 = 0, t0 = 0, t1 = 0, t2 = 0;
          if (triples(fi)) {
            // A neighbour's 3 x 3 block: 9 consecutive values, 3 consecutive DOFs.
            double sums[3];
            block_row_sums(v, c, p.data(), length / 3, sums);
            s0 = sums[0];
            s1 = sums[1];
            s2 = sums[2];
          } else {
            std::size_t k = 0; // two columns per pass: six independent sums
            for (; k + 2 <= length; k += 2) {
              const double pa = p(c[k]), pb = p(c[k + 1]);
              s0 += v[3 * k] * pa;
              s1 += v[3 * k + 1] * pa;
              s2 += v[3 * k + 2] * pa;
              t0 += v[3 * k + 3] * pb;
              t1 += v[3 * k + 4] * pb;
              t2 += v[3 * k + 5] * pb;
            }
            if (k < length) {
              const double pa = p(c[k]);
              s0 += v[3 * k] * pa;
              s1 += v[3 * k + 1] * pa;
              s2 += v[3 * k + 2] * pa;
            }
          }
          y(dof(node, 0)) = s0 + t0;
          y(dof(node, 1)) = s1 + t1;
          y(dof(node, 2)) = s2 + t2;
          return;
        }
        for (int a = 0; a < 3; ++a) { // CSR, or a node with fixed components (walls)
          if (e.start[a] < 0) continue;
          double sum = 0;
          for (std::size_t k = 0; k < length; ++k)
            sum += values(e.start[a] + e.stride * k) * p(columns(first + k));
          y(dof(node, a)) = sum;
        }
      });
}

NodePatches build_node_patches(const ImplicitGrid& ig, const std::vector<std::array<int, 3>>& free_node_ijk,
                               int shift) {
  auto dof = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), ig.dof);
  auto free_nodes = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), ig.free_nodes);
  // Group the free nodes by patch (a stable sort by patch key keeps members ascending).
  std::vector<std::array<int, 3>> key(free_node_ijk.size());
  for (std::size_t fi = 0; fi < key.size(); ++fi)
    for (int d = 0; d < 3; ++d)
      key[fi][d] = (free_node_ijk[fi][d] + shift) / 2;
  std::vector<int> order(key.size());
  for (std::size_t fi = 0; fi < order.size(); ++fi)
    order[fi] = static_cast<int>(fi);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return key[a] < key[b]; });
  std::vector<int> member_offsets = {0}, members, dof_offsets = {0}, dofs;
  std::vector<std::array<int, 3>> corner;
  std::vector<std::size_t> inverse_offsets = {0};
  for (std::size_t q = 0; q < order.size(); ++q) {
    const int fi = order[q];
    members.push_back(fi);
    corner.push_back({(free_node_ijk[fi][0] + shift) % 2, (free_node_ijk[fi][1] + shift) % 2,
                      (free_node_ijk[fi][2] + shift) % 2});
    for (int a = 0; a < 3; ++a)
      if (dof(free_nodes(fi), a) >= 0) dofs.push_back(dof(free_nodes(fi), a));
    if (q + 1 == order.size() || key[order[q + 1]] != key[fi]) {
      member_offsets.push_back(static_cast<int>(members.size()));
      const std::size_t size = dofs.size() - static_cast<std::size_t>(dof_offsets.back());
      dof_offsets.push_back(static_cast<int>(dofs.size()));
      inverse_offsets.push_back(inverse_offsets.back() + size * size);
    }
  }
  NodePatches patches;
  patches.count = static_cast<int>(member_offsets.size()) - 1;
  patches.member_offsets = to_device(member_offsets, "implicit.patch_member_offsets");
  patches.members = to_device(members, "implicit.patch_members");
  patches.dof_offsets = to_device(dof_offsets, "implicit.patch_dof_offsets");
  patches.dofs = to_device(dofs, "implicit.patch_dofs");
  patches.inverse_offsets = to_device(inverse_offsets, "implicit.patch_inverse_offsets");
  patches.corner = DeviceView<int* [3]>("implicit.patch_corner", corner.size());
  auto corner_h = Kokkos::create_mirror_view(patches.corner);
  for (std::size_t i = 0; i < corner.size(); ++i)
    for (int d = 0; d < 3; ++d)
      corner_h(i, d) = corner[i][d];
  Kokkos::deep_copy(patches.corner, corner_h);
  patches.inverses = DeviceView<double*>("implicit.patch_inverses", inverse_offsets.back());
  return patches;
}

void patch_inverses_from_tangent(const ImplicitGrid& ig, const TangentPattern& pattern,
                                 const DeviceView<const double*>& values, const NodePatches& patches) {
  if (pattern.layout != MatrixLayout::FreeDofs)
    throw std::invalid_argument("patch_inverses_from_tangent: needs the free-DOF layout");
  constexpr int kMaxSize = 24; // 8 nodes x 3 components
  auto dof = ig.dof;
  auto free_nodes = ig.free_nodes;
  auto rows = pattern.row_offsets;
  auto offsets = pattern.neighbour_offset;
  const int centre = pattern.centre_slot(), width = 2 * pattern.reach + 1;
  const bool interleaved = pattern.interleaved;
  auto member_offsets = patches.member_offsets;
  auto members = patches.members;
  auto corner = patches.corner;
  auto dof_offsets = patches.dof_offsets;
  auto inverse_offsets = patches.inverse_offsets;
  auto inverses = patches.inverses;
  Kokkos::parallel_for(
      "ipg::patch_inverses_from_tangent", Kokkos::RangePolicy<ExecSpace>(0, patches.count),
      KOKKOS_LAMBDA(const int p) {
        const int first = member_offsets(p), count = member_offsets(p + 1) - first;
        const int size = dof_offsets(p + 1) - dof_offsets(p);
        // Each member's first row in the patch, and its free components' ranks.
        int start[8], rank[8][3];
        for (int m = 0, s = 0; m < count; ++m) {
          start[m] = s;
          const int node = free_nodes(members(first + m));
          for (int a = 0; a < 3; ++a)
            rank[m][a] = dof(node, a) < 0 ? -1 : s++ - start[m];
        }
        double block[kMaxSize][kMaxSize];
        for (int mi = 0; mi < count; ++mi) {
          const int fi = members(first + mi), node = free_nodes(fi);
          const NodeRowEntries e = node_row_entries(dof, rows, false, interleaved, node, fi);
          for (int mj = 0; mj < count; ++mj) {
            // Members are at most one node apart per axis: within H's stencil.
            const int slot = centre +
                             ((corner(first + mj, 0) - corner(first + mi, 0)) * width +
                              (corner(first + mj, 1) - corner(first + mi, 1))) *
                                 width +
                             (corner(first + mj, 2) - corner(first + mi, 2));
            const int base = offsets(fi, slot);
            for (int a = 0; a < 3; ++a) {
              if (rank[mi][a] < 0) continue;
              for (int c = 0; c < 3; ++c)
                if (rank[mj][c] >= 0)
                  block[start[mi] + rank[mi][a]][start[mj] + rank[mj][c]] =
                      values(e.start[a] + e.stride * (base + rank[mj][c]));
            }
          }
        }
        // Where the patch block is not positive definite (an exact tangent may be
        // indefinite), its node blocks alone: the preconditioner then stays as
        // definite as block Jacobi's, which conjugate gradients need.
        double cholesky[kMaxSize][kMaxSize];
        bool definite = true;
        for (int j = 0; j < size && definite; ++j) { // Cholesky, as a test
          for (int i = j; i < size; ++i) {
            double sum = block[i][j];
            for (int k = 0; k < j; ++k)
              sum -= cholesky[i][k] * cholesky[j][k];
            if (i == j) {
              definite = sum > 0.0;
              cholesky[j][j] = definite ? kmath::sqrt(sum) : 0.0;
            } else {
              cholesky[i][j] = sum / cholesky[j][j];
            }
            if (!definite) break;
          }
        }
        if (!definite)
          for (int mi = 0; mi < count; ++mi)
            for (int mj = 0; mj < count; ++mj)
              if (mi != mj)
                for (int a = 0; a < 3; ++a)
                  for (int c = 0; c < 3; ++c)
                    if (rank[mi][a] >= 0 && rank[mj][c] >= 0)
                      block[start[mi] + rank[mi][a]][start[mj] + rank[mj][c]] = 0.0;
        // Gauss-Jordan with partial pivoting: block <- block^-1.
        int pivot_row[kMaxSize];
        for (int k = 0; k < size; ++k) {
          int best = k;
          for (int r = k + 1; r < size; ++r)
            if (kmath::fabs(block[r][k]) > kmath::fabs(block[best][k])) best = r;
          pivot_row[k] = best;
          if (best != k)
            for (int c = 0; c < size; ++c) {
              const double t = block[k][c];
              block[k][c] = block[best][c];
              block[best][c] = t;
            }
          const double inverse_pivot = 1.0 / block[k][k];
          block[k][k] = 1.0;
          for (int c = 0; c < size; ++c)
            block[k][c] *= inverse_pivot;
          for (int r = 0; r < size; ++r) {
            if (r == k) continue;
            const double factor = block[r][k];
            block[r][k] = 0.0;
            for (int c = 0; c < size; ++c)
              block[r][c] -= factor * block[k][c];
          }
        }
        for (int k = size - 1; k >= 0; --k) // undo the row swaps as column swaps
          if (pivot_row[k] != k)
            for (int r = 0; r < size; ++r) {
              const double t = block[r][k];
              block[r][k] = block[r][pivot_row[k]];
              block[r][pivot_row[k]] = t;
            }
        double* out = &inverses(inverse_offsets(p));
        for (int r = 0; r < size; ++r)
          for (int c = 0; c < size; ++c)
            out[r * size + c] = block[r][c];
      });
}

void apply_patch_inverses(const NodePatches& patches, const ConstFreeVector& x, const FreeVector& y, double scale,
                          bool add) {
  constexpr int kMaxSize = 24;
  auto dof_offsets = patches.dof_offsets;
  auto dofs = patches.dofs;
  auto inverse_offsets = patches.inverse_offsets;
  auto inverses = patches.inverses;
  Kokkos::parallel_for(
      "ipg::apply_patch_inverses", Kokkos::RangePolicy<ExecSpace>(0, patches.count), KOKKOS_LAMBDA(const int p) {
        const int first = dof_offsets(p), size = dof_offsets(p + 1) - first;
        double local[kMaxSize];
        for (int i = 0; i < size; ++i)
          local[i] = x(dofs(first + i));
        const double* inverse = &inverses(inverse_offsets(p));
        for (int r = 0; r < size; ++r) {
          double sum = 0;
          for (int c = 0; c < size; ++c)
            sum += inverse[r * size + c] * local[c];
          double& out = y(dofs(first + r));
          out = add ? out + scale * sum : scale * sum;
        }
      });
}

TangentPattern build_tangent_pattern(const Grid& grid, ShapeFunction shape, const ImplicitGrid& ig,
                                     MatrixLayout layout, bool interleaved) {
  TangentPattern pattern;
  pattern.layout = layout;
  pattern.interleaved = interleaved;
  const bool blocks = layout == MatrixLayout::NodeBlocks;
  pattern.reach = tangent_reach(shape);
  const int r = pattern.reach, width = 2 * r + 1, slots = width * width * width;
  const int nodes = ig.free_node_count;
  auto dof = ig.dof;
  auto free_nodes = ig.free_nodes;
  auto free_node_index = ig.free_node_index;
  pattern.rows = blocks ? 3 * nodes : ig.free_dofs;
  // (Every entry is written below.)
  pattern.neighbour_offset = DeviceView<int**>(
      Kokkos::view_alloc(Kokkos::WithoutInitializing, "implicit.neighbour_offset"), nodes, slots);
  pattern.row_offsets = DeviceView<std::size_t*>("implicit.row_offsets", pattern.rows + 1);
  pattern.column_triples = DeviceView<char*>("implicit.column_triples", interleaved ? nodes : 0);
  auto offsets = pattern.neighbour_offset;
  auto rows = pattern.row_offsets;
  auto triples = pattern.column_triples;
  // Columns a neighbour contributes (its free components; 3 for node blocks), and the
  // rows of a node: a node's rows share its column list.
  auto components = KOKKOS_LAMBDA(const int node) {
    if (blocks) return 3;
    return (dof(node, 0) >= 0 ? 1 : 0) + (dof(node, 1) >= 0 ? 1 : 0) + (dof(node, 2) >= 0 ? 1 : 0);
  };
  // First pass, per free node: its column list (neighbour slots' positions), the
  // list's length and whether it is whole triples.
  DeviceView<int*> list_length("implicit.list_length", nodes);
  Kokkos::parallel_for(
      "ipg::tangent_pattern_lists", Kokkos::RangePolicy<ExecSpace>(0, nodes), KOKKOS_LAMBDA(const int fi) {
        int i, j, k;
        grid.node_ijk(free_nodes(fi), i, j, k);
        int length = 0;
        bool all_triples = true;
        for (int di = -r; di <= r; ++di)
          for (int dj = -r; dj <= r; ++dj)
            for (int dk = -r; dk <= r; ++dk) {
              const int slot = ((di + r) * width + (dj + r)) * width + (dk + r);
              const int other = grid.find_node(i + di, j + dj, k + dk);
              if (other < 0 || free_node_index(other) < 0) { // no free DOF there
                offsets(fi, slot) = -1;
                continue;
              }
              offsets(fi, slot) = length;
              const int count = components(other);
              length += count;
              all_triples = all_triples && count == 3;
            }
        list_length(fi) = length;
        if (interleaved) triples(fi) = all_triples ? 1 : 0;
      });
  // Each node's first value: its rows times its list, summed over the nodes before it
  // (the free DOFs are numbered consecutively in free-node order: classify_dofs).
  DeviceView<std::size_t*> node_first("implicit.node_first", nodes + 1);
  Kokkos::parallel_scan(
      "ipg::tangent_pattern_scan", Kokkos::RangePolicy<ExecSpace>(0, nodes),
      KOKKOS_LAMBDA(const int fi, std::size_t& sum, const bool final) {
        if (final) node_first(fi) = sum;
        sum += static_cast<std::size_t>(components(free_nodes(fi))) * list_length(fi);
        if (final && fi + 1 == nodes) node_first(nodes) = sum;
      });
  std::size_t nonzeros = 0;
  Kokkos::deep_copy(nonzeros, Kokkos::subview(node_first, nodes));
  pattern.nonzeros = nonzeros;
  pattern.columns =
      DeviceView<int*>(Kokkos::view_alloc(Kokkos::WithoutInitializing, "implicit.columns"), nonzeros);
  auto columns = pattern.columns;
  // Second pass: the row offsets and each row's copy of its node's column list.
  Kokkos::parallel_for(
      "ipg::tangent_pattern_columns", Kokkos::RangePolicy<ExecSpace>(0, nodes), KOKKOS_LAMBDA(const int fi) {
        const int node = free_nodes(fi);
        int i, j, k;
        grid.node_ijk(node, i, j, k);
        const std::size_t first = node_first(fi), length = list_length(fi);
        std::size_t at = first;
        for (int di = -r; di <= r; ++di)
          for (int dj = -r; dj <= r; ++dj)
            for (int dk = -r; dk <= r; ++dk) {
              const int slot = ((di + r) * width + (dj + r)) * width + (dk + r);
              if (offsets(fi, slot) < 0) continue;
              const int other = grid.find_node(i + di, j + dj, k + dk);
              for (int c = 0; c < 3; ++c) {
                if (blocks)
                  columns(at++) = 3 * free_node_index(other) + c;
                else if (dof(other, c) >= 0)
                  columns(at++) = dof(other, c);
              }
            }
        int n = 0;
        for (int a = 0; a < 3; ++a) {
          const int row = blocks ? 3 * fi + a : dof(node, a);
          if (row < 0) continue;
          if (n > 0)
            for (std::size_t m = 0; m < length; ++m)
              columns(first + n * length + m) = columns(first + m);
          rows(row) = first + n * length;
          ++n;
        }
      });
  Kokkos::deep_copy(Kokkos::subview(rows, pattern.rows), nonzeros);
  return pattern;
}

void assemble_hessian(const Grid& grid, ShapeFunction shape, const Particles& particles,
                      const std::vector<MaterialRange>& materials, const ParticleBins* bins,
                      const ImplicitGrid& ig, const DeviceView<double* [9][9]>& tangent,
                      const NewmarkParameters& nm, const TangentPattern& pattern,
                      const DeviceView<double*>& values, const DeviceView<const int*>* mass_node_list,
                      bool projected_tangent) {
  Kokkos::deep_copy(values, 0.0);
  auto x = particles.x;
  auto f_n = particles.F;
  auto volume0 = particles.volume0;
  auto dof = ig.dof;
  auto free_node_index = ig.free_node_index;
  auto rows = pattern.row_offsets;
  auto offsets = pattern.neighbour_offset;
  const bool blocks = pattern.layout == MatrixLayout::NodeBlocks;
  const bool interleaved = pattern.interleaved;
  const int r = pattern.reach, width = 2 * r + 1;
  const int centre = pattern.centre_slot();
  const double c = nm.deformation_scale();
  dispatch_shape(shape, [&](auto shape_tag) {
    using Shape = decltype(shape_tag);
    constexpr int S = Shape::support, S3 = S * S * S;
    // The stencil nodes of a base: their nodes, neighbour slots relative to the
    // stencil's first node, and each component's column position within the
    // neighbour's columns (the component for node blocks, else its rank among the free
    // ones; -1 when fixed: fixed components stay decoupled).
    struct StencilNodes {
      int node_of[S3], slot_of[S3], column_of[S3][3];
      bool all_free = true;
    };
    auto stencil_nodes = KOKKOS_LAMBDA(const Stencil<Shape>& st, StencilNodes& sn) {
      int n = 0;
      sn.all_free = true;
      for_stencil<Shape>(grid, st, [&](int node, int i, int j, int k, double, const Vec3&) {
        sn.node_of[n] = node;
        sn.slot_of[n] = (i * width + j) * width + k;
        int rank = 0;
        for (int cc = 0; cc < 3; ++cc) {
          sn.column_of[n][cc] = dof(node, cc) < 0 ? -1 : blocks ? cc : rank++;
          sn.all_free = sn.all_free && sn.column_of[n][cc] >= 0;
        }
        ++n;
      });
    };
    // Per stencil node of particle p: F_n^T grad w.
    auto deformed_gradients = KOKKOS_LAMBDA(const Stencil<Shape>& st, int p, Vec3(&g)[S3]) {
      const Mat3 fnt = transpose(mat3_at(f_n, p));
      int n = 0;
      for_stencil<Shape>(grid, st, [&](int, int, int, int, double, const Vec3& grad) { g[n++] = fnt * grad; });
    };
    // T[a][cd] = c V0 sum_b A[3a+b][cd] g^b: the row node's factor of its blocks.
    auto row_factor = KOKKOS_LAMBDA(int p, const Vec3& g, double(&t)[3][9]) {
      const double scale = c * volume0(p);
      for (int a = 0; a < 3; ++a)
        for (int cd = 0; cd < 9; ++cd) {
          double sum = 0;
          for (int b = 0; b < 3; ++b)
            sum += tangent(p, 3 * a + b, cd) * g[b];
          t[a][cd] = scale * sum;
        }
    };
    // Adds the S3 x S3 node blocks block(ni, a, nj, cc) to the rows of the stencil's
    // free nodes (coloured: no other thread writes those rows meanwhile; else atomic).
    auto add_blocks = KOKKOS_LAMBDA(auto atomic, const StencilNodes& sn, const auto& block) {
      constexpr bool kAtomic = decltype(atomic)::value;
      for (int ni = 0; ni < S3; ++ni) {
        const int row_node = sn.node_of[ni];
        const int fi = free_node_index(row_node);
        if (fi < 0) continue;
        const NodeRowEntries e = node_row_entries(dof, rows, blocks, interleaved, row_node, fi);
        const int stride = e.stride;
        // Neighbour slot of column node nj seen from this row node: slot_of[nj] + shift.
        const int shift = centre - sn.slot_of[ni];
        if (sn.all_free) {
          // Every stencil component free (the common case): the pattern lists the
          // neighbours z fastest, 3 columns each, so the S nodes along z of one
          // stencil line are 3 S consecutive entries of a row (CSR), or 9 S
          // consecutive values of the node's three rows (interleaved).
          if (interleaved) {
            for (int line = 0; line < S * S; ++line) {
              double* out = &values(e.start[0] + 3 * offsets(fi, sn.slot_of[S * line] + shift));
              for (int z = 0; z < S; ++z)
                for (int cc = 0; cc < 3; ++cc)
                  for (int a = 0; a < 3; ++a)
                    scatter_add<kAtomic>(out[9 * z + 3 * cc + a], block(ni, a, S * line + z, cc));
            }
            continue;
          }
          for (int a = 0; a < 3; ++a)
            for (int line = 0; line < S * S; ++line) {
              double* out = &values(e.start[a] + offsets(fi, sn.slot_of[S * line] + shift));
              for (int z = 0; z < S; ++z)
                for (int cc = 0; cc < 3; ++cc)
                  scatter_add<kAtomic>(out[3 * z + cc], block(ni, a, S * line + z, cc));
            }
          continue;
        }
        for (int nj = 0; nj < S3; ++nj) {
          const int base = offsets(fi, sn.slot_of[nj] + shift);
          if (base < 0) continue;
          for (int cc = 0; cc < 3; ++cc) {
            if (sn.column_of[nj][cc] < 0) continue;
            for (int a = 0; a < 3; ++a)
              if (dof(row_node, a) >= 0) // (node blocks: a fixed component's row has the mass term only)
                scatter_add<kAtomic>(values(e.start[a] + stride * (base + sn.column_of[nj][cc])),
                                     block(ni, a, nj, cc));
          }
        }
      }
    };
    if constexpr (S == 3) {
      if (bins) {
        // Quadratic B-splines with bins: the particles of one block that share a
        // stencil base share all 27 stencil nodes, so their node blocks are summed in
        // a dense local matrix that meets the tangent's rows once per base. The
        // scattered adds, which bound this kernel by memory, fall by the particles
        // per base (8 to 64 at 2 to 4 particles per cell per axis).
        constexpr int kBases = (Grid::kBlock + 1) * (Grid::kBlock + 1) * (Grid::kBlock + 1);
        constexpr int kLanes = 32; // the 27 column nodes, padded for vector loads
        // With a symmetric tangent (hyperelastic, or projected) the node blocks are
        // symmetric, block(nj, cc; ni, a) = block(ni, a; nj, cc): row node ni sums only
        // the column nodes from its own group of kGroup lanes (one vector) on, and the
        // others are read transposed. That skips 31 % of the multiply-adds.
        constexpr int kGroup = 8;
        static_assert(kLanes == 4 * kGroup && S3 > 3 * kGroup, "add_rows' four lane groups");
        constexpr int kChunk = 4; // particles per pass over the local matrix
        DeviceView<int*> by_base("implicit.assembly_by_base", bins->order.extent(0));
        auto order = bins->order;
        for (std::size_t m = 0; m < materials.size(); ++m) {
          const bool symmetric = projected_tangent || materials[m].plasticity == Plasticity::None;
          for (int colour = 0; colour < 8; ++colour) {
            const BlockColour colour_blocks(*bins, static_cast<int>(m), colour);
            for_each_tile(
                "ipg::assemble_hessian", grid, *bins, colour_blocks.key(0), colour_blocks.count(),
                KOKKOS_LAMBDA(const BlockTile& tile, int q_begin, int q_end, int) {
                  // The block's particles by stencil base (a stable counting sort into
                  // this block's slice of by_base).
                  auto base_of = [&](int p) {
                    const Stencil<Shape> st(row3(x, p), grid.inv_h);
                    int id = 0;
                    for (int d = 0; d < 3; ++d)
                      id = id * (Grid::kBlock + 1) + (st.base[d] - tile.origin[d]);
                    return id;
                  };
                  int start[kBases + 1] = {0};
                  for (int q = q_begin; q < q_end; ++q)
                    ++start[base_of(order(q)) + 1];
                  for (int b = 0; b < kBases; ++b)
                    start[b + 1] += start[b];
                  int cursor[kBases];
                  for (int b = 0; b < kBases; ++b)
                    cursor[b] = q_begin + start[b];
                  for (int q = q_begin; q < q_end; ++q) {
                    const int p = order(q);
                    by_base(cursor[base_of(p)]++) = p;
                  }
                  // local[3 ni + a][cc][nj]: column nodes fastest, so that the update of
                  // one row is whole-vector multiply-adds over the column nodes.
                  double local[3 * S3][3][kLanes];
                  // Adds the node blocks of the kCount particles from by_base(q0) on to
                  // local (the base's first ones set them: no pass to zero the matrix).
                  // The local matrix (62 kB) does not fit in L1, and one particle's
                  // update is 3 multiply-adds per value loaded and stored: several
                  // particles per pass make each load and store carry 3 kCount.
                  auto add_particles = [&](int q0, auto count_tag, auto first_of_base) {
                    constexpr int kCount = decltype(count_tag)::value;
                    constexpr bool kSet = decltype(first_of_base)::value;
                    int particle[kCount];
                    Vec3 g[kCount][S3];
                    double g_by_component[kCount][3][kLanes];
                    for (int q = 0; q < kCount; ++q) {
                      particle[q] = by_base(q0 + q);
                      deformed_gradients(Stencil<Shape>(row3(x, particle[q]), grid.inv_h), particle[q], g[q]);
                      for (int d = 0; d < 3; ++d)
                        for (int nj = 0; nj < kLanes; ++nj)
                          g_by_component[q][d][nj] = nj < S3 ? g[q][nj][d] : 0.0;
                    }
                    // Row nodes [ni_begin, ni_end), column lanes from kFirst on (a
                    // constant, so that the lane loops stay whole vectors).
                    auto add_rows = [&](auto first_lane, int ni_begin, int ni_end) {
                      constexpr int kFirst = decltype(first_lane)::value;
                      for (int ni = ni_begin; ni < ni_end; ++ni) {
                        double t[kCount][3][9];
                        for (int q = 0; q < kCount; ++q)
                          row_factor(particle[q], g[q][ni], t[q]);
                        for (int a = 0; a < 3; ++a)
                          for (int cc = 0; cc < 3; ++cc) {
                            double* out = local[3 * ni + a][cc];
                            for (int nj = kFirst; nj < kLanes; ++nj) {
                              double sum = kSet ? 0.0 : out[nj];
                              for (int q = 0; q < kCount; ++q)
                                for (int d = 0; d < 3; ++d)
                                  sum += t[q][a][3 * cc + d] * g_by_component[q][d][nj];
                              out[nj] = sum;
                            }
                          }
                      }
                    };
                    if (!symmetric) {
                      add_rows(std::integral_constant<int, 0>{}, 0, S3);
                      return;
                    }
                    add_rows(std::integral_constant<int, 0>{}, 0, kGroup);
                    add_rows(std::integral_constant<int, kGroup>{}, kGroup, 2 * kGroup);
                    add_rows(std::integral_constant<int, 2 * kGroup>{}, 2 * kGroup, 3 * kGroup);
                    add_rows(std::integral_constant<int, 3 * kGroup>{}, 3 * kGroup, S3);
                  };
                  auto local_block = [&](int ni, int a, int nj, int cc) {
                    if (!symmetric || nj >= kGroup * (ni / kGroup)) return local[3 * ni + a][cc][nj];
                    return local[3 * nj + cc][a][ni];
                  };
                  for (int b = 0; b < kBases; ++b) {
                    const int first = q_begin + start[b], last = q_begin + start[b + 1];
                    if (first == last) continue;
                    int q = first;
                    auto add = [&](auto count_tag) {
                      if (q == first)
                        add_particles(q, count_tag, std::true_type{});
                      else
                        add_particles(q, count_tag, std::false_type{});
                      q += decltype(count_tag)::value;
                    };
                    while (last - q >= kChunk)
                      add(std::integral_constant<int, kChunk>{});
                    while (q < last)
                      add(std::integral_constant<int, 1>{});
                    StencilNodes sn;
                    stencil_nodes(Stencil<Shape>(row3(x, by_base(first)), grid.inv_h), sn);
                    add_blocks(std::false_type{}, sn, local_block);
                  }
                });
          }
        }
        return;
      }
    }
    // One particle's S3 x S3 node blocks, added straight to the rows.
    auto body = KOKKOS_LAMBDA(auto atomic, const int p) {
      const Stencil<Shape> st(row3(x, p), grid.inv_h);
      StencilNodes sn;
      stencil_nodes(st, sn);
      Vec3 g[S3];
      deformed_gradients(st, p, g);
      double t[S3][3][9];
      for (int ni = 0; ni < S3; ++ni)
        row_factor(p, g[ni], t[ni]);
      add_blocks(atomic, sn, [&](int ni, int a, int nj, int cc) {
        return t[ni][a][3 * cc] * g[nj][0] + t[ni][a][3 * cc + 1] * g[nj][1] + t[ni][a][3 * cc + 2] * g[nj][2];
      });
    };
    for_all_scattering("ipg::assemble_hessian", bins, materials, body);
  });
  // Mass term on the diagonal (node blocks: also on the decoupled fixed components).
  auto free_nodes = ig.free_nodes;
  auto mass = ig.mass;
  const double ms = nm.mass_scale();
  const bool all = mass_node_list == nullptr;
  const DeviceView<const int*> mass_nodes = all ? DeviceView<const int*>() : *mass_node_list;
  Kokkos::parallel_for(
      "ipg::assemble_hessian_mass",
      Kokkos::RangePolicy<ExecSpace>(0, all ? ig.free_node_count : static_cast<int>(mass_nodes.extent(0))),
      KOKKOS_LAMBDA(const int t) {
        const int fi = all ? t : mass_nodes(t);
        const int node = free_nodes(fi);
        const NodeRowEntries e = node_row_entries(dof, rows, blocks, interleaved, node, fi);
        int rank = 0;
        for (int a = 0; a < 3; ++a) {
          if (e.start[a] < 0) continue;
          const int position = blocks ? a : rank++;
          values(e.start[a] + e.stride * (offsets(fi, centre) + position)) += mass(node) * ms;
        }
      });
}

void free_to_node_blocks(const ImplicitGrid& ig, const ConstFreeVector& x, const FreeVector& blocks) {
  auto free_nodes = ig.free_nodes;
  auto dof = ig.dof;
  Kokkos::parallel_for(
      "ipg::free_to_node_blocks", Kokkos::RangePolicy<ExecSpace>(0, ig.free_node_count),
      KOKKOS_LAMBDA(const int fi) {
        const int node = free_nodes(fi);
        for (int a = 0; a < 3; ++a)
          blocks(3 * fi + a) = dof(node, a) >= 0 ? x(dof(node, a)) : 0.0;
      });
}

void node_blocks_to_free(const ImplicitGrid& ig, const ConstFreeVector& blocks, const FreeVector& x) {
  auto free_nodes = ig.free_nodes;
  auto dof = ig.dof;
  Kokkos::parallel_for(
      "ipg::node_blocks_to_free", Kokkos::RangePolicy<ExecSpace>(0, ig.free_node_count),
      KOKKOS_LAMBDA(const int fi) {
        const int node = free_nodes(fi);
        for (int a = 0; a < 3; ++a)
          if (dof(node, a) >= 0) x(dof(node, a)) = blocks(3 * fi + a);
      });
}

void implicit_commit(const Grid& grid, ShapeFunction shape, Particles& particles,
                     const std::vector<MaterialRange>& materials, ImplicitGrid& ig, const ImplicitParticles& ip,
                     const NewmarkParameters& nm, double damping, const ConstFreeVector& du_free) {
  scatter_free_to_nodes(ig, du_free, ig.du);
  // v^{n+1} into `direction`, a^{n+1} into `force` (both free to reuse now).
  auto mass = ig.mass;
  auto du = ig.du, du_star = ig.du_star, v_n = ig.v_n, a_n = ig.a_n;
  auto v1 = ig.direction, a1 = ig.force;
  auto dof = ig.dof;
  const double ms = nm.mass_scale(), dt = nm.dt, gamma = nm.gamma;
  const double damp = damping < 1.0 ? damping : 1.0;
  Kokkos::parallel_for(
      "ipg::implicit_end_of_step_grid", Kokkos::RangePolicy<ExecSpace>(0, grid.node_count()),
      KOKKOS_LAMBDA(const int node) {
        for (int d = 0; d < 3; ++d) {
          if (mass(node) <= 0) {
            v1(node, d) = a1(node, d) = 0;
            continue;
          }
          const double a = (du(node, d) - du_star(node, d)) * ms;
          a1(node, d) = a;
          // Dirichlet components keep their prescribed velocity (consistent with du).
          const double scale = dof(node, d) == kFixedDof ? 1.0 : damp;
          v1(node, d) = scale * (v_n(node, d) + dt * ((1.0 - gamma) * a_n(node, d) + gamma * a));
        }
      });
  G2POptions options;
  options.update_F = false; // F becomes the converged F_trial
  options.store_acceleration = nm.carry_acceleration;
  if (nm.velocity_kinematics) {
    options.position_scale = dt;
    g2p_apic(grid, shape, particles, v1, v1, a1, options);
  } else {
    options.position_scale = 1.0;
    g2p_apic(grid, shape, particles, v1, du, a1, options);
  }
  Kokkos::deep_copy(particles.F, ip.F_trial);
  apply_return_map(particles, materials, dt);
  if (!nm.carry_acceleration) Kokkos::deep_copy(particles.a, 0.0);
}

} // namespace ipg

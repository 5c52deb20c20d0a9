#pragma once
// What one grid boundary condition does at one node: the single statement of each
// condition's meaning, applied by both integrators (the explicit one to its updated
// grid velocity, the implicit one as Dirichlet DOFs or normal constraints).
#include "core/grid.hpp"
#include "core/scene.hpp"
#include "kernels/transfers.hpp"

namespace ipg {

struct NodeConstraint {
  enum Kind { kFree = 0, kVelocity = 1, kAxes = 2, kNormal = 3 };
  int kind = kFree;
  double target[3] = {0, 0, 0}; // kVelocity: the node's velocity
  int axes = 0;                 // kAxes: bit d set: velocity component d is zero
  double normal[3] = {0, 0, 1}; // kNormal: the velocity along this unit normal is zero
  double friction = 0;          // kNormal: Coulomb coefficient of the tangential motion
};

// Whether node (i, j, k) is in a surface collider's layer: behind its plane, and for a
// frictional wall also within the first cell in front of it. The nodes behind the
// plane carry under half of a touching particle's B-spline weight, too little for
// friction to hold the material (a block under mu = 1.2 tan(theta) slipped by 12 %
// (explicit) and 25 % (implicit) of the free slide with them alone, 1-2 % with the
// layer, about its elastic shear). The frictional wall's surface then sits up to one
// cell in front of the plane instead of up to one cell behind it.
KOKKOS_INLINE_FUNCTION bool in_collider_layer(const Grid& grid, int i, int j, int k, const GridBoundary& b) {
  const double dist = (i * grid.h - b.point[0]) * b.normal[0] + (j * grid.h - b.point[1]) * b.normal[1] +
                      (k * grid.h - b.point[2]) * b.normal[2];
  return dist < (b.friction > 0 ? grid.h : 0.0);
}

// `probe` is the velocity that decides one-sided conditions (moving into a wall):
// the explicit step's updated grid velocity, the implicit step's predicted one
// (v^n + dt f_ext / m). A node resting on a wall (probe normal velocity 0) counts as
// moving into it, so that it stays put in both.
KOKKOS_INLINE_FUNCTION NodeConstraint node_constraint(const Grid& grid, int i, int j, int k, const GridBoundary& b,
                                                      const double probe[3]) {
  NodeConstraint c;
  const int idx[3] = {i, j, k};
  const double xn[3] = {i * grid.h, j * grid.h, k * grid.h};
  switch (static_cast<BoundaryKind>(b.kind)) {
  case BoundaryKind::BoundingBox:
    for (int d = 0; d < 3; ++d)
      if ((idx[d] < b.layer_cells && probe[d] <= 0) || (idx[d] > grid.n - b.layer_cells && probe[d] >= 0))
        c.axes |= 1 << d;
    if (c.axes) c.kind = NodeConstraint::kAxes;
    break;
  case BoundaryKind::SurfaceCollider: {
    if (!in_collider_layer(grid, i, j, k, b)) break;
    double vn = 0;
    for (int d = 0; d < 3; ++d)
      vn += probe[d] * b.normal[d];
    const auto surface = static_cast<SurfaceType>(b.surface);
    if (surface == SurfaceType::Sticky) {
      c.kind = NodeConstraint::kVelocity;
      break;
    }
    if (surface == SurfaceType::Separate && vn > 0) break; // moving away: free
    c.kind = NodeConstraint::kNormal;
    for (int d = 0; d < 3; ++d)
      c.normal[d] = b.normal[d];
    c.friction = b.friction;
    break;
  }
  case BoundaryKind::Cuboid: {
    bool inside = true;
    for (int d = 0; d < 3; ++d)
      inside = inside && kmath::fabs(xn[d] - b.point[d]) <= b.size[d];
    if (!inside) break;
    c.kind = NodeConstraint::kVelocity;
    for (int d = 0; d < 3; ++d)
      c.target[d] = b.velocity[d];
    break;
  }
  default:
    break;
  }
  return c;
}

// The explicit integrator's reading: v projected onto the constraint, with Coulomb
// friction on a normal constraint (the tangential speed drops by mu times the
// normal speed removed).
KOKKOS_INLINE_FUNCTION void constrain_velocity(const NodeConstraint& c, double v[3]) {
  switch (c.kind) {
  case NodeConstraint::kVelocity:
    for (int d = 0; d < 3; ++d)
      v[d] = c.target[d];
    break;
  case NodeConstraint::kAxes:
    for (int d = 0; d < 3; ++d)
      if (c.axes & (1 << d)) v[d] = 0;
    break;
  case NodeConstraint::kNormal: {
    const double vn = v[0] * c.normal[0] + v[1] * c.normal[1] + v[2] * c.normal[2];
    for (int d = 0; d < 3; ++d)
      v[d] -= vn * c.normal[d];
    if (c.friction > 0 && vn < 0) {
      const double vt = kmath::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
      const double scale = vt > 0 ? kmath::fmax(0.0, 1.0 - c.friction * (-vn) / vt) : 0.0;
      for (int d = 0; d < 3; ++d)
        v[d] *= scale;
    }
    break;
  }
  default:
    break;
  }
}

// The axis of a normal that is a coordinate direction, or -1.
KOKKOS_INLINE_FUNCTION int normal_axis(const double normal[3]) {
  for (int d = 0; d < 3; ++d)
    if (kmath::fabs(normal[d]) > 1.0 - 1e-12) return d;
  return -1;
}

// How the constraints at one node combine: each as it says, except that an oblique
// normal together with another axis or normal constraint (not along the same normal)
// holds the node at rest. One projected row cannot state two walls (implicit), and
// projecting onto one plane after the other leaves a velocity across the first
// (explicit); the node sits in a corner of two walls, where at rest is the safe answer.
// A prescribed velocity (sticky wall, cuboid) keeps its target.
struct ConstraintMix {
  bool velocity = false, oblique = false, other = false, conflict = false;
  double oblique_normal[3] = {0, 0, 0}, other_normal[3] = {0, 0, 0};

  KOKKOS_INLINE_FUNCTION void add(const NodeConstraint& c) {
    if (c.kind == NodeConstraint::kVelocity) velocity = true;
    if (c.kind == NodeConstraint::kAxes) {
      if (oblique) conflict = true;
      other = true;
      other_normal[0] = other_normal[1] = other_normal[2] = 0; // an axis is not a plane's normal
    }
    if (c.kind != NodeConstraint::kNormal) return;
    const bool is_oblique = normal_axis(c.normal) < 0;
    double* seen = is_oblique ? oblique_normal : other_normal;
    if (is_oblique ? (oblique || other) : oblique) {
      const double* first = oblique ? oblique_normal : other_normal;
      const double along = first[0] * c.normal[0] + first[1] * c.normal[1] + first[2] * c.normal[2];
      if (kmath::fabs(along) < 1.0 - 1e-9) conflict = true;
    }
    for (int d = 0; d < 3; ++d)
      seen[d] = c.normal[d];
    (is_oblique ? oblique : other) = true;
  }
  // The node is held at rest (velocity 0 on every component not prescribed).
  KOKKOS_INLINE_FUNCTION bool hold() const { return conflict && !velocity; }
};

} // namespace ipg

#include "core/particles.hpp"
#include "core/grid.hpp"

namespace ipg {

void Particles::allocate(int n, int n_colour) {
  count = n;
  colour_coefficients = n_colour;
  x = decltype(x)("particles.x", n);
  v = decltype(v)("particles.v", n);
  a = decltype(a)("particles.a", n);
  C = decltype(C)("particles.C", n);
  F = decltype(F)("particles.F", n);
  plastic = decltype(plastic)("particles.plastic", n);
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
}

void GridFields::allocate(const Grid& grid) {
  const int n = grid.node_count();
  mass = decltype(mass)("grid.mass", n);
  momentum = decltype(momentum)("grid.momentum", n);
  force = decltype(force)("grid.force", n);
  acceleration = decltype(acceleration)("grid.acceleration", n);
  external_force = decltype(external_force)("grid.external_force", n);
  prescribed_mass = decltype(prescribed_mass)("grid.prescribed_mass", n);
  prescribed_momentum = decltype(prescribed_momentum)("grid.prescribed_momentum", n);
}

} // namespace ipg

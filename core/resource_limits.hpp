#pragma once
// Limits checked before work: how much memory a run will need, against what the
// machine has, so that a scene too big is refused with the estimate instead of
// exhausting memory (or overflowing an index) halfway through.
#include <cstddef>
#include <string>

namespace ipg {

// Memory a run holds per particle, rounded up: the particle arrays (about 60 doubles:
// x, v, C, F, a, the rest covariance, plastic state, mass, volumes, colour), their sort
// bins, and their share of the grid fields and, implicit, of the DOF vectors, the
// Krylov basis and the assembled tangent blocks. Measured peaks (benchmarks/run.sh
// scaling, 1e6 particles, 8 per cell): 831 MB explicit, 3162 MB implicit.
constexpr double kExplicitBytesPerParticle = 1536;
constexpr double kImplicitBytesPerParticle = 4096;

// The memory this process may still use [bytes]: MemAvailable of /proc/meminfo, else
// the physical memory; an IPG_MEMORY_LIMIT_MB environment variable caps it (tests).
double available_memory_bytes();

// Throws SceneError(key) when `bytes` exceeds the available memory, naming `what`
// and both figures.
void require_memory(double bytes, const std::string& key, const std::string& what);

} // namespace ipg

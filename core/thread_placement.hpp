#pragma once
// Default OpenMP thread placement. Kokkos' OpenMP back end warns, and threads float
// between cores, unless OMP_PROC_BIND is set; the OpenMP runtime reads it once when
// the program loads, so it cannot be set later from inside the process.

namespace ipg {

// Call first in main(). When the user set neither OMP_PROC_BIND nor OMP_PLACES (and
// IPG_THREAD_PLACEMENT is not "off"), re-executes the program once with
// OMP_PROC_BIND=spread and OMP_PLACES=threads. Returns (does nothing) otherwise, or if
// the re-execution fails.
void apply_default_thread_placement(char** argv);

} // namespace ipg

#include "core/thread_placement.hpp"
#include <cstdlib>
#include <cstring>
#include <unistd.h>

namespace ipg {

void apply_default_thread_placement(char** argv) {
  const char* choice = std::getenv("IPG_THREAD_PLACEMENT");
  if (choice && std::strcmp(choice, "off") == 0) return;
  if (std::getenv("OMP_PROC_BIND") || std::getenv("OMP_PLACES")) return;
  setenv("OMP_PROC_BIND", "spread", 0);
  setenv("OMP_PLACES", "threads", 0);
  // /proc/self/exe: the running binary whatever argv[0] and PATH say (Linux).
  execv("/proc/self/exe", argv);
  // Not re-executed: leave the environment as the user had it (Kokkos will warn).
  unsetenv("OMP_PROC_BIND");
  unsetenv("OMP_PLACES");
}

} // namespace ipg

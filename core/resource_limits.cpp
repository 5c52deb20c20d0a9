#include "core/resource_limits.hpp"
#include "core/scene.hpp"
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

namespace ipg {

double available_memory_bytes() {
  double bytes = 0;
  std::ifstream meminfo("/proc/meminfo");
  std::string key;
  double value = 0;
  std::string unit;
  while (meminfo >> key >> value >> unit)
    if (key == "MemAvailable:") {
      bytes = value * 1024.0;
      break;
    }
  if (!(bytes > 0))
    bytes = static_cast<double>(sysconf(_SC_PHYS_PAGES)) * static_cast<double>(sysconf(_SC_PAGESIZE));
  if (const char* cap = std::getenv("IPG_MEMORY_LIMIT_MB"); cap && *cap) {
    const double limit = std::strtod(cap, nullptr) * 1024.0 * 1024.0;
    if (limit > 0 && limit < bytes) bytes = limit;
  }
  return bytes;
}

void require_memory(double bytes, const std::string& key, const std::string& what) {
  const double available = available_memory_bytes();
  if (bytes <= available) return;
  char text[256];
  std::snprintf(text, sizeof text, "%s needs about %.3g GB of memory, but %.3g GB are available", what.c_str(),
                bytes / 1e9, available / 1e9);
  throw SceneError(key, text);
}

} // namespace ipg

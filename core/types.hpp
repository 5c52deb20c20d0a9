#pragma once
// Memory and execution spaces shared by the data model and the kernels.
#include <Kokkos_Core.hpp>
#include <string>
#include <vector>

namespace ipg {

using ExecSpace = Kokkos::DefaultExecutionSpace;
using MemSpace = ExecSpace::memory_space;
template <class T> using DeviceView = Kokkos::View<T, MemSpace>;

// A host vector copied into a new device view.
template <class T> DeviceView<T*> to_device(const std::vector<T>& values, const std::string& label) {
  DeviceView<T*> view(label, values.size());
  auto host = Kokkos::create_mirror_view(view);
  for (std::size_t i = 0; i < values.size(); ++i)
    host(i) = values[i];
  Kokkos::deep_copy(view, host);
  return view;
}

} // namespace ipg

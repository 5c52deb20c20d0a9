#pragma once
// Memory and execution spaces shared by the data model and the kernels.
#include <Kokkos_Core.hpp>

namespace ipg {

using ExecSpace = Kokkos::DefaultExecutionSpace;
using MemSpace = ExecSpace::memory_space;
template <class T> using DeviceView = Kokkos::View<T, MemSpace>;

} // namespace ipg

// GoogleTest main that brings Kokkos up once for the whole test binary.
#include "core/heap_tuning.hpp"
#include "core/thread_placement.hpp"
#include <Tpetra_Core.hpp>
#include <gtest/gtest.h>

int main(int argc, char** argv) {
  ipg::apply_default_thread_placement(argv);
  ipg::keep_freed_heap_memory();
  ::testing::InitGoogleTest(&argc, argv);
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  return RUN_ALL_TESTS();
}

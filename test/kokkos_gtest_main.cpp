// GoogleTest main that brings Kokkos up once for the whole test binary.
#include <Tpetra_Core.hpp>
#include <gtest/gtest.h>

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  return RUN_ALL_TESTS();
}

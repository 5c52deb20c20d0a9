#!/usr/bin/env bash
# The builds behind the ctest labels `sanitize` and `fuzz` (run by ./test.sh after the
# main build; scripts/setup_deps.sh installs clang and libFuzzer):
#   build-sanitize  the unit tests with AddressSanitizer + UndefinedBehaviorSanitizer (gcc, -O2:
#                   at -O1 Kokkos' abstractions stay un-inlined and the tests ran 10x slower)
#   build-fuzz      the libFuzzer harnesses of fuzz/ (clang)
# Both directories sit beside ./build (or $IPG_BUILD_DIR) and are reused when warm.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${IPG_BUILD_DIR:-$ROOT/build}"
CACHE_ROOT="${IPG_CACHE_DIR:-/var/cache/ipg-sim}"
TRILINOS_PREFIX="$(cat "$CACHE_ROOT/current-trilinos-prefix")"
JOBS="${IPG_JOBS:-2}"

# The sanitizer build compiles everything again (12 min cold here), so it goes through
# ccache, whose cache lives beside the Trilinos one: a fresh clone then compiles what
# changed only. Paths are taken relative to the checkout, so clones share the cache.
export CCACHE_DIR="$CACHE_ROOT/ccache" CCACHE_BASEDIR="$ROOT" CCACHE_NOHASHDIR=1 CCACHE_MAXSIZE=5G
SANITIZE="$BUILD-sanitize"
if [[ ! -f "$SANITIZE/CMakeCache.txt" ]] || ! grep -q "$TRILINOS_PREFIX" "$SANITIZE/CMakeCache.txt"; then
  echo "[checks] configuring the sanitizer build in $SANITIZE"
  cmake -S "$ROOT" -B "$SANITIZE" -G Ninja -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-O2 -g" \
    -DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DIPG_SANITIZE=ON -DIPG_WARNINGS_AS_ERRORS=OFF \
    -DTrilinos_DIR="$TRILINOS_PREFIX/lib/cmake/Trilinos" >/dev/null
fi
mapfile -t unit_tests < <(ctest --test-dir "$SANITIZE" -N -L unit | awk '/Test +#/ {print $3}')
echo "[checks] building ${#unit_tests[@]} unit tests with ASan + UBSan"
cmake --build "$SANITIZE" -j "$JOBS" --target "${unit_tests[@]}"

FUZZ="$BUILD-fuzz"
if [[ ! -f "$FUZZ/CMakeCache.txt" ]] || ! grep -q "$TRILINOS_PREFIX" "$FUZZ/CMakeCache.txt"; then
  echo "[checks] configuring the fuzz harnesses in $FUZZ (clang)"
  CC=clang CXX=clang++ cmake -S "$ROOT/fuzz" -B "$FUZZ" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DTeuchos_DIR="$TRILINOS_PREFIX/lib/cmake/Teuchos" >/dev/null
fi
echo "[checks] building the fuzz harnesses"
cmake --build "$FUZZ" -j "$JOBS"

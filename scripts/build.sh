#!/usr/bin/env bash
# Installs dependencies (scripts/setup_deps.sh, cached) and configures and builds
# the project into ./build (or $IPG_BUILD_DIR).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${IPG_BUILD_DIR:-$ROOT/build}"
bash "$ROOT/scripts/setup_deps.sh"
CACHE_ROOT="${IPG_CACHE_DIR:-/var/cache/ipg-sim}"
TRILINOS_PREFIX="$(cat "$CACHE_ROOT/current-trilinos-prefix")"
if [[ ! -f "$BUILD/CMakeCache.txt" ]] || ! grep -q "$TRILINOS_PREFIX" "$BUILD/CMakeCache.txt"; then
  echo "[build] configuring in $BUILD"
  cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DTrilinos_DIR="$TRILINOS_PREFIX/lib/cmake/Trilinos"
fi
echo "[build] compiling (the Trilinos-heavy translation units take a few minutes each)"
cmake --build "$BUILD" -j "${IPG_JOBS:-2}"

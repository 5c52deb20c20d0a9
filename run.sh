#!/usr/bin/env bash
# The main job: set up (idempotent), build, and run the default scene (an elastic
# jelly cube dropped onto the floor). Output: out/jelly_drop/.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bash "$ROOT/scripts/build.sh"
export OMP_PROC_BIND="${OMP_PROC_BIND:-false}"
"${IPG_BUILD_DIR:-$ROOT/build}/drivers/jelly_drop" --out "$ROOT/out/jelly_drop" "$@"

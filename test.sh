#!/usr/bin/env bash
# The tests: set up (idempotent), build, and run every ctest test (unit, cli, perf).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
bash "$ROOT/scripts/build.sh"
cd "${IPG_BUILD_DIR:-$ROOT/build}"
ctest --output-on-failure "$@"

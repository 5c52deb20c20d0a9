#!/usr/bin/env bash
# Installs everything the engine needs on Debian 12 and builds the Trilinos subset
# (Kokkos with OpenMP, KokkosKernels, Teuchos, Tpetra, Belos, Ifpack2, NOX, and for
# multigrid MueLu with Xpetra and Amesos2/KLU2) from
# Debian's trilinos source package into a cache prefix outside the checkout.
# Idempotent: a second run with the same recipe does no dependency work.
set -euo pipefail

CACHE_ROOT="${IPG_CACHE_DIR:-/var/cache/ipg-sim}"
APT_PACKAGES=(build-essential cmake ninja-build pkg-config dpkg-dev
  openmpi-bin libopenmpi-dev libhdf5-openmpi-dev libblas-dev liblapack-dev
  libgtest-dev libgmock-dev nlohmann-json3-dev zlib1g-dev gnuplot-nox clang-format python3-numpy
  ffmpeg clang libclang-rt-14-dev ccache)

log() { printf '[setup %s] %s\n' "$(date +%H:%M:%S)" "$*"; }

# A deb-src line for the archive this machine already installs Debian packages from
# (its apt configuration, one-line or deb822 format), for this release's main suite.
debian_source_line() {
  local codename uri
  codename=$(. /etc/os-release && echo "${VERSION_CODENAME:?no VERSION_CODENAME in /etc/os-release}")
  uri=$(
    {
      cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null |
        awk -v c="$codename" '$1 == "deb" { for (i = 2; i <= NF; i++) if ($i ~ /^\[/) { while ($i !~ /\]$/) i++ } else { if ($(i+1) == c) print $i; break } }'
      for f in /etc/apt/sources.list.d/*.sources; do
        [[ -f "$f" ]] || continue
        awk -v c="$codename" 'BEGIN { RS = ""; FS = "\n" }
          { types = ""; uris = ""; suites = "";
            for (i = 1; i <= NF; i++) {
              if ($i ~ /^Types:/) types = $i; else if ($i ~ /^URIs:/) uris = $i; else if ($i ~ /^Suites:/) suites = $i }
            if (types ~ /[ \t]deb([ \t]|$)/ && (suites " ") ~ ("[ \t]" c "[ \t]")) { split(uris, u, /[ \t]+/); print u[2] } }' "$f"
      done
    } | head -n1
  )
  [[ -n "$uri" ]] || { echo "setup_deps: no apt source for Debian $codename found in /etc/apt" >&2; return 1; }
  echo "deb-src $uri $codename main"
}

# --- Debian packages -------------------------------------------------------
missing=()
for pkg in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed' || missing+=("$pkg")
done
if ((${#missing[@]})); then
  log "installing Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  log "Debian packages present"
fi

# --- Trilinos ---------------------------------------------------------------
# The cache key is the hash of this recipe's Trilinos part, so editing the options
# below rebuilds, while unrelated edits to the package list above do not.
TRILINOS_VERSION=13.2.0
TRILINOS_OPTIONS=(
  -DCMAKE_BUILD_TYPE=Release
  -DBUILD_SHARED_LIBS=ON
  -DTPL_ENABLE_MPI=ON
  -DTPL_ENABLE_BLAS=ON
  -DTPL_ENABLE_LAPACK=ON
  -DTrilinos_ENABLE_Fortran=OFF
  -DTrilinos_ENABLE_ALL_PACKAGES=OFF
  -DTrilinos_ENABLE_ALL_OPTIONAL_PACKAGES=OFF
  -DTrilinos_ENABLE_SECONDARY_TESTED_CODE=ON
  -DTrilinos_ENABLE_Kokkos=ON
  -DTrilinos_ENABLE_KokkosKernels=ON
  -DTrilinos_ENABLE_Teuchos=ON
  -DTrilinos_ENABLE_Tpetra=ON
  -DTrilinos_ENABLE_Belos=ON
  -DTrilinos_ENABLE_Ifpack2=ON
  -DTrilinos_ENABLE_NOX=ON
  -DTrilinos_ENABLE_MueLu=ON
  -DTrilinos_ENABLE_Xpetra=ON
  -DTrilinos_ENABLE_Amesos2=ON
  -DAmesos2_ENABLE_KLU2=ON
  -DTrilinos_ENABLE_Epetra=OFF
  -DXpetra_ENABLE_Epetra=OFF
  -DMueLu_ENABLE_Epetra=OFF
  -DMueLu_ENABLE_Ifpack2=ON
  -DMueLu_ENABLE_Amesos2=ON
  -DMueLu_ENABLE_Belos=ON
  -DTrilinos_ENABLE_LOCA=OFF
  -DNOX_ENABLE_LOCA=OFF
  -DNOX_ENABLE_ABSTRACT_IMPLEMENTATION_EPETRA=OFF
  -DNOX_ENABLE_ABSTRACT_IMPLEMENTATION_THYRA=OFF
  -DTrilinos_ENABLE_OpenMP=ON
  -DKokkos_ENABLE_OPENMP=ON
  -DKokkos_ENABLE_SERIAL=OFF
  -DTpetra_INST_OPENMP=ON
  -DTpetra_INST_SERIAL=OFF
  # Explicit instantiation for our one type set (double, int, long long, OpenMP):
  # Trilinos builds longer, but a translation unit using MueLu then compiles in
  # seconds instead of ten minutes and 6 GB.
  -DTrilinos_ENABLE_EXPLICIT_INSTANTIATION=ON
  -DTpetra_INST_DOUBLE=ON
  -DTpetra_INST_FLOAT=OFF
  -DTpetra_INST_COMPLEX_DOUBLE=OFF
  -DTpetra_INST_COMPLEX_FLOAT=OFF
  -DTpetra_INST_INT_INT=OFF
  -DTpetra_INST_INT_LONG=OFF
  -DTpetra_INST_INT_LONG_LONG=ON
  -DTpetra_INST_INT_UNSIGNED=OFF
  -DTpetra_INST_INT_UNSIGNED_LONG=OFF
  -DTrilinos_ENABLE_TESTS=OFF
  -DTrilinos_ENABLE_EXAMPLES=OFF
)
RECIPE_HASH=$( (echo "$TRILINOS_VERSION"; printf '%s\n' "${TRILINOS_OPTIONS[@]}") | sha256sum | cut -c1-12)
PREFIX="$CACHE_ROOT/trilinos-$TRILINOS_VERSION-$RECIPE_HASH"
STAMP="$PREFIX/.ipg-complete"

if [[ -f "$STAMP" ]]; then
  log "Trilinos cached at $PREFIX"
else
  WORK="$CACHE_ROOT/build-$RECIPE_HASH"
  mkdir -p "$WORK"
  SRC=$(ls -d "$WORK"/trilinos-"$TRILINOS_VERSION"* 2>/dev/null | head -n1 || true)
  if [[ -z "$SRC" || ! -f "$SRC/CMakeLists.txt" ]]; then
    log "fetching Debian's trilinos source package"
    # A private sources list with a deb-src line, so the system's lists stay untouched.
    APTDIR="$WORK/apt"
    mkdir -p "$APTDIR/lists/partial"
    debian_source_line >"$APTDIR/sources.list"
    APT_OPTS=(-o Dir::Etc::sourcelist="$APTDIR/sources.list" -o Dir::Etc::sourceparts=-
      -o Dir::State::Lists="$APTDIR/lists" -o APT::Get::List-Cleanup=0)
    fetch_failed() {
      echo "setup_deps: could not fetch Debian's trilinos $TRILINOS_VERSION source package ($1) with" \
        "$(cat "$APTDIR/sources.list"); check the network and that this archive serves source packages" >&2
      exit 1
    }
    apt-get "${APT_OPTS[@]}" update -q || fetch_failed "apt-get update failed"
    (cd "$WORK" && apt-get "${APT_OPTS[@]}" source -q trilinos) || fetch_failed "apt-get source failed"
    SRC=$(ls -d "$WORK"/trilinos-"$TRILINOS_VERSION"* 2>/dev/null | head -n1 || true)
    [[ -n "$SRC" ]] || fetch_failed "the archive has another trilinos version"
  fi
  log "configuring Trilinos from $SRC"
  cmake -S "$SRC" -B "$WORK/build" -G Ninja -DCMAKE_INSTALL_PREFIX="$PREFIX" "${TRILINOS_OPTIONS[@]}" \
    >"$WORK/configure.log" 2>&1 || { tail -n 60 "$WORK/configure.log"; exit 1; }
  log "building Trilinos (about 46 minutes cold on 2 cores; log: $WORK/build.log)"
  # Ninja prints [done/total] per step; keep only every 50th line to show progress.
  set +e
  cmake --build "$WORK/build" -j "${IPG_JOBS:-2}" 2>&1 | tee "$WORK/build.log" |
    awk '/^\[[0-9]+\/[0-9]+\]/ { gsub(/[\[\]]/,"",$1); split($1,a,"/"); if (a[1] % 50 == 0 || a[1]==a[2]) { printf "[setup] trilinos %s/%s\n", a[1], a[2]; fflush() } }'
  status=${PIPESTATUS[0]}
  set -e
  if ((status != 0)); then
    grep -m 20 -B 5 -A 20 'error' "$WORK/build.log" | head -n 120
    exit "$status"
  fi
  cmake --install "$WORK/build" >"$WORK/install.log" 2>&1
  touch "$STAMP"
  rm -rf "$WORK/build"
  log "Trilinos installed at $PREFIX"
fi
echo "$PREFIX" >"$CACHE_ROOT/current-trilinos-prefix"

# --- Node tools: the third-party 3DGS tool for test/third_party_ply_check.mjs ------
IPG_CACHE_DIR="$CACHE_ROOT" bash "$(dirname "${BASH_SOURCE[0]}")/setup_node_tools.sh" >/dev/null

#!/usr/bin/env bash
# Installs the third-party 3DGS tool that test/third_party_ply_check.mjs opens our PLY
# files with: PlayCanvas' splat-transform, at the exact versions pinned in
# tools/node/package.json and package-lock.json, into a cache directory outside the
# checkout, ${IPG_CACHE_DIR:-/var/cache/ipg-sim}/node-tools-<version>. Node.js and npm
# come from Debian (apt-get) only when `node` is missing. The npm registry is npm's own
# configuration (the lock file records no registry host).
#
# Idempotent: a second run with the same package files does no work. Prints the tool's
# path on stdout (everything else goes to stderr) and records it in
# $CACHE_ROOT/node-tools-current for CMake and the check script.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
CACHE_ROOT="${IPG_CACHE_DIR:-/var/cache/ipg-sim}"
SRC="$ROOT/tools/node"
TOOL_NAME=splat-transform
PACKAGE=@playcanvas/splat-transform
NODE_MIN_MAJOR=18

log() { printf '[setup-node %s] %s\n' "$(date +%H:%M:%S)" "$*" >&2; }
die() {
  printf 'setup_node_tools: %s\n' "$*" >&2
  exit 1
}

[[ -f "$SRC/package.json" && -f "$SRC/package-lock.json" ]] || die "missing $SRC/package.json or package-lock.json"

# The pinned version: an exact x.y.z in package.json (a range would not be reproducible).
VERSION=$(sed -n 's|^ *"'"$PACKAGE"'": *"\([^"]*\)".*|\1|p' "$SRC/package.json" | head -n1)
[[ "$VERSION" =~ ^[0-9]+\.[0-9]+\.[0-9]+$ ]] ||
  die "$SRC/package.json must pin $PACKAGE to an exact version (found '${VERSION}')"

# --- Node.js and npm ------------------------------------------------------------
if ! command -v node >/dev/null 2>&1; then
  log "node is missing: installing Debian's nodejs and npm"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q >&2
  apt-get install -y -q --no-install-recommends nodejs npm >&2
fi
command -v npm >/dev/null 2>&1 || die "node is installed but npm is not (install npm, e.g. Debian's 'npm' package)"
NODE_MAJOR=$(node -p 'process.versions.node.split(".")[0]')
((NODE_MAJOR >= NODE_MIN_MAJOR)) || die "node $(node --version) is too old: $PACKAGE $VERSION needs node >= $NODE_MIN_MAJOR"

# --- The tool ---------------------------------------------------------------------
# The stamp holds the hash of the package files, so editing them reinstalls.
HASH=$(cat "$SRC/package.json" "$SRC/package-lock.json" | sha256sum | cut -c1-16)
DIR="$CACHE_ROOT/node-tools-$VERSION"
STAMP="$DIR/.ipg-complete"
TOOL="$DIR/node_modules/.bin/$TOOL_NAME"

if [[ -f "$STAMP" && "$(cat "$STAMP")" == "$HASH" && -x "$TOOL" ]]; then
  log "$PACKAGE $VERSION cached at $DIR"
else
  log "installing $PACKAGE $VERSION into $DIR (npm $(npm --version), node $(node --version))"
  mkdir -p "$CACHE_ROOT"
  WORK=$(mktemp -d "$CACHE_ROOT/node-tools-$VERSION.tmp.XXXXXX")
  trap 'rm -rf "$WORK"' EXIT
  chmod 755 "$WORK"
  cp "$SRC/package.json" "$SRC/package-lock.json" "$WORK/"
  # No install scripts: the only one in the tree (webgpu's) acts on macOS only.
  (cd "$WORK" && npm install --no-audit --no-fund --ignore-scripts --omit-lockfile-registry-resolved \
    --no-update-notifier >&2) || die "npm install failed (see above)"
  got=$(node "$WORK/node_modules/.bin/$TOOL_NAME" --version 2>&1 | head -n1) || true
  [[ "$got" == *"$VERSION"* ]] || die "the installed $TOOL_NAME reports '$got', expected version $VERSION"
  # Replace any previous (stale or partial) install in one step.
  rm -rf "$DIR"
  mv "$WORK" "$DIR"
  trap - EXIT
  echo "$HASH" >"$STAMP"
  log "$PACKAGE $VERSION installed at $DIR"
fi
echo "$TOOL" >"$CACHE_ROOT/node-tools-current"
echo "$TOOL"

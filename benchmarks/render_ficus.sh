#!/usr/bin/env bash
# The README's rendered ficus: PhysGaussian's ficus scene file, unchanged, on a generated
# 10k-Gaussian plant, 18 frames (0.72 s) under both integrators, rendered from camera 2
# of the model's cameras.json (a side view: the struck crown sways across the image)
# with videos, then a montage (ffmpeg): implicit frames 0, 6, 12, 18; explicit ones;
# |implicit frame - frame 0| x 4 (what moved).
#   benchmarks/render_ficus.sh [OUT_DIR]   (default /tmp/ipg_ficus_render)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${IPG_BUILD_DIR:-$ROOT/build}/drivers"
OUT="${1:-/tmp/ipg_ficus_render}"
export OMP_PROC_BIND="${OMP_PROC_BIND:-false}"
mkdir -p "$OUT"
"$BIN/ipg-make-model" --shape plant --count 10000 --sh-degree 3 --seed 3 --out "$OUT/plant10k" >/dev/null
view=(--render_img --compile_video --camera 2 --fov 26 --image-size 400 --frames 18 --output_h5 --quiet)
"$BIN/ipg-sim" --model "$OUT/plant10k" --config "$ROOT/scenes/ficus_physgaussian.json" --out "$OUT/implicit" \
  --integrator implicit --dt 2e-3 "${view[@]}"
"$BIN/ipg-sim" --model "$OUT/plant10k" --config "$ROOT/scenes/ficus_physgaussian.json" --out "$OUT/explicit" \
  --integrator explicit "${view[@]}"
inputs=()
frame() { printf '%s/images/frame_%06d.png' "$1" "$2"; }
for f in 0 6 12 18; do inputs+=(-i "$(frame "$OUT/implicit" $f)"); done
for f in 0 6 12 18; do inputs+=(-i "$(frame "$OUT/explicit" $f)"); done
for f in 0 6 12 18; do inputs+=(-i "$(frame "$OUT/implicit" $f)"); done
for _ in 0 6 12 18; do inputs+=(-i "$(frame "$OUT/implicit" 0)"); done
amplify="lutrgb=r='min(255,val*4)':g='min(255,val*4)':b='min(255,val*4)'"
ffmpeg -y -loglevel error "${inputs[@]}" -filter_complex \
  "[0][1][2][3]hstack=inputs=4[top];[4][5][6][7]hstack=inputs=4[mid];\
[8][12]blend=all_mode=difference[d0];[9][13]blend=all_mode=difference[d1];\
[10][14]blend=all_mode=difference[d2];[11][15]blend=all_mode=difference[d3];\
[d0][d1][d2][d3]hstack=inputs=4,$amplify[bottom];[top][mid][bottom]vstack=inputs=3,scale=iw/2:ih/2" \
  "$OUT/ficus_rendered.png"
echo "$OUT/ficus_rendered.png; videos: $OUT/implicit/video.mp4, $OUT/explicit/video.mp4"

#!/usr/bin/env bash
# Frame time of `nebula render --preset thesis` against VTK's vtkFixedPointVolumeRayCastMapper on
# the same exported emission volume, image size, camera and sample distance, in one run.
#
#   bench/vtk_compare.sh [SIZE] [FRAMES] [dense]        (defaults: 256, 5)
#
# With `dense`, the volume is the issue's dense peer instead of the baked emission: RGB = 2 x the
# H, O, S densities and A = H + O + S (the exported density, converted by bench/dense_volume.py),
# so that nearly every sample in the gas is evaluated.
#
# Makes its own Python virtual environment under bench/.venv (pip install vtk numpy) and builds
# nebula in release mode. Prints the median frame times of both CPU casters (rays, the thesis's
# bits, and slices, `--caster slices`) and of VTK, and VTK's time over each.
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-256}
frames=${2:-5}
width=1024
height=768
eye=1.3,0.75,2.2
fov=45

if [ ! -x bench/.venv/bin/python ]; then
  python3 -m venv bench/.venv
  bench/.venv/bin/pip install --quiet vtk numpy
fi
cargo build --release --quiet
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
target/release/nebula export emission --size "$size" --quiet -o "$work/emission.nrrd"
if [ "${3:-}" = dense ]; then
  target/release/nebula export density --size "$size" --quiet -o "$work/density.nrrd"
  bench/.venv/bin/python bench/dense_volume.py "$work/density.nrrd" "$work/emission.nrrd"
fi

frame_time() {
  target/release/nebula render --emission "$work/emission.nrrd" --preset thesis --caster "$1" \
    --width "$width" --height "$height" --eye "$eye" --fov "$fov" --repeat "$frames" --timings --quiet \
    -o "$work/nebula-$1.png" 2>&1 | awk '$1 == "render" { print $2 }'
}
ours=$(frame_time rays)
slices=$(frame_time slices)
vtk_line=$(bench/.venv/bin/python bench/vtk_render.py "$work/emission.nrrd" "$width" "$height" "$frames" "$eye" "$fov" 2>/dev/null | grep '^vtk ')
theirs=$(echo "$vtk_line" | awk '{ print $2 }')

echo "volume ${size}^3${3:+ ($3)}, image ${width}x${height}, step 2/200, $(nproc) cores, median of $frames frames"
echo "nebula (fast ray caster): ${ours} s/frame"
echo "nebula (slice caster): ${slices} s/frame"
echo "VTK fixed-point ray cast: ${theirs} s/frame ($(echo "$vtk_line" | awk '{ print $4 }'))"
awk -v a="$theirs" -v b="$ours" 'BEGIN { printf "ratio VTK / nebula rays: %.1fx\n", a / b }'
awk -v a="$theirs" -v b="$slices" 'BEGIN { printf "ratio VTK / nebula slices: %.1fx\n", a / b }'

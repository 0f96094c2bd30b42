#!/usr/bin/env bash
# Sets up (scripts/setup.sh), builds overmend in release mode and runs the main job on the
# bundled NACA0012 case: the gmsh near-body mesh (quad boundary layer) merged into the gmsh
# background disc, then checked; then the 3D sphere case the same way. Writes the merged
# meshes, their pictures and the debug files.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if command -v ccache >/dev/null && [ -z "${CXX:-}" ]; then export CXX="ccache g++"; fi
cargo build --release --quiet
bin=target/release/overmend
out=${OUT_DIR:-example-output}
mkdir -p "$out"
case=tests/fixtures/naca0012
"$bin" merge "$case/naca0012_background.msh" "$case/naca0012_nearbody.msh" \
  -o "$out/naca0012_merged.msh" --picture "$out/naca0012_merged.png" --debug-dir "$out/debug"
"$bin" check "$out/naca0012_merged.msh"
echo "wrote $out/naca0012_merged.msh, $out/naca0012_merged.png and $out/debug/*.vtu (ParaView)"
# The 3D case: a gmsh sphere with a prism boundary layer over a gmsh tetrahedral box.
s=tests/fixtures/sphere
"$bin" merge "$s/box_tet.msh" "$s/sphere_overset.msh" -o "$out/sphere_merged.msh" \
  --picture "$out/sphere_merged.png" --debug-dir "$out/debug3d"
"$bin" check "$out/sphere_merged.msh"
echo "wrote $out/sphere_merged.msh, $out/sphere_merged.png and $out/debug3d/*.vtu (ParaView)"

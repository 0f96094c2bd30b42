#!/usr/bin/env bash
# Sets up (scripts/setup.sh), builds overmend in release mode and runs it on the bundled
# NACA0012 case: checks the near-body and background meshes and converts one to VTK.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if command -v ccache >/dev/null && [ -z "${CXX:-}" ]; then export CXX="ccache g++"; fi
cargo build --release --quiet
bin=target/release/overmend
out=${OUT_DIR:-example-output}
mkdir -p "$out"
for m in tests/fixtures/naca0012/naca0012_nearbody.msh tests/fixtures/naca0012/naca0012_background.msh; do
  echo "== overmend check $m"
  "$bin" check "$m"
done
"$bin" convert tests/fixtures/naca0012/naca0012_nearbody.msh "$out/naca0012_nearbody.vtu"
echo "wrote $out/naca0012_nearbody.vtu (open it in ParaView)"

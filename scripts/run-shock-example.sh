#!/usr/bin/env bash
# The feature-driven patch of thesis §3.2 on the bundled case (tests/fixtures/shock/): a
# structured block over the upper-surface shock of a NACA0012 merged into the NACA0012
# background (wall + far field), the patch's distance taken from the shock outline, with the
# thesis's criterion and a graded transition. Builds overmend in release mode (run
# scripts/setup.sh first on a fresh machine); writes the merged mesh, its picture, the report
# and the debug files.
set -euo pipefail
cd "$(dirname "$0")/.."
if command -v ccache >/dev/null && [ -z "${CXX:-}" ]; then export CXX="ccache g++"; fi
cargo build --release --quiet
bin=target/release/overmend
out=${OUT_DIR:-example-output}
mkdir -p "$out"
case=tests/fixtures/shock
"$bin" merge "$case/shock_background.msh" "$case/shock_patch.msh" \
  --criterion '(d_bg - d_ov) - 2.5*d_bg*d_ov' \
  --feature shock_patch "$case/shock_outline.txt" \
  --smooth-transition \
  -o "$out/shock_merged.msh" --picture "$out/shock_merged.png" \
  --report "$out/shock_report.json" --debug-dir "$out/shock_debug"
"$bin" check "$out/shock_merged.msh"
echo "wrote $out/shock_merged.msh, $out/shock_merged.png, $out/shock_report.json and $out/shock_debug/*.vtu"

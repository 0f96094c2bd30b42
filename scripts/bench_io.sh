#!/bin/bash
# Read/write speed of every format against overmend reading gmsh's binary .msh of the same
# mesh (issue 13): gmsh meshes tests/fixtures/sphere/box_tet.geo at scale S (default 3.6,
# about 1e6 tetrahedra) as gmsh 2.2 binary into OUTDIR (default target/bench_io), then
# `cargo bench --bench formats` times each format's write and read in one run.
#   scripts/bench_io.sh [OUTDIR] [S]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-target/bench_io}
S=${2:-3.6}
mkdir -p "$OUT"
msh="$OUT/box_tet_s$S.bin.msh"
if [ ! -s "$msh" ]; then
    gmsh -3 -bin -format msh22 -setnumber scale "$S" tests/fixtures/sphere/box_tet.geo -o "$msh" > "$OUT/gmsh.log" 2>&1
fi
if command -v ccache >/dev/null && [ -z "${CXX:-}" ]; then export CXX="ccache g++"; fi
echo "date: $(date -u)"; echo "commit: $(git rev-parse --short HEAD)"; echo "uptime: $(uptime)"
lscpu | grep 'Model name'
case $msh in /*) ;; *) msh="$PWD/$msh" ;; esac
OVERMEND_BENCH_MESH="$msh" cargo bench --bench formats

#!/bin/sh
# The merge benchmarks of BENCHMARKS.md. Meshes the 30P30N components with gmsh at two finer
# sizes into target/bench-30p30n/ (not committed; reused when present), then runs
# `cargo bench --bench merge` on the fixtures and both finer cases, with gmsh meshing the
# single-domain 30P30N at the fixtures' size and the finest, timed in the same run.
#   scripts/bench.sh            # OVERMEND_BENCH_RUNS=3 by default
set -eu
cd "$(dirname "$0")/.."
OUT=target/bench-30p30n
python3 scripts/bench_geo.py "$OUT/geo"
# clscale 0.28 (N) and 0.14 (4N triangles, about 1e6 cells: the fine case).
for s in 0.28 0.14; do
    d="$OUT/s$s"
    mkdir -p "$d"
    for m in background main slat flap; do
        if [ ! -s "$d/30p30n_$m.msh" ] || [ "$OUT/geo/30p30n_$m.geo" -nt "$d/30p30n_$m.msh" ]; then
            echo "gmsh -clscale $s 30p30n_$m.geo" >&2
            gmsh -2 -clscale "$s" -format msh22 "$OUT/geo/30p30n_$m.geo" -o "$d/30p30n_$m.msh" \
                > "$d/$m.log" 2>&1 || { echo "gmsh failed, see $d/$m.log" >&2; exit 1; }
        fi
    done
done
echo "date: $(date -u)"; echo "uptime: $(uptime)"
lscpu | grep 'Model name'; nproc
OVERMEND_BENCH_CASES="base=tests/fixtures/30p30n/elements,N=$OUT/s0.28,fine=$OUT/s0.14" \
OVERMEND_BENCH_GMSH="base=1:$OUT/geo/30p30n_single.geo,fine=0.14:$OUT/geo/30p30n_single.geo" \
OVERMEND_BENCH_SCALING="N,fine" \
    cargo bench --bench merge
echo "uptime after: $(uptime)"

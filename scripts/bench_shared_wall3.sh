#!/bin/sh
# Shared walls in 3D (issue 11, case 3): shared-wall detection and zipper timings of the
# cylinder background and the hexahedral block on its wall, at the fixture size and finer.
#   scripts/bench_shared_wall3.sh [OUTDIR] [S ...]
# S divides the background's cell sizes and multiplies the block's cell counts (the block's
# cells grow as S^3, the shared wall's faces as S^2); default S = 1 2. Uses the dev binary
# (optimized + debuginfo) unless OVERMEND names another; each merge runs once per size.
set -e
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-/tmp/overmend-bench-shared3}
shift 2>/dev/null || true
sizes=${*:-1 2}
bin=${OVERMEND:-$here/target/debug/overmend}
fx=$here/tests/fixtures/shared_wall
mkdir -p "$out"
printf 'S\tbg_cells\tblock_cells\tshared_bg_faces\tshared_ov_faces\tzipper_triangles\tfind_s\tzipper_s\thole_cutting_s\tblanking_s\tgap_fill_s\ttotal_s\n'
for s in $sizes; do
    gmsh -3 -format msh22 -setnumber scale "$s" "$fx/cylinder_background.geo" -o "$out/bg_$s.msh" >/dev/null
    gmsh -3 -format msh22 -setnumber scale "$s" "$fx/cylinder_hex_block.geo" -o "$out/block_$s.msh" >/dev/null
    t0=$(date +%s.%N)
    "$bin" merge "$out/bg_$s.msh" "$out/block_$s.msh" -o "$out/out_$s.msh" --report "$out/report_$s.json" --quiet
    t1=$(date +%s.%N)
    python3 - "$out/report_$s.json" "$s" "$t0" "$t1" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); st = r["steps"][0]; w = st["shared_wall"]
t = {x["stage"]: x["seconds"] for x in r["times"]}
def stage(name):
    return sum(v for k, v in t.items() if k.endswith(name))
print("\t".join(str(x) for x in [sys.argv[2], r["components"][0]["cells"], r["components"][1]["cells"],
      w["background_faces"], w["overset_faces"], w["zipper_triangles"],
      "%.4f" % w["find_seconds"], "%.4f" % w["zipper_seconds"], "%.3f" % stage("hole cutting"),
      "%.3f" % stage("blanking"), "%.3f" % stage("gap fill"), "%.2f" % (float(sys.argv[4]) - float(sys.argv[3]))]))
PY
done

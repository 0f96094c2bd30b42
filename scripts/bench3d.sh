#!/bin/bash
# The 3D merge benchmark of BENCHMARKS.md (issue 10): the sphere case (gmsh sphere with a prism
# boundary layer over a gmsh tetrahedral box) at three sizes, about 1e5, 4e5 and 1.6e6 input
# cells, made by scripts/bench3d_meshes.sh into OUTDIR (not committed; reused when present),
# merged by the release binary RUNS times each (best run kept). Per size: merge time without
# I/O against read + write (both from the merge report; the components' prepares run side by
# side and are one wall-clock stage there, "prepare a + b", so the sum of the stages counts
# them once; each one's own time, overlapped, is listed apart), time per stage, peak resident memory
# (GNU time) per million input cells, and gmsh meshing the same domain as ONE mesh with the
# same prism layer (sphere_single.geo, timed in the same run).
#   scripts/bench3d.sh [OUTDIR]        (default target/bench3d; RUNS=2)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-target/bench3d}
RUNS=${RUNS:-2}
FACTORS="1.39 2.33 3.88"
if [ ! -s "$OUT/gmsh_times.tsv" ] || [ "$(wc -l < "$OUT/gmsh_times.tsv")" -lt 10 ]; then
    bash scripts/bench3d_meshes.sh "$OUT" $FACTORS
fi
if command -v ccache >/dev/null && [ -z "${CXX:-}" ]; then export CXX="ccache g++"; fi
cargo build --release --quiet
bin=target/release/overmend
echo "date: $(date -u)"; echo "commit: $(git rev-parse --short HEAD)"; echo "uptime: $(uptime)"
lscpu | grep 'Model name'; nproc
for s in $FACTORS; do
    for r in $(seq "$RUNS"); do
        /usr/bin/time -f '%e %M' -o "$OUT/time_s${s}_r$r" \
            "$bin" merge "$OUT/box_tet_s$s.msh" "$OUT/sphere_overset_s$s.msh" \
            -o "$OUT/merged_s$s.msh" --report "$OUT/report_s${s}_r$r.json" --quiet
    done
done
# The baseline in the same run: gmsh meshing the single domain (box + sphere + prism layer).
printf 'mesh\tfactor\twall_s\tcpu_s\tmax_rss_mb\ttetrahedra\tprisms\ttriangles\tcells_3d\tbytes\n' \
    > "$OUT/gmsh_single_now.tsv"
for s in $FACTORS; do
    /usr/bin/time -f '%e %U %M' -o "$OUT/.gtime" gmsh -3 -format msh22 -setnumber scale "$s" \
        tests/fixtures/sphere/sphere_single.geo -o "$OUT/single_now.msh" > /dev/null 2>&1
    read -r secs cpu kb < "$OUT/.gtime"
    printf 'sphere_single\t%s\t%s\t%s\t%d\t0\t0\t0\t%d\t0\n' "$s" "$secs" "$cpu" $((kb / 1024)) \
        "$(awk '/^\$Elements/{e=1; getline; next} /^\$EndElements/{e=0} e && ($2==4 || $2==6) {n++} END {print n}' "$OUT/single_now.msh")" \
        >> "$OUT/gmsh_single_now.tsv"
done
rm -f "$OUT/single_now.msh" "$OUT/.gtime"
python3 - "$OUT" "$RUNS" $FACTORS <<'EOF'
import json, sys
out, runs, factors = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
gmsh = {}
for line in open(f"{out}/gmsh_single_now.tsv").read().splitlines()[1:]:
    f = line.split("\t")
    gmsh[(f[0], f[1])] = (float(f[2]), float(f[3]), int(f[8]))
rows = []
for s in factors:
    best = None
    for r in range(1, runs + 1):
        rep = json.load(open(f"{out}/report_s{s}_r{r}.json"))
        wall, kb = open(f"{out}/time_s{s}_r{r}").read().split()
        # Component names are file stems: drop the size suffix so stages line up.
        t = {x["stage"].replace(f"_s{s}", ""): x["seconds"] for x in rep["times"]}
        io = t["read"] + t["write"]
        # The merge proper: without I/O and without the report's validation of the output.
        merge = sum(v for k, v in t.items() if k not in ("read", "write")
                    and not k.startswith("report"))
        # Each prepare's own seconds (overlapping the others': not in the sum above).
        for c in rep["components"]:
            name = c["name"].replace(f"_s{s}", "")
            t[f"(prepare {name} alone, overlapped)"] = c["prepare"]["seconds"]
        if best is None or merge < best[1]:
            best = (rep, merge, io, float(wall), int(kb), t)
    rep, merge, io, wall, kb, t = best
    cells_in = sum(c["cells"] for c in rep["components"])
    single = gmsh[("sphere_single", s)]
    rows.append((s, cells_in, rep["output"]["cells"], merge, io, wall, kb, single, t))
print()
print("| factor | cells in | cells out | merge (s) | read + write (s) | merge / (read + write) | "
      "whole run (s) | peak RSS (MiB) | MiB per 1e6 cells in | gmsh single domain (s, cells) | "
      "merge / gmsh |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for s, n, nout, merge, io, wall, kb, single, t in rows:
    print(f"| {s} | {n} | {nout} | {merge:.2f} | {io:.2f} | {merge / io:.2f} | {wall:.2f} | "
          f"{kb / 1024:.0f} | {kb / 1024 / (n / 1e6):.0f} | {single[0]:.1f} ({single[2]}) | "
          f"{merge / single[0]:.3f} |")
(_, n0, _, m0, *_), (_, n2, _, m2, *_) = rows[0], rows[-1]
print(f"\nT(largest)/T(smallest) = {m2 / m0:.2f} for {n2 / n0:.2f}x the cells; "
      f"per 4x cells: {(m2 / m0) ** (__import__('math').log(4) / __import__('math').log(n2 / n0)):.2f}")
print("\ntime per stage (s), best run:")
stages = [k for k in rows[0][8]]
print("| stage | " + " | ".join(r[0] for r in rows) + " |")
print("|---|" + "---|" * len(rows))
for k in stages:
    print(f"| {k} | " + " | ".join(f"{r[8].get(k, float('nan')):.2f}" for r in rows) + " |")
EOF
echo "uptime after: $(uptime)"

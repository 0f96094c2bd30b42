#!/bin/bash
# Benchmark inputs of the 3D sphere case (issue 10), NOT committed: the sphere near-body mesh
# (tests/fixtures/sphere/sphere_overset.geo) and the tetrahedral background box_tet.geo at
# larger sizes, every cell size divided by a factor S (the prism layer's heights and count
# stay: only its surface gets finer), plus the baseline sphere_single.geo (the same sphere,
# prism layer and box meshed as ONE domain by gmsh) at the same factors.
#   scripts/bench3d_meshes.sh OUTDIR [S ...]     (default factors 1.39 2.33 3.88: about
#                                                 1e5, 4e5, 1.6e6 input cells, overset + box)
# Writes OUTDIR/{sphere_overset,box_tet,sphere_single}_sS.msh (gmsh 2.2) and prints, per mesh,
# the factor, the gmsh wall and user CPU time (single thread), peak memory, the cells by type and the file size; the
# same as a TSV in OUTDIR/gmsh_times.tsv. gmsh 4.8.4 (Debian 12), `General.NumThreads = 1`.
set -euo pipefail
[ $# -ge 1 ] || { sed -n 2,13p "$0"; exit 2; }
OUT=$1; shift
FACTORS=${*:-1.39 2.33 3.88}
GEO="$(cd "$(dirname "$0")/../tests/fixtures/sphere" && pwd)"
mkdir -p "$OUT"
TSV="$OUT/gmsh_times.tsv"
printf 'mesh\tfactor\twall_s\tcpu_s\tmax_rss_mb\ttetrahedra\tprisms\ttriangles\tcells_3d\tbytes\n' > "$TSV"
for s in $FACTORS; do
    for m in sphere_overset box_tet sphere_single; do
        msh="$OUT/${m}_s$s.msh"
        /usr/bin/time -f '%e %U %M' -o "$OUT/.time" \
            gmsh -3 -format msh22 -setnumber scale "$s" "$GEO/$m.geo" -o "$msh" > "$OUT/${m}_s$s.log" 2>&1
        if grep -q '^Error' "$OUT/${m}_s$s.log"; then
            echo "gmsh failed on $m at factor $s: see $OUT/${m}_s$s.log" >&2; exit 1
        fi
        read -r secs cpu kb < "$OUT/.time"
        # Element types in the $Elements block of gmsh 2.2: 2 triangle, 4 tetrahedron, 6 prism.
        read -r tet pri tri < <(awk '/^\$Elements/{e=1; getline; next} /^\$EndElements/{e=0}
            e {c[$2]++} END {printf "%d %d %d\n", c[4], c[6], c[2]}' "$msh")
        bytes=$(stat -c %s "$msh")
        printf '%s\t%s\t%s\t%s\t%d\t%d\t%d\t%d\t%d\t%d\n' "$m" "$s" "$secs" "$cpu" $((kb / 1024)) "$tet" "$pri" "$tri" \
            $((tet + pri)) "$bytes" >> "$TSV"
        printf '%-15s S=%-5s wall %7ss cpu %7ss %5d MB  %8d tets %8d prisms %7d tris  (%d cells, %.1f MB)\n' \
            "$m" "$s" "$secs" "$cpu" $((kb / 1024)) "$tet" "$pri" "$tri" $((tet + pri)) "$(echo "$bytes / 1048576" | bc -l)"
    done
done
rm -f "$OUT/.time"

#!/usr/bin/env bash
# Flow-solver validation of merged meshes (issue 12): per case and refinement level, build the
# components and a single-domain gmsh mesh by one recipe, merge the components with overmend,
# and run simpleFoam (Spalart-Allmaras, the same settings and iteration budget on every mesh of
# a case) on (a) the single-domain mesh, (b) Chimera (overSimpleFoam on the components as they
# are) and (c) the merge; then write VALIDATION.md, validation.json and plots.
#
#   scripts/validate-solver.sh [OUT_DIR]          (default: target/validate-solver)
#
# Environment:
#   CASES="naca0012"        cases to run (naca0012 at three levels; 30p30n at level 0 only,
#                           merged only: the bundled fixtures and case file)
#   FIRST_HEIGHT_SCALE=1    30p30n: scales every element's first boundary-layer height,
#   LAYERS_DELTA=0          and adds to its layer count (validate_solver.py p30n_geo)
#   LEVELS="0 1 2"          refinement levels (0 = coarsest = the bundled fixtures; each level
#                           divides every recipe length by sqrt(2))
#   KINDS="single chimera merged"
#   ITER=3000               iteration budget (simpleFoam also stops on residualControl 1e-5)
#   SETTINGS=tutorial       solver settings: the airFoil2D tutorial's SIMPLE, or simplec
#                           (overSimpleFoam diverges with simplec: see validate_solver.py)
#   OVERMEND=...            the binary (default: target/release/overmend)
#   NICE=19                 niceness of every mesher and solver process
# The report says "partial" unless LEVELS has three levels and ITER >= 3000.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
OUT=$(realpath -m "${1:-target/validate-solver}")
CASES=${CASES:-naca0012}
LEVELS=${LEVELS:-0 1 2}
KINDS=${KINDS:-single chimera merged}
ITER=${ITER:-3000}
export SETTINGS=${SETTINGS:-tutorial}
OVERMEND=${OVERMEND:-$ROOT/target/release/overmend}
NICE=${NICE:-19}
# The system python (Debian's python3-matplotlib draws the plots), not one a version
# manager put first on PATH.
PYTHON=${PYTHON:-$( [ -x /usr/bin/python3 ] && echo /usr/bin/python3 || echo python3 )}
PY="$PYTHON $ROOT/scripts/validate_solver.py"
if ! $PYTHON -c 'import matplotlib' 2>/dev/null && command -v apt-get >/dev/null; then
    echo "validate-solver: installing python3-matplotlib for the plots" >&2
    SUDO=$([ "$(id -u)" = 0 ] || echo sudo)
    $SUDO apt-get install -y -qq python3-matplotlib >/dev/null \
        || echo "validate-solver: python3-matplotlib not installed; no plots" >&2
fi
export WM_PROJECT_DIR=${WM_PROJECT_DIR:-/usr/share/openfoam}
export FOAM_ETC=${FOAM_ETC:-$WM_PROJECT_DIR/etc}

for tool in gmsh simpleFoam checkMesh; do
    command -v "$tool" >/dev/null || { echo "validate-solver: $tool not found" >&2; exit 2; }
done
[ -x "$OVERMEND" ] || { echo "validate-solver: no overmend at $OVERMEND (cargo build --release)" >&2; exit 2; }

run() { nice -n "$NICE" "$@"; }

# Runs the solver in a case dir and records run.json (the report reads logs from there).
solve() {
    local dir=$1 case=$2 kind=$3 level=$4 app=$5
    run checkMesh -case "$dir" >"$dir/log.checkMesh" 2>&1 || true
    local t0 t1
    t0=$(date +%s.%N)
    run "$app" -case "$dir" >"$dir/log.simpleFoam" 2>&1 || echo "  $app exited with $?" >&2
    t1=$(date +%s.%N)
    printf '{"case": "%s", "kind": "%s", "level": %d, "iter": %d, "solver": "%s", "wall_time_s": %.2f}\n' \
        "$case" "$kind" "$level" "$ITER" "$app" "$(echo "$t1 - $t0" | bc)" >"$dir/run.json"
    echo "  $kind L$level: $(grep -E '^\s+cells:' "$dir/log.checkMesh" | awk '{print $2}') cells," \
        "$(grep -cE '^Time = ' "$dir/log.simpleFoam") iterations," \
        "$(printf '%.0f' "$(echo "$t1 - $t0" | bc)") s" >&2
}

mkdir -p "$OUT/runs"
START_LOAD=$(cut -d' ' -f1-3 /proc/loadavg)
for case in $CASES; do
    for level in $LEVELS; do
        base="$OUT/runs/$case/L$level"
        rm -rf "$base"
        mkdir -p "$base/geo"
        echo "$case level $level" >&2
        $PY geo "$case" "$level" "$base/geo" >&2
        for g in "$base"/geo/*.geo; do
            run gmsh -2 -format msh22 "$g" -o "${g%.geo}.msh" >"${g%.geo}.log" 2>&1
        done
        for kind in $KINDS; do
            dir="$base/$kind"
            # 30p30n: four components by the bundled case file, no single-domain recipe, and
            # no Chimera set-up for more than two zones.
            if [ -f "$base/geo/case.toml" ] && [ "$kind" != merged ]; then
                echo "  $case: no $kind recipe, skipped" >&2
                continue
            fi
            case $kind in
            single)
                run "$OVERMEND" convert "$base/geo/single.msh" "$dir/" >&2
                $PY foamcase "$dir" "$ITER"
                solve "$dir" "$case" "$kind" "$level" simpleFoam
                ;;
            merged)
                if [ -f "$base/geo/case.toml" ]; then
                    run "$OVERMEND" merge --case "$base/geo/case.toml" -o "$dir/" >"$base/merge.log" 2>&1
                else
                    run "$OVERMEND" merge "$base/geo/background.msh" "$base/geo/nearbody.msh" -o "$dir/" \
                        >"$base/merge.log" 2>&1
                fi
                $PY foamcase "$dir" "$ITER"
                solve "$dir" "$case" "$kind" "$level" simpleFoam
                ;;
            chimera)
                command -v overSimpleFoam >/dev/null || { echo "  no overSimpleFoam: chimera skipped" >&2; continue; }
                # The components as they are, one slab each at a common span, merged into one
                # polyMesh (two disconnected regions) and told apart by zoneID.
                run "$OVERMEND" convert "$base/geo/background.msh" "$base/bg/" >/dev/null
                run "$OVERMEND" convert "$base/geo/nearbody.msh" "$dir/" >/dev/null
                $PY setspan "$base/bg" 0.1
                $PY setspan "$dir" 0.1 overset
                (cd "$dir" && run mergeMeshes -overwrite . "$base/bg" >log.mergeMeshes 2>&1)
                $PY foamcase "$dir" "$ITER" chimera
                run topoSet -case "$dir" >"$dir/log.topoSet" 2>&1
                run setFields -case "$dir" >"$dir/log.setFields" 2>&1
                solve "$dir" "$case" "$kind" "$level" overSimpleFoam
                ;;
            *) echo "validate-solver: unknown kind $kind" >&2; exit 2 ;;
            esac
        done
    done
done

nlev=$(wc -w <<<"$LEVELS")
partial=true
# Partial until every bundled 2D case runs (30p30n has level 0 only).
[ "$nlev" -ge 3 ] && [ "$ITER" -ge 3000 ] && [[ " $CASES " == *" 30p30n "* ]] && [[ " $CASES " == *" naca0012 "* ]] && partial=false
foam=$(grep -ho 'OPENFOAM=[0-9]*' "$OUT"/runs/*/*/*/log.simpleFoam 2>/dev/null | sort -u | xargs) || foam=OpenFOAM
cat >"$OUT/run-info.json" <<EOF
{"date": "$(date -u '+%Y-%m-%d %H:%M UTC')", "machine": "$(uname -srm), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)",
 "load": "$START_LOAD", "partial": $partial, "settings": "$SETTINGS",
 "command": "CASES='$CASES' LEVELS='$LEVELS' KINDS='$KINDS' ITER=$ITER SETTINGS=$SETTINGS scripts/validate-solver.sh",
 "solver": "simpleFoam / overSimpleFoam, $foam"}
EOF
$PY report "$OUT/runs" "$OUT"
echo "validate-solver: wrote $OUT/VALIDATION.md and $OUT/validation.json" >&2

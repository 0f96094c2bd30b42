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
#   CASES="naca0012 30p30n sphere"
#                           cases to run (30p30n: the bundled case file's four components,
#                           scripts/validate_30p30n.py; sphere: the 3D fixtures, laminar;
#                           Chimera (overSimpleFoam on the components as they are) in 2D)
#   LEVELS="0 1 2"          refinement levels (0 = coarsest = the bundled fixtures' recipe;
#                           each level divides every recipe length by sqrt(2))
#   KINDS="single chimera merged"
#   ITER=                   iteration budget of every case (simpleFoam also stops on
#                           residualControl 1e-5); empty: each case's own (FLOW in
#                           validate_solver.py: 30p30n 6000, the others 3000)
#   SETTINGS=               solver settings of every case: tutorial (the airFoil2D tutorial's
#                           SIMPLE) or simplec; empty: each case's own (naca0012 tutorial,
#                           30p30n simplec; overSimpleFoam diverges with simplec)
#   PROBE_ITER=300          a case whose own settings are not the tutorial's also runs its
#                           single and merged meshes of the first level with the tutorial's
#                           SIMPLE for this many iterations (kinds single-tutorial,
#                           merged-tutorial: evidence of where those settings fail); 0: none
#   OVERMEND=...            the binary (default: target/release/overmend)
#   NICE=19                 niceness of every mesher and solver process
#   SKIP_DONE=0             1: keep in OUT the meshes of a level made before and every run
#                           that finished (only what is missing runs)
#   JOBS=1                  solver runs side by side (each simpleFoam is serial; the next
#                           level's meshes are made while the runs of the last go on)
# The report says "partial" unless every case has three converged levels of 3000 iterations.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
OUT=$(realpath -m "${1:-target/validate-solver}")
CASES=${CASES:-naca0012 30p30n sphere}
LEVELS=${LEVELS:-0 1 2}
KINDS=${KINDS:-single chimera merged}
ITER=${ITER:-}
export SETTINGS=${SETTINGS:-}
PROBE_ITER=${PROBE_ITER:-300}
export OVERMEND=${OVERMEND:-$ROOT/target/release/overmend}
NICE=${NICE:-19}
JOBS=${JOBS:-1}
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
    local dir=$1 case=$2 kind=$3 level=$4 app=$5 iter=${6:-$CASE_ITER} settings=${7:-$($PY settings "$2")}
    run checkMesh -case "$dir" >"$dir/log.checkMesh" 2>&1 || true
    local t0 t1
    t0=$(date +%s.%N)
    run "$app" -case "$dir" >"$dir/log.simpleFoam" 2>&1 || echo "  $app exited with $?" >&2
    t1=$(date +%s.%N)
    printf '{"case": "%s", "kind": "%s", "level": %d, "iter": %d, "solver": "%s", "settings": "%s", "wall_time_s": %.2f}\n' \
        "$case" "$kind" "$level" "$iter" "$app" "$settings" "$(echo "$t1 - $t0" | bc)" >"$dir/run.json"
    echo "  $kind L$level: $(grep -E '^\s+cells:' "$dir/log.checkMesh" | awk '{print $2}') cells," \
        "$(grep -cE '^Time = ' "$dir/log.simpleFoam") iterations," \
        "$(printf '%.0f' "$(echo "$t1 - $t0" | bc)") s" >&2
}

# One kind of mesh of one case level: its mesh, OpenFOAM case and solver run.
run_kind() {
    local base=$1 case=$2 level=$3 kind=$4 dir iter settings
    dir="$base/$kind"
    rm -rf "$dir"
    # Chimera is set up in 2D (NACA0012's two zones, 30P30N's four), not in 3D.
    if [ "$kind" = chimera ] && [ "$case" = sphere ]; then
        echo "  $case: no Chimera set-up in 3D, skipped" >&2
        return 0
    fi
    iter=$CASE_ITER settings=
    if [[ $kind == *-tutorial ]]; then iter=$PROBE_ITER settings=tutorial; fi
    case ${kind%-tutorial} in
    single)
        run "$OVERMEND" convert "$base/geo/single.msh" "$dir/" >&2
        SETTINGS=${settings:-$SETTINGS} $PY foamcase "$dir" "$iter" "$case"
        solve "$dir" "$case" "$kind" "$level" simpleFoam "$iter" "$settings"
        ;;
    merged)
        if [ -f "$base/geo/case.toml" ]; then
            run "$OVERMEND" merge --case "$base/geo/case.toml" -o "$dir/" >"$base/$kind.merge.log" 2>&1
        else
            run "$OVERMEND" merge "$base/geo/background.msh" "$base/geo/nearbody.msh" -o "$dir/" \
                >"$base/$kind.merge.log" 2>&1
        fi
        SETTINGS=${settings:-$SETTINGS} $PY foamcase "$dir" "$iter" "$case"
        solve "$dir" "$case" "$kind" "$level" simpleFoam "$iter" "$settings"
        ;;
    chimera)
        command -v overSimpleFoam >/dev/null || { echo "  no overSimpleFoam: chimera skipped" >&2; return 0; }
        # The components as they are, one slab each at a common span, merged into one
        # polyMesh (disconnected regions) and told apart by zoneID.
        mkdir -p "$dir"
        $PY chimera "$case" "$base/geo" "$dir"
        $PY foamcase "$dir" "$CASE_ITER" "$case" chimera
        solve "$dir" "$case" "$kind" "$level" overSimpleFoam
        ;;
    *) echo "validate-solver: unknown kind $kind" >&2; exit 2 ;;
    esac
}

mkdir -p "$OUT/runs"
START_LOAD=$(cut -d' ' -f1-3 /proc/loadavg)
for case in $CASES; do
    CASE_ITER=${ITER:-$($PY iters "$case")}
    for level in $LEVELS; do
        base="$OUT/runs/$case/L$level"
        # SKIP_DONE keeps a level's meshes (geo/ complete, or runs made from them) and
        # each kind that has run; the level is made anew otherwise.
        if [ "${SKIP_DONE:-0}" = 1 ] && { [ -f "$base/geo/.done" ] \
            || compgen -G "$base/*/run.json" >/dev/null; }; then
            echo "$case level $level: meshes made before (SKIP_DONE=1), kept" >&2
        else
            rm -rf "$base"
            mkdir -p "$base/geo"
            echo "$case level $level" >&2
            # 30p30n's recipe meshes its own .geo (gmsh 4.8.4 needs retries on its boundary
            # layers) and writes single.msh; the shell meshes whatever is left.
            run $PY geo "$case" "$level" "$base/geo" >&2
            for g in "$base"/geo/*.geo; do
                [ -f "$g" ] || continue   # no .geo left (the sphere's recipe meshed them all)
                [ -f "${g%.geo}.msh" ] || run gmsh -2 -format msh22 "$g" -o "${g%.geo}.msh" >"${g%.geo}.log" 2>&1
            done
            touch "$base/geo/.done"
        fi
        probe=
        if [ "$PROBE_ITER" -gt 0 ] && [ "$level" = "$(echo $LEVELS | cut -d' ' -f1)" ] \
            && [ "$($PY settings "$case")" != tutorial ]; then
            probe="single-tutorial merged-tutorial"
        fi
        for kind in $KINDS $probe; do
            if [ "${SKIP_DONE:-0}" = 1 ] && [ -f "$base/$kind/run.json" ]; then
                echo "  $case L$level $kind: run before (SKIP_DONE=1), kept" >&2
                continue
            fi
            if [ "$JOBS" -gt 1 ]; then
                while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n || true; done
                run_kind "$base" "$case" "$level" "$kind" &
            else
                run_kind "$base" "$case" "$level" "$kind"
            fi
        done
    done
done
wait

nlev=$(wc -w <<<"$LEVELS")
partial=true
# Partial until every bundled 2D case runs.
[ "$nlev" -ge 3 ] && [ "${ITER:-3000}" -ge 3000 ] && [[ " $CASES " == *" 30p30n "* ]] && [[ " $CASES " == *" naca0012 "* ]] && partial=false
foam=$(grep -ho 'OPENFOAM=[0-9]*' "$OUT"/runs/*/*/*/log.simpleFoam 2>/dev/null | sort -u | xargs) || foam=OpenFOAM
cat >"$OUT/run-info.json" <<EOF
{"date": "$(date -u '+%Y-%m-%d %H:%M UTC')", "machine": "$(uname -srm), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)",
 "load": "$START_LOAD", "partial": $partial, "settings": "$SETTINGS",
 "command": "CASES='$CASES' LEVELS='$LEVELS' KINDS='$KINDS' ITER=$ITER SETTINGS='$SETTINGS' PROBE_ITER=$PROBE_ITER SKIP_DONE=${SKIP_DONE:-0} scripts/validate-solver.sh",
 "solver": "simpleFoam / overSimpleFoam, $foam"}
EOF
$PY report "$OUT/runs" "$OUT"
echo "validate-solver: wrote $OUT/VALIDATION.md and $OUT/validation.json" >&2

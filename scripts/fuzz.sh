#!/usr/bin/env bash
# Runs every cargo-fuzz target (fuzz/fuzz_targets) for FUZZ_SECONDS each (default 100: the
# eight targets take ~14 min of one core), starting from the seed corpora in fuzz/seeds.
# Works on the stable toolchain: RUSTC_BOOTSTRAP=1 lets cargo-fuzz pass its -Z flags, and
# `--sanitizer none` avoids needing a sanitizer-instrumented std (Rust code is memory-safe;
# what we look for is panics, hangs and unbounded allocation). Needs `cargo install cargo-fuzz`.
#
#   bash scripts/fuzz.sh                 # all targets
#   FUZZ_SECONDS=30 bash scripts/fuzz.sh su2 vtk_xml
#
# Crashes land in fuzz/artifacts/<target>/; each one found becomes a regression test in
# tests/fuzz_regressions.rs (input under tests/fixtures/fuzz/<what broke>/). A summary line
# per target (executions, result) goes to stdout and to fuzz/last-run.txt.
set -uo pipefail
cd "$(dirname "$0")/../fuzz"
export RUSTC_BOOTSTRAP=1 CARGO_TERM_COLOR=never
secs=${FUZZ_SECONDS:-100}
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(gmsh_v22_ascii gmsh_v22_bin gmsh_v41_ascii gmsh_v41_bin vtk_legacy vtk_xml su2 merge)
fi
cargo fuzz build -O --sanitizer none || exit 2
bin=target/x86_64-unknown-linux-gnu/release
: > last-run.txt
status=0
for t in "${targets[@]}"; do
    mkdir -p "corpus/$t" "artifacts/$t"
    log="corpus/$t.log"
    # -timeout: one input over 10 s is a hang; -rss_limit_mb: a run over 2 GiB is unbounded
    # allocation (inputs are a few KiB). New inputs go to corpus/<t>, seeds stay untouched.
    # The binary itself (what `cargo fuzz run -O --sanitizer none` runs), built once above.
    "$bin/$t" -artifact_prefix="artifacts/$t/" "corpus/$t" "seeds/$t" \
        -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
        >"$log" 2>&1
    rc=$?
    runs=$(grep -Eo 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -Eo '[0-9]+$' | tail -1)
    if [ $rc -eq 0 ]; then result=ok; else result="FAILED (exit $rc, see fuzz/$log and fuzz/artifacts/$t)"; status=1; fi
    line="$t: ${runs:-?} executions in ${secs} s: $result"
    echo "$line" | tee -a last-run.txt
done
exit $status

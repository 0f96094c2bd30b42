#!/usr/bin/env bash
# Sets up (scripts/setup.sh) and runs the whole test suite: default build (CGAL, TetGen, CGNS),
# then the pure-Rust comparison build, then clippy and rustfmt checks, then the Debian package
# (scripts/deb-smoke.sh: build, install, run, remove; OVERMEND_SKIP_DEB=1 skips it).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if command -v ccache >/dev/null && [ -z "${CXX:-}" ]; then export CXX="ccache g++"; fi
export CARGO_TERM_COLOR=never
cargo test --all-targets
cargo test --no-default-features --features native --all-targets
cargo clippy --all-targets -- -D warnings
cargo clippy --no-default-features --features native --all-targets -- -D warnings
cargo fmt --all -- --check
if [ "${OVERMEND_SKIP_DEB:-}" = 1 ]; then
  echo "test.sh: Debian package check skipped (OVERMEND_SKIP_DEB=1)"
else
  bash scripts/deb-smoke.sh
fi

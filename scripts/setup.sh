#!/usr/bin/env bash
# Installs what overmend's build and tests need on Debian 12: CGAL 5.5 and TetGen 1.5 (C++
# kernels), GMP/MPFR, CGNS 3.4 and libclang (bindgen makes the CGNS binding), ccache for fast C++ rebuilds, gmsh, meshio and the CGNS project's converters
# (cgns-convert: aflr3_to_cgns, cgnscheck, ...; the independent readers the format tests compare
# against). Idempotent: skips what is already there.
set -euo pipefail
pkgs=(g++ libcgal-dev libtet1.5-dev libgmp-dev libmpfr-dev ccache gmsh python3 python3-pip openfoam
      libcgns-dev libclang-dev cgns-convert)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
fi
if ! python3 -c "import meshio" 2>/dev/null; then
  python3 -m pip install --quiet "meshio==5.3.5" numpy \
    || python3 -m pip install --quiet --break-system-packages "meshio==5.3.5" numpy
fi

#!/bin/sh
# Regenerates the seed corpora (fuzz/seeds/<target>/) from tests/fixtures: small files only,
# so one execution takes milliseconds. Needs gmsh, python3 with meshio, and a built overmend.
set -eu
cd "$(dirname "$0")/.."
om=${OVERMEND:-target/debug/overmend}
s=fuzz/seeds
g=tests/fixtures/gmsh
rm -rf "$s" && mkdir -p "$s"/gmsh_v22_ascii "$s"/gmsh_v22_bin "$s"/gmsh_v41_ascii "$s"/gmsh_v41_bin \
    "$s"/vtk_legacy "$s"/vtk_xml "$s"/su2 "$s"/merge "$s"/stl "$s"/ugrid_ascii "$s"/ugrid_b8
cp $g/plain_v22.msh $g/groups_v22.msh "$s"/gmsh_v22_ascii/
cp $g/plain_v41.msh $g/groups_v41.msh "$s"/gmsh_v41_ascii/
for v in 22 41; do
    gmsh -2 -format msh$v -bin $g/plain.geo -o "$s"/gmsh_v${v}_bin/plain.msh >/dev/null
    gmsh -2 -format msh$v -bin $g/groups.geo -o "$s"/gmsh_v${v}_bin/groups.msh >/dev/null
    # 3D: every solid kind, coarsened.
    gmsh -3 -clscale 3 -format msh$v $g/box.geo -o "$s"/gmsh_v${v}_ascii/box.msh >/dev/null
    gmsh -3 -clscale 3 -format msh$v -bin $g/box.geo -o "$s"/gmsh_v${v}_bin/box.msh >/dev/null
done
for m in groups_v41 plain_v41; do
    "$om" convert $g/$m.msh "$s"/vtk_legacy/$m.vtk 2>/dev/null
    "$om" convert $g/$m.msh "$s"/vtk_xml/$m.vtu 2>/dev/null
    "$om" convert $g/$m.msh "$s"/su2/$m.su2 2>/dev/null
done
"$om" convert "$s"/gmsh_v41_ascii/box.msh "$s"/su2/box.su2 2>/dev/null
"$om" convert "$s"/gmsh_v41_ascii/box.msh "$s"/vtk_legacy/box.vtk 2>/dev/null
cp tests/fixtures/vtk/prisms_meshio.vtu "$s"/vtk_xml/
# AFLR3 grids (every solid kind) and STL feature sheets (gmsh's ASCII one, a binary pair).
"$om" convert "$s"/gmsh_v41_ascii/box.msh "$s"/ugrid_ascii/box.ugrid 2>/dev/null
"$om" convert "$s"/gmsh_v41_ascii/box.msh "$s"/ugrid_b8/box.b8.ugrid 2>/dev/null
rm -f "$s"/ugrid_ascii/box.mapbc "$s"/ugrid_b8/box.mapbc   # the targets read the grid bytes only
cp tests/fixtures/sphere/wake/wake_sheet.stl "$s"/stl/
python3 - "$s"/stl/two_binary.stl <<'PY'
import struct, sys
tris = [((0, 0, 0), (1, 0, 0), (0, 1, 0.5)), ((1, 0, 0), (1, 1, 0), (0, 1, 0.5))]
b = b"solid binary".ljust(80, b" ") + struct.pack("<I", len(tris))
for t in tris:
    b += struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *v) for v in t) + b"\0\0"
open(sys.argv[1], "wb").write(b)
PY
# meshio's variants: legacy ASCII and 5.1, XML ASCII, zlib, raw appended.
python3 - "$s" "$g/groups_v41.msh" <<'PY'
import sys, meshio
s, src = sys.argv[1], sys.argv[2]
m = meshio.read(src)
m.cell_data = {}
m.cell_sets = {}
m.point_data = {}
m.field_data = {}
meshio.vtk.write(f"{s}/vtk_legacy/groups_ascii42.vtk", m, binary=False, fmt_version="4.2")
meshio.vtk.write(f"{s}/vtk_legacy/groups_ascii51.vtk", m, binary=False, fmt_version="5.1")
meshio.vtk.write(f"{s}/vtk_legacy/groups_bin51.vtk", m, binary=True, fmt_version="5.1")
meshio.vtu.write(f"{s}/vtk_xml/groups_ascii.vtu", m, binary=False)
meshio.vtu.write(f"{s}/vtk_xml/groups_zlib.vtu", m, binary=True, compression="zlib")
meshio.vtu.write(f"{s}/vtk_xml/groups_raw.vtu", m, binary=True, compression=None)
PY
# The merge target's input is a list of edits (see fuzz_targets/merge.rs): seeds move a
# wall point, delete a cell, shift the overset, scale the background.
printf '\002\010\000\100' > "$s"/merge/move_point
printf '\005\003\000\000' > "$s"/merge/delete_cell
printf '\007\000\000\040' > "$s"/merge/shift_overset
printf '\010\000\000\020' > "$s"/merge/scale_background
printf '' > "$s"/merge/none

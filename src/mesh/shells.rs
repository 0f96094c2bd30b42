//! Closed boundary shells of a 3D mesh (thesis §2.2: the 3D counterpart of the boundary loops
//! of `validate`): the cell faces that no other cell shares, grouped into edge-connected
//! surfaces. The outermost shell is the component's far field (background) or fringe
//! (overset); the others are walls.
//!
//! Faces are matched on their sorted vertex tuples, bucketed by their smallest vertex (a
//! counting sort, then tiny sorts per vertex), so the cost is linear in the face count; the
//! faces keep the orientation of their cell (outward from the mesh's cells for positively
//! oriented cells, [`CellKind::faces`]). Each shell must be a closed, edge-manifold surface:
//! every edge in exactly two of its faces, traversed in opposite directions. Two shells may
//! touch at a vertex (they stay two shells), not along an edge.
//!
//! Run [`validate`](super::validate) first: shells assume positively oriented, conformal
//! cells and report only what makes the shells themselves unusable.

use glam::DVec3;
use rayon::prelude::*;

use super::validate::{facet_nodes, key3, Dsu};
use super::{CellKind, Mesh, NO_MARKER};
use crate::distance::signed3::InsideTest;

/// Padding of a triangle in [`Shell::faces`].
pub const NO_VERTEX: u32 = u32::MAX;

/// One closed boundary surface of a 3D mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct Shell {
    /// Boundary faces as mesh point ids, in the order of their cell's face
    /// ([`CellKind::faces`]): outward from the mesh's cells, so the outer shell faces away
    /// from the domain and a wall faces into its body. A triangle has `faces[i][3] ==`
    /// [`NO_VERTEX`].
    pub faces: Vec<[u32; 4]>,
    /// Per face: the cell it bounds.
    pub cells: Vec<u32>,
    /// Per face: index into `mesh.markers` of the boundary element on the same vertex set,
    /// or [`NO_MARKER`] when no boundary element covers the face.
    pub markers: Vec<u32>,
    /// The outermost shell (far field or overset fringe); the others are walls.
    pub outer: bool,
    /// Signed enclosed volume (divergence theorem over the faces as oriented, quads fanned
    /// from their centre as [`solid_signed_volume`](super::solid_signed_volume) does): positive for the outer shell (the volume it encloses,
    /// walls' interiors included), negative for a wall (minus its body's volume). A second
    /// piece of mesh nested inside a wall's body (an island) has a positive volume too and
    /// `outer == false`.
    pub volume: f64,
}

impl Shell {
    /// Number of vertices of face `i` (3 or 4).
    pub fn face_len(&self, i: usize) -> usize {
        if self.faces[i][3] == NO_VERTEX {
            3
        } else {
            4
        }
    }

    /// The face's vertices.
    pub fn face(&self, i: usize) -> &[u32] {
        &self.faces[i][..self.face_len(i)]
    }

    /// The faces as triangles, oriented as the faces; a quad (a, b, c, d) becomes (a, b, c)
    /// and (a, c, d) (for closest-point and inside tests; volumes fan quads from their
    /// centre). [`Shell::triangle_faces`] gives the face of each triangle.
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        let mut out = Vec::with_capacity(self.faces.len() * 2);
        for f in &self.faces {
            out.push([f[0], f[1], f[2]]);
            if f[3] != NO_VERTEX {
                out.push([f[0], f[2], f[3]]);
            }
        }
        out
    }

    /// For each triangle of [`Shell::triangles`], the index of its face.
    pub fn triangle_faces(&self) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.faces.len() * 2);
        for (i, f) in self.faces.iter().enumerate() {
            out.push(i as u32);
            if f[3] != NO_VERTEX {
                out.push(i as u32);
            }
        }
        out
    }

    /// Names of the markers present on the shell's faces, in marker order.
    pub fn marker_names(&self, mesh: &Mesh) -> Vec<String> {
        let mut ids: Vec<u32> = self
            .markers
            .iter()
            .copied()
            .filter(|&m| m != NO_MARKER)
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids.iter()
            .filter_map(|&m| mesh.marker_name(m).map(str::to_string))
            .collect()
    }

    /// Median length of the faces' edges (cell edges, not the quads' diagonals). Each edge
    /// of a closed shell is in two faces, so counting it twice leaves the median unchanged.
    pub fn median_edge_length(&self, points: &[DVec3]) -> f64 {
        let mut lens = Vec::with_capacity(self.faces.len() * 4);
        for i in 0..self.faces.len() {
            let f = self.face(i);
            for k in 0..f.len() {
                let (a, b) = (f[k] as usize, f[(k + 1) % f.len()] as usize);
                if let (Some(a), Some(b)) = (points.get(a), points.get(b)) {
                    lens.push(a.distance(*b));
                }
            }
        }
        if lens.is_empty() {
            return 0.0;
        }
        let mid = lens.len() / 2;
        *lens.select_nth_unstable_by(mid, f64::total_cmp).1
    }

    /// Surface area (quads split as in [`Shell::triangles`]).
    pub fn area(&self, points: &[DVec3]) -> f64 {
        self.triangles()
            .iter()
            .map(|t| {
                let p = |k: usize| points.get(t[k] as usize).copied().unwrap_or(DVec3::ZERO);
                0.5 * (p(1) - p(0)).cross(p(2) - p(0)).length()
            })
            .sum()
    }
}

/// One face of one cell in the bucket of its smallest vertex: the other sorted vertex ids
/// of its key (`key3`, padded with `u32::MAX`), and `cell << 4 | local << 1 | fwd`. 16
/// bytes, one array: the matching's peak memory is 96 MB for a million hexahedra.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct FaceRec {
    rest: [u32; 3],
    cl: u32,
}

impl FaceRec {
    fn cell(&self) -> u32 {
        self.cl >> 4
    }
    fn local(&self) -> u32 {
        (self.cl >> 1) & 7
    }
    fn fwd(&self) -> bool {
        self.cl & 1 == 1
    }
}

/// Most cells [`FaceRec`] can number.
const MAX_CELLS: usize = 1 << 28;

/// A boundary face found by the matching: the cell and its local face.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct BFace {
    cell: u32,
    local: u32,
}

/// Vertices per bucket chunk of the matching (fixed: the split does not depend on threads).
const POINT_CHUNK: usize = 1 << 14;

fn point_desc(mesh: &Mesh, p: u32) -> String {
    let x = mesh.points[p as usize];
    format!("point {p} ({}, {}, {})", x.x, x.y, x.z)
}

/// The closed boundary shells of a 3D mesh: the outer shell first, then the walls by
/// decreasing enclosed volume (ties by their first face). Errors name what is wrong: a face
/// shared by more than two cells or traversed the same way by two cells, an edge of the
/// boundary in one face only ("open ... shell") or in more than two / two same-direction
/// faces ("non-manifold boundary edge"), with the edge's points (ids and coordinates); a
/// shell enclosing no volume; several pieces none of which contains the others.
pub fn shells(mesh: &Mesh) -> Result<Vec<Shell>, String> {
    check_cells(mesh)?;
    let bfaces = boundary_faces(mesh)?;
    shells_from(mesh, bfaces)
}

/// [`shells`] from the boundary faces (cell, local face) that
/// [`validate_with_faces`](super::validate::validate_with_faces) found on a mesh without
/// findings, in any order: the same shells and errors as [`shells`], without matching the
/// faces again.
pub(crate) fn shells_of_faces(mesh: &Mesh, faces: &[(u32, u32)]) -> Result<Vec<Shell>, String> {
    // The validation that found the faces checked the arrays and every cell already.
    if mesh.dim != 3 || mesh.cells.len() > MAX_CELLS {
        check_cells(mesh)?;
    }
    let mut bfaces: Vec<BFace> = faces
        .iter()
        .map(|&(cell, local)| BFace { cell, local })
        .collect();
    bfaces.par_sort_unstable();
    shells_from(mesh, bfaces)
}

/// What [`shells`] requires before matching faces.
fn check_cells(mesh: &Mesh) -> Result<(), String> {
    if mesh.dim != 3 {
        return Err(format!(
            "boundary shells need a 3D mesh; this one is {}D",
            mesh.dim
        ));
    }
    mesh.check_consistency()?;
    if mesh.cells.is_empty() {
        return Err("the mesh has no cells, hence no boundary shells".into());
    }
    for (i, (kind, nodes)) in mesh.cells.iter().enumerate() {
        if kind.dim() != 3 || kind.vertex_count() != Some(nodes.len()) {
            return Err(format!(
                "cell {i} is a {} with {} vertices, not a 3D cell: no faces to match",
                kind.name(),
                nodes.len()
            ));
        }
    }
    let n = mesh.cells.len();
    if n > MAX_CELLS {
        return Err(format!(
            "boundary shells: {n} cells, more than the {MAX_CELLS} the face matching numbers"
        ));
    }
    Ok(())
}

/// Adds to `volume` what an outward face (3 or 4 vertices) of a closed shell adds to the
/// volume the shell encloses, taken relative to `o` (a point of the mesh, to keep round-off
/// small far from the origin). Quads are fanned from their centre, as `solid_signed_volume`
/// does, so the enclosed volume equals the sum of the cells' volumes for non-planar quads
/// too. Term by term into `volume`, so a shell's volume has the same round-off wherever it
/// is summed.
pub(crate) fn add_face_volume(volume: &mut f64, points: &[DVec3], o: DVec3, face: &[u32]) {
    let p = |k: usize| points[face[k] as usize] - o;
    let len = face.len();
    if len == 3 {
        *volume += p(0).dot(p(1).cross(p(2))) / 6.0;
    } else {
        let m = (0..len).map(p).sum::<DVec3>() / len as f64;
        for k in 0..len {
            *volume += m.dot(p(k).cross(p((k + 1) % len))) / 6.0;
        }
    }
}

/// The outer one of a mesh's boundary shells, from the volumes they enclose
/// ([`add_face_volume`] over each shell's faces): the largest, the lowest index on a tie;
/// None without shells. The one rule for the outer shell (far field or fringe) against the
/// walls, used by [`shells`] and by the per-step topology of `holecut::blank3`: the outer
/// shell encloses the whole mesh, walls included, so its volume is the largest of a mesh
/// that is one piece.
pub(crate) fn outer_shell(volume: &[f64]) -> Option<usize> {
    (0..volume.len()).max_by(|&a, &b| volume[a].total_cmp(&volume[b]).then(b.cmp(&a)))
}

/// The shells of `bfaces`, the faces of exactly one cell ordered by (cell, local face).
fn shells_from(mesh: &Mesh, bfaces: Vec<BFace>) -> Result<Vec<Shell>, String> {
    let (comp, ncomp, bad) = edge_components(mesh, &bfaces);

    // Volumes, relative to a point of the mesh to keep round-off small far from the origin.
    let o = mesh.points[mesh.cells.nodes(0)[0] as usize];
    let mut volume = vec![0.0f64; ncomp];
    let mut first = vec![usize::MAX; ncomp];
    let mut faces_of: Vec<Vec<usize>> = vec![Vec::new(); ncomp];
    for (i, f) in bfaces.iter().enumerate() {
        let c = comp[i] as usize;
        if first[c] == usize::MAX {
            first[c] = i;
        }
        faces_of[c].push(i);
        let (v, len) = facet_nodes(mesh, f.cell as usize, f.local as usize);
        add_face_volume(&mut volume[c], &mesh.points, o, &v[..len]);
    }
    let outer = outer_shell(&volume).unwrap_or(0);
    if let Some(b) = bad {
        let what = if comp[b.face as usize] as usize == outer {
            "outer"
        } else {
            "wall"
        };
        let f = bfaces[b.face as usize];
        let edge = format!(
            "edge {} – {} (a face of cell {})",
            point_desc(mesh, b.a),
            point_desc(mesh, b.b),
            f.cell
        );
        return Err(if b.count == 1 {
            format!(
                "open {what} shell: boundary {edge} is in no other boundary face; the \
                 boundary is not closed there (a non-conformal face, or a cell traversing \
                 its face in another order than its neighbour)"
            )
        } else {
            format!(
                "non-manifold boundary edge: {edge} is in {} boundary faces of the {what} \
                 shell{}; a closed surface has every edge in exactly two faces, traversed in \
                 opposite directions",
                b.count,
                if b.count == 2 {
                    " traversed in the same direction (an inverted cell?)"
                } else {
                    " (shells touching along an edge)"
                }
            )
        });
    }
    if volume[outer] <= 0.0 {
        return Err(format!(
            "no outer shell: the largest enclosed volume is {:e} (are the cells inverted?)",
            volume[outer]
        ));
    }
    let scale = volume[outer];
    for c in 0..ncomp {
        if volume[c].abs() <= 1e-12 * scale {
            let f = bfaces[first[c]];
            return Err(format!(
                "a boundary shell through cell {} encloses no volume ({:e}): faces of \
                 different shapes over the same points (a quad against two triangles)? \
                 `overmend check` names them",
                f.cell, volume[c]
            ));
        }
    }
    let to_shell = |c: usize| -> Shell {
        let mut s = Shell {
            faces: Vec::with_capacity(faces_of[c].len()),
            cells: Vec::with_capacity(faces_of[c].len()),
            markers: Vec::new(),
            outer: c == outer,
            volume: volume[c],
        };
        for &i in &faces_of[c] {
            let f = bfaces[i];
            s.faces
                .push(facet_nodes(mesh, f.cell as usize, f.local as usize).0);
            s.cells.push(f.cell);
        }
        s
    };
    let outer_shell = to_shell(outer);
    // A second positive volume is a second piece of mesh: accepted only inside the outer
    // shell (an island in a wall's body), never beside it.
    let others: Vec<usize> = (0..ncomp)
        .filter(|&c| c != outer && volume[c] > 0.0)
        .collect();
    if !others.is_empty() {
        let test = InsideTest::new(&mesh.points, &outer_shell.triangles())?;
        for &c in &others {
            let f = bfaces[first[c]];
            let p = facet_nodes(mesh, f.cell as usize, f.local as usize).0[0];
            if !test.contains(mesh.points[p as usize]) {
                return Err(format!(
                    "the mesh has several disjoint pieces: the boundary shell through cell {} \
                     (enclosed volume {:e}) lies outside the outer shell through cell {} \
                     (volume {:e}), at {}; merge components one piece per mesh",
                    f.cell,
                    volume[c],
                    bfaces[first[outer]].cell,
                    volume[outer],
                    point_desc(mesh, p)
                ));
            }
        }
    }
    let mut walls: Vec<usize> = (0..ncomp).filter(|&c| c != outer).collect();
    walls.sort_by(|&a, &b| {
        volume[b]
            .abs()
            .total_cmp(&volume[a].abs())
            .then(first[a].cmp(&first[b]))
    });
    let mut out = vec![outer_shell];
    out.extend(walls.into_iter().map(to_shell));
    assign_markers(mesh, &mut out);
    Ok(out)
}

/// The faces of exactly one cell, ordered by (cell, local face).
fn boundary_faces(mesh: &Mesh) -> Result<Vec<BFace>, String> {
    let n = mesh.cells.len();
    // Counting sort on the smallest vertex, written in place (count, then fill): each
    // bucket then holds the few faces around one vertex.
    let np = mesh.points.len();
    let mut start = vec![0usize; np + 1];
    for i in 0..n {
        for l in 0..mesh.cells.kind(i).faces().len() {
            let (v, len) = facet_nodes(mesh, i, l);
            let m = v[..len].iter().copied().min().unwrap_or(0);
            start[m as usize + 1] += 1;
        }
    }
    for k in 0..np {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut sorted = vec![
        FaceRec {
            rest: [0; 3],
            cl: 0
        };
        start[np]
    ];
    for i in 0..n {
        for l in 0..mesh.cells.kind(i).faces().len() {
            let (v, len) = facet_nodes(mesh, i, l);
            let (key, fwd) = key3(&v[..len]);
            let k = key[0] as usize;
            sorted[fill[k]] = FaceRec {
                rest: [key[1], key[2], key[3]],
                cl: (i as u32) << 4 | (l as u32) << 1 | fwd as u32,
            };
            fill[k] += 1;
        }
    }
    drop(fill);
    // Disjoint slices of whole buckets, POINT_CHUNK vertices each.
    let mut slices = Vec::with_capacity(np / POINT_CHUNK + 1);
    let mut rest: &mut [FaceRec] = &mut sorted;
    let mut p0 = 0;
    while p0 < np {
        let p1 = (p0 + POINT_CHUNK).min(np);
        let (a, b) = rest.split_at_mut(start[p1] - start[p0]);
        slices.push((p0, a));
        rest = b;
        p0 = p1;
    }
    let parts: Vec<Result<Vec<BFace>, String>> = slices
        .into_par_iter()
        .map(|(p0, slice)| {
            let mut out = Vec::new();
            let base = start[p0];
            let p1 = (p0 + POINT_CHUNK).min(np);
            for p in p0..p1 {
                let b = &mut slice[start[p] - base..start[p + 1] - base];
                b.sort_unstable();
                let mut i = 0;
                while i < b.len() {
                    let mut j = i + 1;
                    while j < b.len() && b[j].rest == b[i].rest {
                        j += 1;
                    }
                    let g = &b[i..j];
                    match g.len() {
                        1 => out.push(BFace {
                            cell: g[0].cell(),
                            local: g[0].local(),
                        }),
                        2 if g[0].fwd() != g[1].fwd() => {}
                        2 => {
                            return Err(format!(
                                "cells {} and {} traverse their common face ({}) in the same \
                                 direction: one of them is inverted",
                                g[0].cell(),
                                g[1].cell(),
                                face_points(mesh, &g[0])
                            ))
                        }
                        k => {
                            let cells: Vec<String> =
                                g.iter().map(|r| r.cell().to_string()).collect();
                            return Err(format!(
                                "face ({}) is shared by {k} cells ({}); an interior face must \
                                 be shared by exactly two",
                                face_points(mesh, &g[0]),
                                cells.join(", ")
                            ));
                        }
                    }
                    i = j;
                }
            }
            Ok(out)
        })
        .collect();
    drop(sorted);
    let mut bfaces = Vec::new();
    for p in parts {
        bfaces.extend(p?);
    }
    bfaces.par_sort_unstable();
    Ok(bfaces)
}

fn face_points(mesh: &Mesh, r: &FaceRec) -> String {
    let (v, len) = facet_nodes(mesh, r.cell() as usize, r.local() as usize);
    v[..len]
        .iter()
        .map(|p| p.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The first edge (in key order) that is not in exactly two opposite faces.
#[derive(Debug, Clone, Copy)]
struct BadEdge {
    a: u32,
    b: u32,
    face: u32,
    count: usize,
}

/// Edge-connected components of the boundary faces (numbered in face order) and the first
/// bad edge, if any.
fn edge_components(mesh: &Mesh, bfaces: &[BFace]) -> (Vec<u32>, usize, Option<BadEdge>) {
    // (sorted edge key, face, forward)
    let mut edges: Vec<(u64, u32, bool)> = Vec::with_capacity(bfaces.len() * 4);
    for (i, f) in bfaces.iter().enumerate() {
        let (v, len) = facet_nodes(mesh, f.cell as usize, f.local as usize);
        for k in 0..len {
            let (a, b) = (v[k], v[(k + 1) % len]);
            edges.push(((a.min(b) as u64) << 32 | a.max(b) as u64, i as u32, a < b));
        }
    }
    edges.par_sort_unstable();
    let mut dsu = Dsu::new(bfaces.len());
    let mut bad = None;
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 {
            j += 1;
        }
        let g = &edges[i..j];
        for e in &g[1..] {
            dsu.union(g[0].1, e.1);
        }
        let ok = g.len() == 2 && g[0].2 != g[1].2;
        if !ok && bad.is_none() {
            bad = Some(BadEdge {
                a: (g[0].0 >> 32) as u32,
                b: g[0].0 as u32,
                face: g[0].1,
                count: g.len(),
            });
        }
        i = j;
    }
    let mut comp = vec![u32::MAX; bfaces.len()];
    let mut root_comp = vec![u32::MAX; bfaces.len()];
    let mut n = 0u32;
    for f in 0..bfaces.len() {
        let r = dsu.find(f as u32) as usize;
        if root_comp[r] == u32::MAX {
            root_comp[r] = n;
            n += 1;
        }
        comp[f] = root_comp[r];
    }
    (comp, n as usize, bad)
}

/// Each shell face takes the marker of the boundary element on the same vertex set (the
/// first such element).
fn assign_markers(mesh: &Mesh, shells: &mut [Shell]) {
    let mut elems: Vec<([u32; 4], u32)> = (0..mesh.boundary.len())
        .filter_map(|e| {
            let nodes = mesh.boundary.nodes(e);
            let ok = matches!(mesh.boundary.kind(e), CellKind::Triangle | CellKind::Quad)
                && (nodes.len() == 3 || nodes.len() == 4);
            ok.then(|| (key3(nodes).0, mesh.boundary_marker[e]))
        })
        .collect();
    // Stable: the first element of a key wins.
    elems.sort_by_key(|e| e.0);
    for s in shells {
        s.markers = (0..s.faces.len())
            .map(|i| {
                let key = key3(s.face(i)).0;
                let k = elems.partition_point(|e| e.0 < key);
                match elems.get(k) {
                    Some(e) if e.0 == key => e.1,
                    _ => NO_MARKER,
                }
            })
            .collect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit hex [0,1]³ shifted by `o`, appended to `mesh`.
    fn hex(mesh: &mut Mesh, o: DVec3) {
        let base = mesh.points.len() as u32;
        for p in [
            [0., 0., 0.],
            [1., 0., 0.],
            [1., 1., 0.],
            [0., 1., 0.],
            [0., 0., 1.],
            [1., 0., 1.],
            [1., 1., 1.],
            [0., 1., 1.],
        ] {
            mesh.points.push(o + DVec3::from(p));
        }
        let n: Vec<u32> = (0..8).map(|k| base + k).collect();
        mesh.push_cell(CellKind::Hexahedron, &n, NO_MARKER);
    }

    #[test]
    fn one_hex_is_one_outer_shell_of_volume_one() {
        let mut m = Mesh::new(3);
        hex(&mut m, DVec3::ZERO);
        let s = shells(&m).unwrap();
        assert_eq!(s.len(), 1);
        assert!(s[0].outer);
        assert_eq!(s[0].faces.len(), 6);
        assert!((s[0].volume - 1.0).abs() < 1e-14);
        assert!((s[0].area(&m.points) - 6.0).abs() < 1e-14);
        assert_eq!(s[0].triangles().len(), 12);
        assert_eq!(s[0].median_edge_length(&m.points), 1.0);
    }

    #[test]
    fn disjoint_pieces_are_refused() {
        let mut m = Mesh::new(3);
        hex(&mut m, DVec3::ZERO);
        hex(&mut m, DVec3::new(3.0, 0.0, 0.0));
        let e = shells(&m).unwrap_err();
        assert!(e.contains("disjoint pieces"), "{e}");
    }

    #[test]
    fn a_2d_mesh_is_refused() {
        let e = shells(&Mesh::new(2)).unwrap_err();
        assert!(e.contains("3D"), "{e}");
    }
}

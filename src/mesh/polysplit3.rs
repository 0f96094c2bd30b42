//! Splitting polyhedral cells (OpenFOAM's refineMesh and snappyHexMesh output, VTK's
//! polyhedron cells) into tetrahedra and pyramids without breaking conformity.
//!
//! Each polyhedron gets one centre point C; each of its faces becomes pieces with apex C:
//! a triangle one tetrahedron, a quadrilateral one pyramid, and a face with more than four
//! vertices n tetrahedra through one face-centre point F shared by the two cells on that face
//! (F, not a fan from a vertex: the refined meshes' faces carry collinear hanging nodes on
//! their edges, and a vertex fan would give flat triangles there). Faces with > 4 vertices
//! on the boundary are split into the same triangles ([`PolySplit::face_pieces`]), so the
//! boundary elements match the cells' faces.
//!
//! F is the face's area-weighted centroid (OpenFOAM's face centre), C the volume-weighted
//! centroid of the cell's face-fan decomposition (OpenFOAM's cell centre). The pieces of a
//! cell add up exactly (to round-off) to the cell's volume by the divergence theorem over
//! the fanned faces, whatever C is: the inner faces of adjacent pieces cancel. A piece that is
//! not positive, or that fails DLR-TAU's sub-tetrahedron check, is an error naming the cell:
//! the vertex mean is tried as C before giving up.

use crate::geometry::FastMap as HashMap;
use glam::DVec3;

use super::validate::tau::tau_worst_sub_tet;
use super::{solid_signed_volume, tet_signed_volume, CellKind, Cells};

/// Polygonal faces in compressed-row storage: face `f` has vertices
/// `nodes[offsets[f]..offsets[f + 1]]`, counter-clockwise seen from the side its normal
/// points to (OpenFOAM: out of the owner cell).
#[derive(Debug, Clone, Copy)]
pub struct Faces<'a> {
    pub offsets: &'a [usize],
    pub nodes: &'a [u32],
}

impl<'a> Faces<'a> {
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn face(&self, f: usize) -> &'a [u32] {
        &self.nodes[self.offsets[f]..self.offsets[f + 1]]
    }
}

/// Owned face storage (what [`polyhedra_from_loops`] builds); [`FaceTable::faces`] views it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FaceTable {
    pub offsets: Vec<usize>,
    pub nodes: Vec<u32>,
}

impl FaceTable {
    pub fn faces(&self) -> Faces<'_> {
        Faces {
            offsets: &self.offsets,
            nodes: &self.nodes,
        }
    }
}

/// One polyhedron: its id in the caller's numbering (named in errors, kept in
/// [`PolySplit::piece_cell`]) and its faces, each with `true` when the face's normal points
/// out of this cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyhedron {
    pub id: usize,
    pub faces: Vec<(u32, bool)>,
}

/// What splitting a file's polyhedra did, as the merge report gives it per component.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SplitStats {
    /// Polyhedra split.
    pub polyhedra: usize,
    /// Tetrahedra and pyramids they became.
    pub pieces: usize,
    /// Points added (cell centres and centres of faces with more than four vertices).
    pub added_points: usize,
}

impl PolySplit {
    /// The split's counts.
    pub fn stats(&self) -> SplitStats {
        SplitStats {
            polyhedra: self.cell_centre.len(),
            pieces: self.pieces.len(),
            added_points: self.new_points.len(),
        }
    }
}

/// The pieces of every polyhedron.
#[derive(Debug, Clone, Default)]
pub struct PolySplit {
    /// Tetrahedra and pyramids, positively oriented.
    pub pieces: Cells,
    /// Per piece: the [`Polyhedron::id`] it came from.
    pub piece_cell: Vec<usize>,
    /// Points added (cell centres, then face centres as met), numbered from the caller's
    /// point count on: point `base + k` is `new_points[k]`.
    pub new_points: Vec<DVec3>,
    /// Faces with more than four vertices → their centre point's index.
    pub face_centre: HashMap<u32, u32>,
    /// Per input polyhedron (in input order): its centre point's index.
    pub cell_centre: Vec<u32>,
    /// Per added point: the input points it is an affine combination of, with the weights
    /// (summing to 1), so point data can follow (a linear field is reproduced exactly).
    pub weights: Vec<Vec<(u32, f64)>>,
}

impl PolySplit {
    /// A face as boundary elements matching the pieces: the face itself (triangle or quad)
    /// or, for a face with a centre, the triangles (F, a, b) in the face's own orientation.
    pub fn face_pieces(&self, f: u32, nodes: &[u32]) -> Vec<(CellKind, Vec<u32>)> {
        match (nodes.len(), self.face_centre.get(&f)) {
            (_, Some(&c)) => (0..nodes.len())
                .map(|k| {
                    (
                        CellKind::Triangle,
                        vec![c, nodes[k], nodes[(k + 1) % nodes.len()]],
                    )
                })
                .collect(),
            (3, None) => vec![(CellKind::Triangle, nodes.to_vec())],
            (4, None) => vec![(CellKind::Quad, nodes.to_vec())],
            _ => vec![(CellKind::Polygon, nodes.to_vec())],
        }
    }
}

/// The area-weighted centroid of a polygon (the centroid of its fan from the vertex mean).
pub fn face_centre(points: &[DVec3], nodes: &[u32]) -> DVec3 {
    let p = |k: usize| points[nodes[k] as usize];
    let n = nodes.len();
    let m = (0..n).map(p).sum::<DVec3>() / n as f64;
    let (mut sum, mut area) = (DVec3::ZERO, 0.0);
    let normal: DVec3 = (0..n).map(|k| (p(k) - m).cross(p((k + 1) % n) - m)).sum();
    let unit = normal.normalize_or_zero();
    for k in 0..n {
        let (a, b) = (p(k), p((k + 1) % n));
        let w = (a - m).cross(b - m).dot(unit);
        sum += w * (m + a + b) / 3.0;
        area += w;
    }
    if area > 0.0 && sum.is_finite() {
        sum / area
    } else {
        m
    }
}

/// The volume a closed polyhedron encloses, from the divergence theorem over its faces
/// fanned as the split fans them (quads from their vertex mean, larger faces from
/// [`face_centre`]); independent of any cell centre.
pub fn polyhedron_volume(points: &[DVec3], faces: Faces, cell: &Polyhedron) -> f64 {
    // Relative to one vertex: far from the origin the products would cancel badly.
    let o = cell
        .faces
        .first()
        .and_then(|&(f, _)| faces.face(f as usize).first())
        .map_or(DVec3::ZERO, |&v| points[v as usize]);
    let mut v = 0.0;
    for &(f, out) in &cell.faces {
        let nodes = faces.face(f as usize);
        let n = nodes.len();
        let sign = if out { 1.0 } else { -1.0 };
        let p = |k: usize| points[nodes[k] as usize] - o;
        if n == 3 {
            v += sign * p(0).dot(p(1).cross(p(2))) / 6.0;
            continue;
        }
        let c = if n == 4 {
            (0..4).map(p).sum::<DVec3>() / 4.0
        } else {
            face_centre(points, nodes) - o
        };
        for k in 0..n {
            v += sign * c.dot(p(k).cross(p((k + 1) % n))) / 6.0;
        }
    }
    v
}

/// Checks that a cell's faces close: every edge is crossed once in each direction.
pub fn check_closed(faces: Faces, cell: &Polyhedron) -> Result<(), String> {
    let mut edges: HashMap<(u32, u32), i32> = HashMap::default();
    for &(f, out) in &cell.faces {
        let nodes = faces.face(f as usize);
        let n = nodes.len();
        if n < 3 {
            return Err(format!("cell {}: face {f} has {n} vertices", cell.id));
        }
        for k in 0..n {
            let (mut a, mut b) = (nodes[k], nodes[(k + 1) % n]);
            if !out {
                std::mem::swap(&mut a, &mut b);
            }
            if a == b {
                return Err(format!("cell {}: face {f} repeats vertex {a}", cell.id));
            }
            let (key, d) = if a < b { ((a, b), 1) } else { ((b, a), -1) };
            *edges.entry(key).or_insert(0) += d;
        }
    }
    let mut open: Vec<(u32, u32)> = edges
        .into_iter()
        .filter(|&(_, c)| c != 0)
        .map(|(e, _)| e)
        .collect();
    if open.is_empty() {
        return Ok(());
    }
    open.sort_unstable();
    Err(format!(
        "cell {}: its {} faces do not close (edge {}-{} is not crossed once each way)",
        cell.id,
        cell.faces.len(),
        open[0].0,
        open[0].1
    ))
}

/// Splits the polyhedra into tetrahedra and pyramids (see the module doc). `points` are the
/// mesh's points; added points are numbered from `points.len()`. Errors name the cell whose
/// faces do not close or whose pieces are not all positive and TAU-valid.
pub fn split_polyhedra(
    points: &[DVec3],
    faces: Faces,
    cells: &[Polyhedron],
) -> Result<PolySplit, String> {
    let base = points.len();
    let mut out = PolySplit::default();
    // Face centres first (in the order met), so both cells on a face use one point.
    let mut all: Vec<DVec3> = points.to_vec();
    for cell in cells {
        check_closed(faces, cell)?;
        for &(f, _) in &cell.faces {
            let nodes = faces.face(f as usize);
            if nodes.len() > 4 && !out.face_centre.contains_key(&f) {
                let c = face_centre(points, nodes);
                out.face_centre.insert(f, all.len() as u32);
                all.push(c);
                out.weights.push(face_centre_weights(points, nodes));
            }
        }
    }
    let n_face_centres = all.len() - base;
    let mut centres = Vec::with_capacity(cells.len());
    let mut cell_weights = Vec::with_capacity(cells.len());
    let mut piece_buf: Vec<(CellKind, Vec<u32>)> = Vec::new();
    for cell in cells {
        let c_index = all.len() as u32;
        let (mean, mean_w) = vertex_mean(points, faces, cell);
        let (centroid, centroid_w) =
            volume_centroid(&all, faces, &out, base, cell, (mean, &mean_w));
        let mut ok = false;
        let mut last_err = String::new();
        for (c, w) in [(centroid, centroid_w), (mean, mean_w)] {
            all.push(c);
            piece_buf.clear();
            pieces_of(faces, &out.face_centre, cell, c_index, &mut piece_buf);
            match check_pieces(&all, &piece_buf) {
                Ok(()) => {
                    ok = true;
                    centres.push(c);
                    cell_weights.push(w);
                    break;
                }
                Err(e) => last_err = e,
            }
            all.pop();
        }
        if !ok {
            return Err(format!(
                "polyhedron {} (centre {centroid}) cannot be split into positive pieces: {last_err}",
                cell.id
            ));
        }
        out.cell_centre.push(c_index);
        for (kind, nodes) in &piece_buf {
            out.pieces.push(*kind, nodes);
            out.piece_cell.push(cell.id);
        }
    }
    // `all` = points, face centres, cell centres (interleaved as pushed): keep the added ones.
    out.new_points = all.split_off(base);
    out.weights.extend(cell_weights);
    debug_assert_eq!(out.new_points.len(), n_face_centres + centres.len());
    Ok(out)
}

/// Polyhedra given as vertex loops per cell, in any orientation (VTK's polyhedron cells):
/// returns shared face storage (a face met twice is stored once, in its first orientation)
/// and each cell's faces turned outward. Each cell's loops are oriented consistently across
/// their shared edges, then all turned over if the enclosed volume is negative. Errors name
/// the cell (`ids[k]`) whose faces are not edge-connected or cannot be oriented.
pub fn polyhedra_from_loops(
    points: &[DVec3],
    cells: &[(usize, Vec<Vec<u32>>)],
) -> Result<(FaceTable, Vec<Polyhedron>), String> {
    let mut offsets = vec![0usize];
    let mut nodes: Vec<u32> = Vec::new();
    let mut index: HashMap<Vec<u32>, u32> = HashMap::default();
    let mut polys = Vec::with_capacity(cells.len());
    for (id, loops) in cells {
        let id = *id;
        let nf = loops.len();
        if nf < 4 {
            return Err(format!("cell {id}: a polyhedron with {nf} faces"));
        }
        if let Some(l) = loops.iter().find(|l| l.len() < 3) {
            return Err(format!("cell {id}: a face with {} vertices", l.len()));
        }
        // Undirected edge -> the faces using it.
        let mut by_edge: HashMap<(u32, u32), Vec<usize>> = HashMap::default();
        for (f, l) in loops.iter().enumerate() {
            for k in 0..l.len() {
                let (a, b) = (l[k], l[(k + 1) % l.len()]);
                by_edge.entry((a.min(b), a.max(b))).or_default().push(f);
            }
        }
        let has_step = |l: &[u32], a: u32, b: u32| {
            (0..l.len()).any(|k| l[k] == a && l[(k + 1) % l.len()] == b)
        };
        let mut flip: Vec<Option<bool>> = vec![None; nf];
        flip[0] = Some(false);
        let mut stack = vec![0usize];
        while let Some(f) = stack.pop() {
            let mut l = loops[f].clone();
            if flip[f] == Some(true) {
                l.reverse();
            }
            for k in 0..l.len() {
                let (a, b) = (l[k], l[(k + 1) % l.len()]);
                for &g in &by_edge[&(a.min(b), a.max(b))] {
                    if g == f {
                        continue;
                    }
                    // Oriented alike, g crosses the edge b -> a.
                    let want = has_step(&loops[g], a, b);
                    match flip[g] {
                        None => {
                            flip[g] = Some(want);
                            stack.push(g);
                        }
                        Some(x) if x != want => {
                            return Err(format!(
                            "cell {id}: its faces cannot be oriented consistently (edge {a}-{b})"
                        ))
                        }
                        Some(_) => {}
                    }
                }
            }
        }
        if flip.iter().any(Option::is_none) {
            return Err(format!("cell {id}: its faces are not connected by edges"));
        }
        let oriented: Vec<Vec<u32>> = loops
            .iter()
            .zip(&flip)
            .map(|(l, &fl)| {
                let mut l = l.clone();
                if fl == Some(true) {
                    l.reverse();
                }
                l
            })
            .collect();
        let o = points[oriented[0][0] as usize];
        let vol: f64 = oriented
            .iter()
            .map(|l| {
                let c = face_centre(points, l) - o;
                (0..l.len())
                    .map(|k| {
                        let a = points[l[k] as usize] - o;
                        let b = points[l[(k + 1) % l.len()] as usize] - o;
                        c.dot(a.cross(b))
                    })
                    .sum::<f64>()
            })
            .sum();
        let turn = vol < 0.0;
        let mut faces = Vec::with_capacity(nf);
        for mut l in oriented {
            if turn {
                l.reverse();
            }
            let mut key = l.clone();
            key.sort_unstable();
            match index.get(&key) {
                Some(&f) => {
                    let stored = &nodes[offsets[f as usize]..offsets[f as usize + 1]];
                    faces.push((f, has_step(stored, l[0], l[1])));
                }
                None => {
                    let f = (offsets.len() - 1) as u32;
                    nodes.extend_from_slice(&l);
                    offsets.push(nodes.len());
                    index.insert(key, f);
                    faces.push((f, true));
                }
            }
        }
        polys.push(Polyhedron { id, faces });
    }
    Ok((FaceTable { offsets, nodes }, polys))
}

fn vertex_mean(points: &[DVec3], faces: Faces, cell: &Polyhedron) -> (DVec3, Vec<(u32, f64)>) {
    let mut vs: Vec<u32> = cell
        .faces
        .iter()
        .flat_map(|&(f, _)| faces.face(f as usize).iter().copied())
        .collect();
    vs.sort_unstable();
    vs.dedup();
    let w = 1.0 / vs.len().max(1) as f64;
    let m = vs.iter().map(|&v| points[v as usize]).sum::<DVec3>() * w;
    (m, vs.into_iter().map(|v| (v, w)).collect())
}

/// Sums weights per point, in point order.
fn collect_weights(acc: HashMap<u32, f64>) -> Vec<(u32, f64)> {
    let mut v: Vec<(u32, f64)> = acc.into_iter().collect();
    v.sort_unstable_by_key(|&(p, _)| p);
    v
}

/// The weights of [`face_centre`] as an affine combination of the face's vertices.
fn face_centre_weights(points: &[DVec3], nodes: &[u32]) -> Vec<(u32, f64)> {
    let p = |k: usize| points[nodes[k] as usize];
    let n = nodes.len();
    let m = (0..n).map(p).sum::<DVec3>() / n as f64;
    let normal: DVec3 = (0..n).map(|k| (p(k) - m).cross(p((k + 1) % n) - m)).sum();
    let unit = normal.normalize_or_zero();
    let mut acc: HashMap<u32, f64> = HashMap::default();
    let mut area = 0.0;
    for k in 0..n {
        let (a, b) = (p(k), p((k + 1) % n));
        let w = (a - m).cross(b - m).dot(unit);
        area += w;
        for &v in nodes {
            *acc.entry(v).or_insert(0.0) += w / (3.0 * n as f64);
        }
        *acc.entry(nodes[k]).or_insert(0.0) += w / 3.0;
        *acc.entry(nodes[(k + 1) % n]).or_insert(0.0) += w / 3.0;
    }
    if area > 0.0 && area.is_finite() {
        collect_weights(acc.into_iter().map(|(v, w)| (v, w / area)).collect())
    } else {
        nodes.iter().map(|&v| (v, 1.0 / n as f64)).collect()
    }
}

/// The centroid of the cell's pyramid decomposition from `guess` (OpenFOAM's cell centre),
/// with its weights over the input points (face centres' weights from `split.weights`,
/// indexed from `base`).
fn volume_centroid(
    all: &[DVec3],
    faces: Faces,
    split: &PolySplit,
    base: usize,
    cell: &Polyhedron,
    guess: (DVec3, &[(u32, f64)]),
) -> (DVec3, Vec<(u32, f64)>) {
    let (g, gw) = guess;
    let (mut sum, mut vol) = (DVec3::ZERO, 0.0);
    let mut acc: HashMap<u32, f64> = HashMap::default();
    for &(f, out) in &cell.faces {
        let nodes = faces.face(f as usize);
        let n = nodes.len();
        let p = |k: usize| all[nodes[k] as usize];
        let quad_w: Vec<(u32, f64)>;
        let (fc, fw): (DVec3, &[(u32, f64)]) = match split.face_centre.get(&f) {
            Some(&c) => (all[c as usize], &split.weights[c as usize - base]),
            None => {
                quad_w = nodes.iter().map(|&v| (v, 1.0 / n as f64)).collect();
                ((0..n).map(p).sum::<DVec3>() / n as f64, &quad_w)
            }
        };
        for k in 0..n {
            let (mut ka, mut kb) = (k, (k + 1) % n);
            if !out {
                std::mem::swap(&mut ka, &mut kb);
            }
            let (a, b) = (p(ka), p(kb));
            // Triangles are one piece; the fan of a triangle from its mean sums the same.
            let v = tet_signed_volume(g, fc, a, b);
            sum += v * (g + fc + a + b) / 4.0;
            vol += v;
            for &(q, w) in gw.iter().chain(fw) {
                *acc.entry(q).or_insert(0.0) += v * w / 4.0;
            }
            *acc.entry(nodes[ka]).or_insert(0.0) += v / 4.0;
            *acc.entry(nodes[kb]).or_insert(0.0) += v / 4.0;
        }
    }
    if vol > 0.0 && sum.is_finite() {
        (
            sum / vol,
            collect_weights(acc.into_iter().map(|(q, w)| (q, w / vol)).collect()),
        )
    } else {
        (g, gw.to_vec())
    }
}

/// The pieces of one cell with apex `c` (an index into the point array).
fn pieces_of(
    faces: Faces,
    centre_of: &HashMap<u32, u32>,
    cell: &Polyhedron,
    c: u32,
    out: &mut Vec<(CellKind, Vec<u32>)>,
) {
    for &(f, outward) in &cell.faces {
        let mut nodes = faces.face(f as usize).to_vec();
        if !outward {
            nodes.reverse();
        }
        // Outward loop (a, b, c...): the kinds' first faces are (0, 2, 1) / (0, 3, 2, 1).
        match (nodes.len(), centre_of.get(&f)) {
            (3, _) => out.push((CellKind::Tetra, vec![nodes[0], nodes[2], nodes[1], c])),
            (4, _) => out.push((
                CellKind::Pyramid,
                vec![nodes[0], nodes[3], nodes[2], nodes[1], c],
            )),
            (n, Some(&fc)) => {
                for k in 0..n {
                    out.push((CellKind::Tetra, vec![fc, nodes[(k + 1) % n], nodes[k], c]));
                }
            }
            // A face > 4 without a centre cannot happen: split_polyhedra gives each one.
            _ => {}
        }
    }
}

fn check_pieces(points: &[DVec3], pieces: &[(CellKind, Vec<u32>)]) -> Result<(), String> {
    for (k, (kind, nodes)) in pieces.iter().enumerate() {
        let v = solid_signed_volume(*kind, nodes, points);
        if v.is_nan() || v <= 0.0 {
            return Err(format!("piece {k} ({}) has volume {v:e}", kind.name()));
        }
        if let Some(t) = tau_worst_sub_tet(*kind, nodes, points) {
            if t.relative <= 0.0 {
                return Err(format!(
                    "piece {k} ({}) fails the TAU sub-tetrahedron check ({:e})",
                    kind.name(),
                    t.volume
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{validate, Mesh, NO_MARKER};
    use rand::{Rng, SeedableRng};

    /// Faces (vertex loops, any orientation) of cells to [`Faces`] storage and
    /// [`Polyhedron`]s, orienting each face out of the first cell that lists it.
    fn assemble(
        points: &[DVec3],
        cells: &[Vec<Vec<u32>>],
    ) -> (Vec<usize>, Vec<u32>, Vec<Polyhedron>) {
        let mut offsets = vec![0];
        let mut nodes = Vec::new();
        let mut index: std::collections::HashMap<Vec<u32>, u32> = Default::default();
        let mut polys = Vec::new();
        for (ci, c) in cells.iter().enumerate() {
            let mut vs: Vec<u32> = c.iter().flatten().copied().collect();
            vs.sort_unstable();
            vs.dedup();
            let cc = vs.iter().map(|&v| points[v as usize]).sum::<DVec3>() / vs.len() as f64;
            let mut faces = Vec::new();
            for f in c {
                let mut key = f.clone();
                key.sort_unstable();
                if let Some(&k) = index.get(&key) {
                    faces.push((k, false));
                    continue;
                }
                let fc = f.iter().map(|&v| points[v as usize]).sum::<DVec3>() / f.len() as f64;
                let n: DVec3 = (0..f.len())
                    .map(|k| points[f[k] as usize].cross(points[f[(k + 1) % f.len()] as usize]))
                    .sum();
                let mut l = f.clone();
                if n.dot(fc - cc) < 0.0 {
                    l.reverse();
                }
                let k = offsets.len() as u32 - 1;
                nodes.extend(l);
                offsets.push(nodes.len());
                index.insert(key, k);
                faces.push((k, true));
            }
            polys.push(Polyhedron { id: 10 + ci, faces });
        }
        (offsets, nodes, polys)
    }

    /// Two unit cubes side by side at x = 0..1 and 1..2: the first has its top face split
    /// into four quads (a refined neighbour above) and a hanging node at the middle of the
    /// edge x = 1, z = 0 it shares with the second, so both have a pentagon at x = 1 and one
    /// at z = 0.
    fn refined_pair() -> (Vec<DVec3>, Vec<Vec<Vec<u32>>>) {
        let p = DVec3::new;
        let points = vec![
            p(0., 0., 0.),
            p(1., 0., 0.),
            p(1., 1., 0.),
            p(0., 1., 0.), // 0-3
            p(0., 0., 1.),
            p(1., 0., 1.),
            p(1., 1., 1.),
            p(0., 1., 1.), // 4-7
            p(0.5, 0., 1.),
            p(1., 0.5, 1.),
            p(0.5, 1., 1.),
            p(0., 0.5, 1.),
            p(0.5, 0.5, 1.), // 8-12
            p(1., 0.5, 0.),  // 13: hanging node on edge 1-2
            p(2., 0., 0.),
            p(2., 1., 0.),
            p(2., 0., 1.),
            p(2., 1., 1.), // 14-17
        ];
        let a = vec![
            vec![0, 3, 7, 11, 4],
            vec![1, 13, 2, 6, 9, 5],
            vec![0, 1, 5, 8, 4],
            vec![3, 2, 6, 10, 7],
            vec![0, 1, 13, 2, 3],
            vec![4, 8, 12, 11],
            vec![8, 5, 9, 12],
            vec![12, 9, 6, 10],
            vec![11, 12, 10, 7],
        ];
        let b = vec![
            vec![1, 13, 2, 6, 9, 5],
            vec![14, 15, 17, 16],
            vec![1, 14, 16, 5],
            vec![2, 15, 17, 6],
            vec![1, 14, 15, 2, 13],
            vec![5, 16, 17, 6, 9],
        ];
        (points, vec![a, b])
    }

    fn as_mesh(points: &[DVec3], split: &PolySplit) -> Mesh {
        let mut m = Mesh::new(3);
        m.points = points.to_vec();
        m.points.extend_from_slice(&split.new_points);
        for (kind, nodes) in split.pieces.iter() {
            m.push_cell(kind, nodes, NO_MARKER);
        }
        m
    }

    fn check(points: &[DVec3], cells: &[Vec<Vec<u32>>], expect_total: Option<f64>) -> PolySplit {
        let (offsets, nodes, polys) = assemble(points, cells);
        let faces = Faces {
            offsets: &offsets,
            nodes: &nodes,
        };
        let split = split_polyhedra(points, faces, &polys).unwrap();
        // The weights give the added points back (point data follows them).
        assert_eq!(split.weights.len(), split.new_points.len());
        for (w, p) in split.weights.iter().zip(&split.new_points) {
            let q: DVec3 = w.iter().map(|&(v, x)| x * points[v as usize]).sum();
            let total: f64 = w.iter().map(|&(_, x)| x).sum();
            assert!((total - 1.0).abs() < 1e-12, "{total}");
            assert!((q - *p).length() < 1e-12 * (1.0 + p.length()), "{q} vs {p}");
        }
        let mesh = as_mesh(points, &split);
        // Round-off of coordinates of size M on cells of size 1: ~ε·M.
        let m = points
            .iter()
            .map(|p| p.abs().max_element())
            .fold(1.0, f64::max);
        let tol = 16.0 * f64::EPSILON * m;
        let mut total = 0.0;
        for c in &polys {
            let v: f64 = (0..mesh.cells.len())
                .filter(|&i| split.piece_cell[i] == c.id)
                .map(|i| mesh.cell_measure(i))
                .sum();
            let exact = polyhedron_volume(points, faces, c);
            assert!(
                (v - exact).abs() <= tol * exact.abs(),
                "cell {}: {v} vs {exact}",
                c.id
            );
            total += v;
        }
        if let Some(t) = expect_total {
            assert!((total - t).abs() < 1e-14, "{total}");
        }
        // Conformity: each piece face in one or two pieces; the ones in one are the
        // polyhedra's outer faces as `face_pieces` splits them.
        let mut count: std::collections::HashMap<Vec<u32>, usize> = Default::default();
        for (kind, n) in mesh.cells.iter() {
            for f in kind.faces() {
                let mut k: Vec<u32> = f.iter().map(|&l| n[l]).collect();
                k.sort_unstable();
                *count.entry(k).or_default() += 1;
            }
        }
        assert!(count.values().all(|&c| c <= 2));
        let mut used: std::collections::HashMap<u32, usize> = Default::default();
        for c in &polys {
            for &(f, _) in &c.faces {
                *used.entry(f).or_default() += 1;
            }
        }
        let mut outer: Vec<Vec<u32>> = Vec::new();
        for (&f, &n) in &used {
            if n == 1 {
                for (_, v) in split.face_pieces(f, faces.face(f as usize)) {
                    let mut k = v;
                    k.sort_unstable();
                    outer.push(k);
                }
            }
        }
        let mut once: Vec<Vec<u32>> = count
            .into_iter()
            .filter(|&(_, c)| c == 1)
            .map(|(k, _)| k)
            .collect();
        once.sort();
        outer.sort();
        assert_eq!(once, outer);
        let report = validate(&mesh);
        let bad: Vec<_> = report
            .findings
            .iter()
            .filter(|f| !f.message.contains("marker") && !f.message.contains("boundary"))
            .collect();
        assert!(bad.is_empty(), "{bad:#?}");
        split
    }

    #[test]
    fn hanging_node_cubes_split_into_conformal_positive_pieces() {
        let (points, cells) = refined_pair();
        let split = check(&points, &cells, Some(2.0));
        // A: 4 pentagons → 20 tetrahedra, 4 quads → 4 pyramids; B: 2 pentagons (its z = 1
        // face has the top's node 9), 3 quads. The hexagon x = 1 is shared: 6 tetrahedra on
        // each side.
        let tets = split
            .pieces
            .kinds()
            .iter()
            .filter(|&&k| k == CellKind::Tetra)
            .count();
        let pyrs = split.pieces.len() - tets;
        assert_eq!((tets, pyrs), (4 * 5 + 6 + 6 + 2 * 5, 4 + 3));
        // Face centres: A's 4 pentagons, the shared hexagon once, B's 2 pentagons; and the
        // 2 cell centres.
        assert_eq!(split.face_centre.len(), 4 + 1 + 2);
        assert_eq!(split.new_points.len(), 7 + 2);
    }

    #[test]
    fn perturbed_and_shifted_cells_keep_their_volume() {
        let (base, cells) = refined_pair();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for trial in 0..20 {
            let shift = if trial % 2 == 0 {
                DVec3::ZERO
            } else {
                DVec3::new(1e3, -2e3, 5e2)
            };
            let points: Vec<DVec3> = base
                .iter()
                .map(|&p| {
                    p + shift
                        + DVec3::new(
                            rng.gen_range(-0.04..0.04),
                            rng.gen_range(-0.04..0.04),
                            rng.gen_range(-0.04..0.04),
                        )
                })
                .collect();
            check(&points, &cells, None);
        }
    }

    #[test]
    fn bad_polyhedra_are_named() {
        let (points, mut cells) = refined_pair();
        // B loses a face: not closed.
        cells[1].pop();
        let (offsets, nodes, polys) = assemble(&points, &cells);
        let faces = Faces {
            offsets: &offsets,
            nodes: &nodes,
        };
        let e = split_polyhedra(&points, faces, &polys).unwrap_err();
        assert!(e.contains("cell 11") && e.contains("do not close"), "{e}");
        // A thin L-shaped prism: its centroid lies outside it, and so does the vertex mean.
        let p = DVec3::new;
        let l = [
            (0., 0.),
            (3., 0.),
            (3., 0.2),
            (0.2, 0.2),
            (0.2, 3.),
            (0., 3.),
        ];
        let mut pts: Vec<DVec3> = l.iter().map(|&(x, y)| p(x, y, 0.)).collect();
        pts.extend(l.iter().map(|&(x, y)| p(x, y, 1.)));
        // Faces given outward (the test's orienting by centres fails on a non-convex cell).
        let mut loops: Vec<Vec<u32>> = vec![(0..6).rev().collect(), (6..12).collect()];
        for k in 0..6u32 {
            loops.push(vec![k, (k + 1) % 6, (k + 1) % 6 + 6, k + 6]);
        }
        let mut offsets = vec![0];
        let mut nodes = Vec::new();
        for l in &loops {
            nodes.extend_from_slice(l);
            offsets.push(nodes.len());
        }
        let polys = [Polyhedron {
            id: 10,
            faces: (0..8).map(|f| (f, true)).collect(),
        }];
        let faces = Faces {
            offsets: &offsets,
            nodes: &nodes,
        };
        assert!(
            (polyhedron_volume(&pts, faces, &polys[0]) - (3.0 * 0.2 + 2.8 * 0.2)).abs() < 1e-14
        );
        let e = split_polyhedra(&pts, faces, &polys).unwrap_err();
        assert!(e.contains("polyhedron 10") && e.contains("positive"), "{e}");
    }
}

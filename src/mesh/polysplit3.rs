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

use foldhash::HashMap;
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

/// One polyhedron: its id in the caller's numbering (named in errors, kept in
/// [`PolySplit::piece_cell`]) and its faces, each with `true` when the face's normal points
/// out of this cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyhedron {
    pub id: usize,
    pub faces: Vec<(u32, bool)>,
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
    let mut v = 0.0;
    for &(f, out) in &cell.faces {
        let nodes = faces.face(f as usize);
        let n = nodes.len();
        let sign = if out { 1.0 } else { -1.0 };
        let p = |k: usize| points[nodes[k] as usize];
        if n == 3 {
            v += sign * p(0).dot(p(1).cross(p(2))) / 6.0;
            continue;
        }
        let c = if n == 4 {
            (0..4).map(p).sum::<DVec3>() / 4.0
        } else {
            face_centre(points, nodes)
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
            }
        }
    }
    let n_face_centres = all.len() - base;
    let mut centres = Vec::with_capacity(cells.len());
    let mut piece_buf: Vec<(CellKind, Vec<u32>)> = Vec::new();
    for cell in cells {
        let c_index = all.len() as u32;
        let mean = vertex_mean(points, faces, cell);
        let centroid = volume_centroid(&all, faces, &out.face_centre, cell, mean);
        let mut ok = false;
        let mut last_err = String::new();
        for c in [centroid, mean] {
            all.push(c);
            piece_buf.clear();
            pieces_of(faces, &out.face_centre, cell, c_index, &mut piece_buf);
            match check_pieces(&all, &piece_buf) {
                Ok(()) => {
                    ok = true;
                    centres.push(c);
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
        for (kind, nodes) in &piece_buf {
            out.pieces.push(*kind, nodes);
            out.piece_cell.push(cell.id);
        }
    }
    // `all` = points, face centres, cell centres (interleaved as pushed): keep the added ones.
    out.new_points = all.split_off(base);
    debug_assert_eq!(out.new_points.len(), n_face_centres + centres.len());
    Ok(out)
}

fn vertex_mean(points: &[DVec3], faces: Faces, cell: &Polyhedron) -> DVec3 {
    let mut vs: Vec<u32> = cell
        .faces
        .iter()
        .flat_map(|&(f, _)| faces.face(f as usize).iter().copied())
        .collect();
    vs.sort_unstable();
    vs.dedup();
    vs.iter().map(|&v| points[v as usize]).sum::<DVec3>() / vs.len().max(1) as f64
}

/// The centroid of the cell's pyramid decomposition from `guess` (OpenFOAM's cell centre).
fn volume_centroid(
    all: &[DVec3],
    faces: Faces,
    centre_of: &HashMap<u32, u32>,
    cell: &Polyhedron,
    guess: DVec3,
) -> DVec3 {
    let (mut sum, mut vol) = (DVec3::ZERO, 0.0);
    for &(f, out) in &cell.faces {
        let nodes = faces.face(f as usize);
        let n = nodes.len();
        let p = |k: usize| all[nodes[k] as usize];
        let fc = match centre_of.get(&f) {
            Some(&c) => all[c as usize],
            None => (0..n).map(p).sum::<DVec3>() / n as f64,
        };
        for k in 0..n {
            let (mut a, mut b) = (p(k), p((k + 1) % n));
            if !out {
                std::mem::swap(&mut a, &mut b);
            }
            // Triangles are one piece; the fan of a triangle from its mean sums the same.
            let v = tet_signed_volume(guess, fc, a, b);
            sum += v * (guess + fc + a + b) / 4.0;
            vol += v;
        }
    }
    if vol > 0.0 && sum.is_finite() {
        sum / vol
    } else {
        guess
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

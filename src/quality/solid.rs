//! 3D measures of the quality report: OpenFOAM's non-orthogonality and skewness, regions,
//! and the volume identity.
//!
//! **Non-orthogonality and skewness** are computed exactly as OpenFOAM v1912's `checkMesh`
//! computes them, so the numbers agree with its output:
//! - face centre and area vector (`primitiveMeshFaceCentresAndAreas.C`): a triangle's
//!   centroid and half cross product; any other face is split into triangles on the mean of
//!   its vertices, its centre is the area-weighted mean of their centroids and its area
//!   vector the sum of theirs;
//! - cell centre (`primitiveMeshCellCentresAndVols.C`): the mean of the cell's face centres
//!   is the apex of one pyramid per face; the centre is the volume-weighted mean of the
//!   pyramids' centroids (¾ face centre + ¼ apex);
//! - non-orthogonality of an interior face (`primitiveMeshTools::faceOrthogonality`): the
//!   angle between its area vector and the owner → neighbour centre vector, cos =
//!   d·s / (|d| |s| + ROOTVSMALL). The maximum is the largest angle; the **average is
//!   acos of the mean cosine** over the interior faces, as `checkMesh` prints it;
//! - skewness (`primitiveMeshTools::faceSkewness`, `boundaryFaceSkewness`): the distance from
//!   the face centre to where the centre-to-centre line crosses the face plane, over the
//!   largest of 0.2 |d| (0.4 |d| on the boundary, with a mirrored cell) and the vertices'
//!   extent along it; the maximum is over every face, boundary faces included.
//!
//! **Regions** are the cells' connected components through shared faces.
//!
//! **Volume identity**: the sum of the cell volumes against the volume the boundary faces
//! enclose (divergence theorem on the faces of one cell only, oriented outward from the
//! cells). Boundary faces are grouped into shells through shared edges; a shell enclosing a
//! positive volume is outer (far field or fringe), a negative one a body (wall). Both sides
//! triangulate every face through the mean of its vertices (the triangulation DLR-TAU's
//! dual uses, and the one both cells on a shared quad agree on), so the identity holds to
//! round-off for any valid mesh, warped quads included; a gap or an overlap shows as a
//! relative difference far above 1e-12.

use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

use crate::mesh::{tet_signed_volume, CellKind, Mesh};

/// OpenFOAM's `ROOTVSMALL` for doubles.
const ROOTVSMALL: f64 = 1e-150;
/// OpenFOAM's `VSMALL` for doubles.
const VSMALL: f64 = 1e-300;
/// `checkMesh`'s severe non-orthogonality threshold (degrees).
pub const SEVERE_NON_ORTHOGONALITY: f64 = 70.0;
/// `checkMesh`'s skewness warning threshold.
pub const HIGH_SKEWNESS: f64 = 4.0;

/// OpenFOAM's non-orthogonality over the interior faces.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NonOrthogonality {
    /// Largest angle, degrees.
    pub max: f64,
    /// acos of the mean cosine, degrees (what `checkMesh` prints as "average").
    pub average: f64,
    /// Interior faces measured.
    pub faces: usize,
    /// Faces above [`SEVERE_NON_ORTHOGONALITY`] degrees.
    pub severe: usize,
    /// The two cells of the worst face (smaller id first).
    pub worst_cells: [usize; 2],
}

/// OpenFOAM's face skewness over every face.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Skewness {
    pub max: f64,
    /// Faces above [`HIGH_SKEWNESS`] (`checkMesh` fails the check when there is one).
    pub high: usize,
    /// The cell(s) of the worst face: two for an interior face, one for a boundary face.
    pub worst_cells: Vec<usize>,
}

/// Sum of cell volumes against the volume enclosed by the boundary shells.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VolumeIdentity {
    /// Sum of the signed cell volumes, faces triangulated through their vertex mean.
    pub cells: f64,
    /// Volume enclosed by the outer shell(s).
    pub outer: f64,
    /// Volume of the bodies (inner shells), positive.
    pub bodies: f64,
    pub outer_shells: usize,
    pub body_shells: usize,
    /// |cells − (outer − bodies)| / max(|cells|, |outer − bodies|) (0 when both are 0).
    pub relative_difference: f64,
}

/// The 3D part of the quality report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolidQuality {
    /// Dihedral angles per cell kind (angles between adjacent faces), kinds in
    /// [`CellKind`] order.
    pub dihedral_by_kind: Vec<super::KindAngles>,
    /// `None` without interior faces.
    pub non_orthogonality: Option<NonOrthogonality>,
    /// `None` without faces.
    pub skewness: Option<Skewness>,
    /// Face-connected components of the measured cells.
    pub regions: usize,
    pub volume: VolumeIdentity,
}

/// OpenFOAM's face centre and area vector of the polygon `pts` (in its order).
pub fn foam_face_centre_and_area(pts: &[DVec3]) -> (DVec3, DVec3) {
    if pts.len() == 3 {
        return (
            (pts[0] + pts[1] + pts[2]) / 3.0,
            0.5 * (pts[1] - pts[0]).cross(pts[2] - pts[0]),
        );
    }
    let n = pts.len();
    let centre = pts.iter().sum::<DVec3>() / n as f64;
    let (mut sum_n, mut sum_a, mut sum_ac) = (DVec3::ZERO, 0.0, DVec3::ZERO);
    for k in 0..n {
        let (p, next) = (pts[k], pts[(k + 1) % n]);
        let c = p + next + centre;
        let nv = (next - p).cross(centre - p);
        let a = nv.length();
        sum_n += nv;
        sum_a += a;
        sum_ac += a * c;
    }
    if sum_a < ROOTVSMALL {
        (centre, DVec3::ZERO)
    } else {
        (sum_ac / (3.0 * sum_a), 0.5 * sum_n)
    }
}

/// OpenFOAM's cell centre and volume from the cell's (centre, outward area) faces.
fn foam_cell(faces: &[(DVec3, DVec3)]) -> (DVec3, f64) {
    let est = faces.iter().map(|f| f.0).sum::<DVec3>() / faces.len() as f64;
    let (mut ctr, mut vol) = (DVec3::ZERO, 0.0);
    for &(fc, fa) in faces {
        let pyr3 = fa.dot(fc - est);
        ctr += pyr3 * (0.75 * fc + 0.25 * est);
        vol += pyr3;
    }
    let ctr = if vol.abs() > VSMALL { ctr / vol } else { est };
    (ctr, vol / 3.0)
}

fn face_points(kind: CellKind, nodes: &[u32], points: &[DVec3], local: usize) -> Vec<DVec3> {
    kind.faces()[local]
        .iter()
        .map(|&k| points[nodes[k] as usize])
        .collect()
}

/// OpenFOAM's cell centres (and volumes) of a 3D mesh, `None` for cells that cannot be
/// measured (not solid, wrong vertex count, index out of range, non-finite point).
pub fn foam_cell_centres(mesh: &Mesh) -> Vec<Option<(DVec3, f64)>> {
    (0..mesh.cells.len())
        .into_par_iter()
        .map(|i| {
            if !super::usable(mesh, i) || mesh.cells.kind(i).dim() != 3 {
                return None;
            }
            let (kind, nodes) = (mesh.cells.kind(i), mesh.cells.nodes(i));
            let faces: Vec<(DVec3, DVec3)> = (0..kind.faces().len())
                .map(|l| foam_face_centre_and_area(&face_points(kind, nodes, &mesh.points, l)))
                .collect();
            Some(foam_cell(&faces))
        })
        .collect()
}

/// Signed volume of the cell with each face triangulated through its vertex mean, relative to
/// `o` (any point: the faces close).
fn centred_volume(pts_of_faces: impl Iterator<Item = Vec<DVec3>>, o: DVec3) -> f64 {
    let mut v = 0.0;
    for f in pts_of_faces {
        v += face_flux(&f, o);
    }
    v
}

/// Σ tet(o, a, b, F) over the edges (a, b) of the face, F its vertex mean.
fn face_flux(f: &[DVec3], o: DVec3) -> f64 {
    let c = f.iter().sum::<DVec3>() / f.len() as f64 - o;
    let mut v = 0.0;
    for k in 0..f.len() {
        let (a, b) = (f[k] - o, f[(k + 1) % f.len()] - o);
        v += tet_signed_volume(DVec3::ZERO, a, b, c);
    }
    v
}

struct Dsu(Vec<u32>);

impl Dsu {
    fn new(n: usize) -> Self {
        Dsu((0..n as u32).collect())
    }
    fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let up = self.0[self.0[x as usize] as usize];
            self.0[x as usize] = up;
            x = up;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.0[hi as usize] = lo;
        }
    }
}

fn face_key(nodes: &[u32], face: &[usize]) -> [u32; 4] {
    let mut k = [u32::MAX; 4];
    for (slot, &l) in k.iter_mut().zip(face) {
        *slot = nodes[l];
    }
    k[..face.len()].sort_unstable();
    k
}

/// The 3D measures of a mesh (see the module doc); `dihedral_by_kind` comes from the
/// per-cell metrics of the caller.
pub(super) fn solid_quality(mesh: &Mesh, dihedral_by_kind: Vec<super::KindAngles>) -> SolidQuality {
    let n = mesh.cells.len();
    let pts = &mesh.points;
    let ok: Vec<bool> = (0..n)
        .map(|i| super::usable(mesh, i) && mesh.cells.kind(i).dim() == 3)
        .collect();
    let centres = foam_cell_centres(mesh);

    // Faces of every measured cell, sorted on their vertex set.
    let mut recs: Vec<([u32; 4], u32, u8)> = (0..n)
        .into_par_iter()
        .filter(|&i| ok[i])
        .flat_map_iter(|i| {
            let (kind, nodes) = (mesh.cells.kind(i), mesh.cells.nodes(i));
            kind.faces()
                .iter()
                .enumerate()
                .map(move |(l, f)| (face_key(nodes, f), i as u32, l as u8))
        })
        .collect();
    recs.par_sort_unstable();

    let mut dsu = Dsu::new(n);
    let (mut min_cos, mut sum_cos, mut nfaces, mut severe) = (f64::INFINITY, 0.0, 0usize, 0usize);
    let mut worst_ortho = [0usize; 2];
    let severe_cos = SEVERE_NON_ORTHOGONALITY.to_radians().cos();
    let (mut max_skew, mut high_skew) = (f64::NEG_INFINITY, 0usize);
    let mut worst_skew = Vec::new();
    let mut boundary: Vec<(u32, u8)> = Vec::new();
    let mut i = 0;
    while i < recs.len() {
        let mut j = i + 1;
        while j < recs.len() && recs[j].0 == recs[i].0 {
            j += 1;
        }
        let (a, la) = (recs[i].1 as usize, recs[i].2 as usize);
        let fpts = face_points(mesh.cells.kind(a), mesh.cells.nodes(a), pts, la);
        let (fc, fa) = foam_face_centre_and_area(&fpts);
        let ca = centres[a].map(|c| c.0).unwrap_or(DVec3::ZERO);
        let skew = match j - i {
            1 => {
                boundary.push((a as u32, la as u8));
                let cpf = fc - ca;
                let normal = fa / (fa.length() + ROOTVSMALL);
                let d = normal * normal.dot(cpf);
                Some(skewness(&fpts, fc, fa, cpf, d, 0.4))
            }
            2 => {
                let b = recs[i + 1].1 as usize;
                dsu.union(a as u32, b as u32);
                let cb = centres[b].map(|c| c.0).unwrap_or(DVec3::ZERO);
                let d = cb - ca;
                let cos = d.dot(fa) / (d.length() * fa.length() + ROOTVSMALL);
                if cos < severe_cos {
                    severe += 1;
                }
                if cos < min_cos {
                    min_cos = cos;
                    worst_ortho = [a.min(b), a.max(b)];
                }
                sum_cos += cos;
                nfaces += 1;
                Some(skewness(&fpts, fc, fa, fc - ca, d, 0.2))
            }
            _ => {
                // Non-manifold (validate reports it): connect, but measure nothing.
                for r in &recs[i + 1..j] {
                    dsu.union(a as u32, r.1);
                }
                None
            }
        };
        if let Some(s) = skew {
            if s > HIGH_SKEWNESS {
                high_skew += 1;
            }
            if s > max_skew {
                max_skew = s;
                worst_skew = if j - i == 1 {
                    vec![a]
                } else {
                    let b = recs[i + 1].1 as usize;
                    vec![a.min(b), a.max(b)]
                };
            }
        }
        i = j;
    }
    let mut roots: Vec<u32> = (0..n as u32)
        .filter(|&c| ok[c as usize])
        .map(|c| dsu.find(c))
        .collect();
    roots.sort_unstable();
    roots.dedup();

    let acos_deg = |c: f64| c.clamp(-1.0, 1.0).acos().to_degrees();
    let non_orthogonality = (nfaces > 0).then(|| NonOrthogonality {
        max: acos_deg(min_cos),
        average: acos_deg(sum_cos / nfaces as f64),
        faces: nfaces,
        severe,
        worst_cells: worst_ortho,
    });
    let skewness = (max_skew > f64::NEG_INFINITY).then_some(Skewness {
        max: max_skew,
        high: high_skew,
        worst_cells: worst_skew,
    });

    SolidQuality {
        dihedral_by_kind,
        non_orthogonality,
        skewness,
        regions: roots.len(),
        volume: volume_identity(mesh, &ok, &boundary),
    }
}

/// `primitiveMeshTools::faceSkewness` (interior, `scale` 0.2) and `boundaryFaceSkewness`
/// (`scale` 0.4, `d` the normal part of `cpf`).
fn skewness(fpts: &[DVec3], fc: DVec3, fa: DVec3, cpf: DVec3, d: DVec3, scale: f64) -> f64 {
    let sv = cpf - (fa.dot(cpf) / (fa.dot(d) + ROOTVSMALL)) * d;
    let sv_hat = sv / (sv.length() + ROOTVSMALL);
    let mut fd = scale * d.length() + ROOTVSMALL;
    for &p in fpts {
        fd = fd.max(sv_hat.dot(p - fc).abs());
    }
    sv.length() / fd
}

fn volume_identity(mesh: &Mesh, ok: &[bool], boundary: &[(u32, u8)]) -> VolumeIdentity {
    let pts = &mesh.points;
    // A common origin near the mesh keeps the shell sums' round-off at the mesh's scale.
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for (i, &good) in ok.iter().enumerate() {
        if good {
            for &v in mesh.cells.nodes(i) {
                lo = lo.min(pts[v as usize]);
                hi = hi.max(pts[v as usize]);
            }
        }
    }
    let o = if lo.x <= hi.x {
        0.5 * (lo + hi)
    } else {
        DVec3::ZERO
    };
    let cells: f64 = (0..mesh.cells.len())
        .into_par_iter()
        .filter(|&i| ok[i])
        .map(|i| {
            let (kind, nodes) = (mesh.cells.kind(i), mesh.cells.nodes(i));
            let c = nodes.iter().map(|&v| pts[v as usize]).sum::<DVec3>() / nodes.len() as f64;
            centred_volume(
                (0..kind.faces().len()).map(|l| face_points(kind, nodes, pts, l)),
                c,
            )
        })
        .collect::<Vec<f64>>()
        .iter()
        .sum();

    // Shells: boundary faces connected through shared edges.
    let verts = |f: &(u32, u8)| -> Vec<u32> {
        let nodes = mesh.cells.nodes(f.0 as usize);
        mesh.cells.kind(f.0 as usize).faces()[f.1 as usize]
            .iter()
            .map(|&k| nodes[k])
            .collect()
    };
    let mut edges: Vec<(u64, u32)> = Vec::new();
    for (fi, f) in boundary.iter().enumerate() {
        let vs = verts(f);
        for k in 0..vs.len() {
            let (a, b) = (vs[k], vs[(k + 1) % vs.len()]);
            edges.push(((a.min(b) as u64) << 32 | a.max(b) as u64, fi as u32));
        }
    }
    edges.par_sort_unstable();
    let mut dsu = Dsu::new(boundary.len());
    for w in edges.windows(2) {
        if w[0].0 == w[1].0 {
            dsu.union(w[0].1, w[1].1);
        }
    }
    let mut shell_of: Vec<(u32, usize)> = (0..boundary.len())
        .map(|f| (dsu.find(f as u32), f))
        .collect();
    shell_of.sort_unstable();
    let (mut outer, mut bodies, mut outer_shells, mut body_shells) = (0.0, 0.0, 0, 0);
    let mut k = 0;
    while k < shell_of.len() {
        let root = shell_of[k].0;
        let mut v = 0.0;
        while k < shell_of.len() && shell_of[k].0 == root {
            let f = &boundary[shell_of[k].1];
            let fp: Vec<DVec3> = verts(f).iter().map(|&x| pts[x as usize]).collect();
            v += face_flux(&fp, o);
            k += 1;
        }
        if v >= 0.0 {
            outer += v;
            outer_shells += 1;
        } else {
            bodies -= v;
            body_shells += 1;
        }
    }
    let enclosed = outer - bodies;
    let relative_difference = if cells == 0.0 && enclosed == 0.0 {
        0.0
    } else {
        (cells - enclosed).abs() / cells.abs().max(enclosed.abs())
    };
    VolumeIdentity {
        cells,
        outer,
        bodies,
        outer_shells,
        body_shells,
        relative_difference,
    }
}

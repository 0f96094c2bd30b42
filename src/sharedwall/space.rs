//! Shared walls in 3D: wall surfaces.
//!
//! [`find`] compares the overset's boundary faces (fringe and walls, quads split on the 0–2
//! diagonal) with the background mesh's wall faces through a closest-primitive index (CGAL
//! AABB tree): an overset face whose vertices and centroid all lie within the tolerance of
//! the background's walls, and which runs along them (normals within 30°), is on a shared
//! wall; the background wall faces whose centroid lies within the tolerance of those are its
//! other discretization. A face running along a wall a little further than the tolerance
//! (up to three times it) means the two discretizations of one wall are further apart than
//! the tolerance allows: refused, with the largest distance and where.
//!
//! When the overset wins, the hole cutting takes [`SharedCut3`]'s fields, as in 2D: the
//! overset's shared faces are its wall, its fringe distance is to the rest of its outer
//! shell, and the background's distance is to its walls minus the shared part, so region D
//! reaches the shared wall and continues into the body; the blanking then treats the
//! overset's shared faces as wall ([`Topo3::share_walls`]) and lets the background's cells
//! on and beside its shared faces go.
//!
//! [`zipper`] runs after the blanking: the overset's kept shared faces are the winner's
//! wall; every background wall face overlapping it (in a projection on the plane normal to
//! the kept wall's mean normal) is degenerated, its cell must be gone; the strip between the
//! two hems (the boundary of the kept wall and that of the degenerated faces) is one
//! constrained Delaunay triangulation of the projected hems, with no new point, so every
//! zipper vertex is a wall vertex of one of the two meshes and the zipper is conformal with
//! both hems. The zipper triangles are hull faces of no kept cell (TetGen keeps them) and
//! output wall.

use glam::{DVec2, DVec3};
use serde::Serialize;

use super::{local_tolerance, SharedCut, SharedWallOptions, Sides, Tally, Winner};
use crate::distance::signed3::InsideTest;
use crate::gapfill::fill3::SharedFill3;
use crate::geometry::{FastMap, FastSet};
use crate::holecut::blank3::{BoundaryFace3, Topo3};
use crate::holecut::Blanked;
use crate::kernels::{Backend, Cdt2Input, Closest, ClosestPrimitiveIndex, CrossingPolicy};
use crate::mesh::{CellKind, NO_MARKER};
use crate::{Error, Result};

/// Two faces run along each other when their normals are within this angle (degrees).
const ALONG_DEG: f64 = 30.0;

/// Neighbouring wall faces turning by more than this (degrees) meet at a feature edge, not a
/// curvature.
const FEATURE_DEG: f64 = 30.0;

/// A background wall vertex closer to the kept wall's hem than this fraction of its face's
/// mean edge degenerates its faces.
const CLOSE_FRACTION: f64 = 0.3;

/// The zipper's projection plane must see every face of the strip and of the kept wall
/// within this angle of its normal (degrees), or the projection could fold.
const MAX_TILT_DEG: f64 = 75.0;

/// What the shared-wall stage found and did in one 3D step (the merge report's entry).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SharedWallReport3 {
    pub background: String,
    pub overset: String,
    pub winner: String,
    pub background_priority: i64,
    pub overset_priority: i64,
    /// Area of the background's wall found shared, and of the overset's.
    pub background_area: f64,
    pub overset_area: f64,
    pub background_faces: usize,
    pub overset_faces: usize,
    /// The tolerance used: the given one, or the smallest and largest local default.
    pub tolerance_min: f64,
    pub tolerance_max: f64,
    pub tolerance_given: bool,
    /// Largest distance between the two discretizations (a probe of either to the other's
    /// faces) and where.
    pub max_distance: f64,
    pub max_distance_at: [f64; 3],
    /// The winner's wall kept in the output, the loser's wall degenerated (removed), and the
    /// zipper triangles joining the hems (area and count).
    pub kept_area: f64,
    pub degenerated_area: f64,
    pub zipper_area: f64,
    pub zipper_triangles: usize,
    /// Smallest angle of the zipper triangles (degrees; 90 when there are none).
    pub zipper_min_angle_deg: f64,
    /// Stage times (seconds): finding the shared wall, the zipper (last one built).
    pub find_seconds: f64,
    pub zipper_seconds: f64,
}

/// A shared wall between a step's background mesh and its overset (both as placed).
#[derive(Debug, Clone)]
pub struct SharedWall3 {
    pub winner: Winner,
    /// Overset boundary faces on the background's walls.
    pub overset: Vec<BoundaryFace3>,
    /// Background wall faces under the overset's shared faces.
    pub background: Vec<BoundaryFace3>,
    /// Background wall faces touching the overset's shared faces or next to those: where the
    /// background may give way (their cells lose the wall-cell protection) and where the
    /// zipper looks for faces to degenerate.
    pub background_near: Vec<BoundaryFace3>,
    pub report: SharedWallReport3,
}

impl SharedWall3 {
    /// The cells of [`SharedWall3::background_near`], sorted.
    pub fn unprotect(&self) -> Vec<usize> {
        let mut c: Vec<usize> = self.background_near.iter().map(|f| f.cell).collect();
        c.sort_unstable();
        c.dedup();
        c
    }

    /// The overset's shared face slots.
    pub fn overset_slots(&self) -> Vec<usize> {
        self.overset.iter().map(|f| f.slot).collect()
    }
}

/// A face's triangles (quads on the 0–2 diagonal).
fn face_tris(f: &[u32]) -> Vec<[u32; 3]> {
    if f.len() == 4 {
        vec![[f[0], f[1], f[2]], [f[0], f[2], f[3]]]
    } else {
        vec![[f[0], f[1], f[2]]]
    }
}

/// Area vector (normal × area, right-hand rule on the face's order), centroid, mean edge.
fn face_geom(p: &[DVec3], f: &[u32]) -> (DVec3, DVec3, f64) {
    let mut n = DVec3::ZERO;
    for t in face_tris(f) {
        let [a, b, c] = t.map(|v| p[v as usize]);
        n += 0.5 * (b - a).cross(c - a);
    }
    let c = f.iter().map(|&v| p[v as usize]).sum::<DVec3>() / f.len() as f64;
    let h = (0..f.len())
        .map(|k| (p[f[(k + 1) % f.len()] as usize] - p[f[k] as usize]).length())
        .sum::<f64>()
        / f.len() as f64;
    (n, c, h)
}

/// Area of a face: its triangles' areas (quads split on the 0–2 diagonal, as everywhere).
fn face_area(p: &[DVec3], f: &[u32]) -> f64 {
    face_tris(f)
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| p[v as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum()
}

/// Closest-primitive queries on triangles of one mesh, each triangle naming its face.
struct Triangles {
    index: Box<dyn ClosestPrimitiveIndex>,
    face: Vec<usize>,
}

impl Triangles {
    fn new(p: &[DVec3], faces: &[&[u32]], backend: Backend) -> Result<Option<Triangles>> {
        let mut tris = Vec::new();
        let mut face = Vec::new();
        for (i, f) in faces.iter().enumerate() {
            for t in face_tris(f) {
                tris.push(t);
                face.push(i);
            }
        }
        if tris.is_empty() {
            return Ok(None);
        }
        let index = backend.closest_primitive()?.triangles_3d(p, &tris)?;
        Ok(Some(Triangles { index, face }))
    }

    fn closest(&self, q: &[DVec3]) -> Result<Vec<Closest>> {
        let mut out = vec![
            Closest {
                point: DVec3::ZERO,
                primitive: 0,
                distance: 0.0,
            };
            q.len()
        ];
        self.index.closest(q, &mut out)?;
        Ok(out)
    }

    fn distances(&self, q: &[DVec3]) -> Result<Vec<f64>> {
        Ok(self.closest(q)?.iter().map(|c| c.distance).collect())
    }
}

/// Radius of the smallest circle around a face's vertices, near enough: a triangle's
/// circumradius (for an obtuse one, half its longest edge), a quad's half longer diagonal.
fn face_radius(p: &[DVec3], f: &[u32]) -> f64 {
    let q: Vec<DVec3> = f.iter().map(|&v| p[v as usize]).collect();
    if q.len() == 4 {
        return 0.5 * (q[2] - q[0]).length().max((q[3] - q[1]).length());
    }
    let (a, b, c) = (
        (q[1] - q[2]).length(),
        (q[2] - q[0]).length(),
        (q[0] - q[1]).length(),
    );
    let longest = a.max(b).max(c);
    let area2 = (q[1] - q[0]).cross(q[2] - q[0]).length();
    let obtuse = 2.0 * longest * longest > a * a + b * b + c * c;
    if obtuse || area2 <= f64::MIN_POSITIVE {
        0.5 * longest
    } else {
        a * b * c / (2.0 * area2)
    }
}

/// Per face of `faces`: the sagitta of the wall over it, ρ²κ/2 with ρ the face's radius
/// ([`face_radius`]) and κ the largest curvature towards an edge neighbour turning by less
/// than [`FEATURE_DEG`] (the normals' turn over the distance of the centroids). A point of a
/// surface of curvature κ through a face's vertices lies that far from the face at most
/// (h²/(8R) for a chord h = 2ρ of a circle of radius R = 1/κ, as in 2D).
fn sagittas(p: &[DVec3], faces: &[&[u32]]) -> Vec<f64> {
    let geom: Vec<(DVec3, DVec3, f64)> = faces.iter().map(|f| face_geom(p, f)).collect();
    let mut edge: FastMap<(u32, u32), Vec<usize>> = FastMap::default();
    for (i, f) in faces.iter().enumerate() {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            edge.entry((a.min(b), a.max(b))).or_default().push(i);
        }
    }
    let feature = FEATURE_DEG.to_radians();
    faces
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let n = geom[i].0.normalize_or_zero();
            let mut kappa: f64 = 0.0;
            for k in 0..f.len() {
                let (a, b) = (f[k], f[(k + 1) % f.len()]);
                for &j in &edge[&(a.min(b), a.max(b))] {
                    let d = (geom[j].1 - geom[i].1).length();
                    if j != i && d > 0.0 {
                        let t = n.angle_between(geom[j].0.normalize_or_zero());
                        if t <= feature {
                            kappa = kappa.max(t / d);
                        }
                    }
                }
            }
            let rho = face_radius(p, f);
            0.5 * rho * rho * kappa
        })
        .collect()
}

/// Probes of a face: its vertices and centroid (last).
fn probes(p: &[DVec3], f: &[u32]) -> Vec<DVec3> {
    let mut q: Vec<DVec3> = f.iter().map(|&v| p[v as usize]).collect();
    q.push(q.iter().sum::<DVec3>() / f.len() as f64);
    q
}

/// Finds the shared wall between the background `tb` (walls: its inner shells) and the
/// overset `to` (any boundary face), both as placed. None when they share no wall.
///
/// Errors: an overset face running along a background wall further than the tolerance from
/// it (up to three times the tolerance): the discretizations of a shared wall are too far
/// apart (the largest distance found and where are named).
pub fn find(
    tb: &Topo3,
    to: &Topo3,
    opts: &SharedWallOptions,
    sides: &Sides,
    backend: Backend,
) -> Result<Option<SharedWall3>> {
    let clock = std::time::Instant::now();
    let (bg, ov) = (tb.mesh(), to.mesh());
    let (bp, op) = (&bg.points, &ov.points);
    let walls: Vec<BoundaryFace3> = tb.boundary_faces().into_iter().filter(|f| f.wall).collect();
    let wall_nodes: Vec<&[u32]> = walls.iter().map(|f| f.nodes.as_slice()).collect();
    let Some(bg_walls) = Triangles::new(bp, &wall_nodes, backend)? else {
        return Ok(None);
    };
    let bg_geom: Vec<(DVec3, DVec3, f64)> = wall_nodes.iter().map(|f| face_geom(bp, f)).collect();
    let bg_sag = sagittas(bp, &wall_nodes);
    let ov_faces = to.boundary_faces();
    let ov_nodes: Vec<&[u32]> = ov_faces.iter().map(|f| f.nodes.as_slice()).collect();
    let ov_geom: Vec<(DVec3, DVec3, f64)> = ov_nodes.iter().map(|f| face_geom(op, f)).collect();
    let ov_sag = sagittas(op, &ov_nodes);
    let mut q = Vec::new();
    let mut first = Vec::with_capacity(ov_nodes.len() + 1);
    for f in &ov_nodes {
        first.push(q.len());
        q.extend(probes(op, f));
    }
    first.push(q.len());
    let near = bg_walls.closest(&q)?;
    let cos_along = ALONG_DEG.to_radians().cos();
    let mut shared_ov = Vec::new();
    let mut tally = Tally::new(DVec3::ZERO);
    for (k, f) in ov_nodes.iter().enumerate() {
        let c = &near[first[k]..first[k + 1]];
        let (d, at) = c
            .iter()
            .zip(probes(op, f))
            .map(|(c, p)| (c.distance, p))
            .fold((0.0, DVec3::ZERO), |m, x| if x.0 > m.0 { x } else { m });
        let j = bg_walls.face[c[c.len() - 1].primitive as usize];
        let (no, nb) = (
            ov_geom[k].0.normalize_or_zero(),
            bg_geom[j].0.normalize_or_zero(),
        );
        if no.dot(nb).abs() < cos_along {
            continue;
        }
        let tol = opts.tolerance.unwrap_or_else(|| {
            local_tolerance(ov_geom[k].2.max(bg_geom[j].2), ov_sag[k].max(bg_sag[j]))
        });
        if tally.add(d, at, tol) {
            shared_ov.push(k);
        }
    }
    tally.refuse_too_far(sides, |p: DVec3| p.to_array().to_vec(), "surface")?;
    if shared_ov.is_empty() {
        return Ok(None);
    }
    // The background's side: its wall faces whose centroid lies within the tolerance of the
    // overset's shared faces; those touching them (any probe within) and their neighbours are
    // where the background may give way.
    let shared_nodes: Vec<&[u32]> = shared_ov.iter().map(|&k| ov_nodes[k]).collect();
    let ov_shared =
        Triangles::new(op, &shared_nodes, backend)?.expect("shared faces are not empty");
    let mut q = Vec::new();
    let mut first = Vec::with_capacity(wall_nodes.len() + 1);
    for f in &wall_nodes {
        first.push(q.len());
        q.extend(probes(bp, f));
    }
    first.push(q.len());
    let near = ov_shared.closest(&q)?;
    let mut shared_bg = Vec::new();
    let mut touching: FastSet<u32> = FastSet::default();
    for (k, f) in wall_nodes.iter().enumerate() {
        let c = &near[first[k]..first[k + 1]];
        let j = shared_ov[ov_shared.face[c[c.len() - 1].primitive as usize]];
        let tol = opts.tolerance.unwrap_or_else(|| {
            local_tolerance(bg_geom[k].2.max(ov_geom[j].2), bg_sag[k].max(ov_sag[j]))
        });
        let pr = probes(bp, f);
        if c.iter().any(|c| c.distance <= tol) {
            touching.extend(f.iter().copied());
        }
        if c[c.len() - 1].distance <= tol {
            shared_bg.push(k);
            // A partly covered face's far vertices are off the overset's wall, not a
            // distance between the discretizations: only probes whose closest point is
            // straight under them (not on the shared part's rim) count.
            for (c, p) in c.iter().zip(pr) {
                let j = shared_ov[ov_shared.face[c.primitive as usize]];
                let n = ov_geom[j].0.normalize_or_zero();
                let under = (p - c.point).normalize_or_zero().dot(n).abs() >= cos_along;
                if under && c.distance <= tol {
                    tally.farther(c.distance, p);
                }
            }
        }
    }
    if shared_bg.is_empty() {
        return Ok(None);
    }
    let near_faces: Vec<BoundaryFace3> = walls
        .iter()
        .filter(|f| f.nodes.iter().any(|v| touching.contains(v)))
        .cloned()
        .collect();
    let (bg_owner, bg_priority) = (sides.owner)(walls[shared_bg[0]].cell);
    let winner = if sides.overset_priority > bg_priority {
        Winner::Overset
    } else {
        Winner::Background
    };
    let area = |p: &[DVec3], fs: &[&[u32]]| fs.iter().map(|f| face_area(p, f)).sum();
    let bg_shared_nodes: Vec<&[u32]> = shared_bg.iter().map(|&k| wall_nodes[k]).collect();
    let report = SharedWallReport3 {
        background: bg_owner.clone(),
        overset: sides.overset.to_string(),
        winner: match winner {
            Winner::Overset => sides.overset.to_string(),
            Winner::Background => bg_owner,
        },
        background_priority: bg_priority,
        overset_priority: sides.overset_priority,
        background_area: area(bp, &bg_shared_nodes),
        overset_area: area(op, &shared_nodes),
        background_faces: shared_bg.len(),
        overset_faces: shared_ov.len(),
        tolerance_min: tally.tol_range[0],
        tolerance_max: tally.tol_range[1],
        tolerance_given: opts.tolerance.is_some(),
        max_distance: tally.max_d.0,
        max_distance_at: tally.max_d.1.to_array(),
        kept_area: 0.0,
        degenerated_area: 0.0,
        zipper_area: 0.0,
        zipper_triangles: 0,
        zipper_min_angle_deg: 90.0,
        find_seconds: clock.elapsed().as_secs_f64(),
        zipper_seconds: 0.0,
    };
    Ok(Some(SharedWall3 {
        winner,
        overset: shared_ov.iter().map(|&k| ov_faces[k].clone()).collect(),
        background: shared_bg.iter().map(|&k| walls[k].clone()).collect(),
        background_near: near_faces,
        report,
    }))
}

/// The hole cutting's fields on the overset's octree nodes when the overset wins a shared
/// wall (see the module doc; the fields are combined as in 2D, [`SharedCut`]).
pub type SharedCut3 = SharedCut;

impl SharedCut {
    /// The fields at the overset's octree nodes `world` (placed), from its own signed
    /// distances there, for the shared wall `shared` of `tb` and `to` (placed).
    pub fn new_on_octree(
        shared: &SharedWall3,
        tb: &Topo3,
        to: &Topo3,
        world: &[DVec3],
        own_distance: &[f64],
        own_outer: &[f64],
        backend: Backend,
    ) -> Result<SharedCut> {
        let (bp, op) = (&tb.mesh().points, &to.mesh().points);
        let ov_set: FastSet<usize> = shared.overset.iter().map(|f| f.slot).collect();
        let bg_set: FastSet<usize> = shared.background.iter().map(|f| f.slot).collect();
        let ov_faces = to.boundary_faces();
        let fringe: Vec<&[u32]> = ov_faces
            .iter()
            .filter(|f| !f.wall && !ov_set.contains(&f.slot))
            .map(|f| f.nodes.as_slice())
            .collect();
        let bg_walls: Vec<BoundaryFace3> =
            tb.boundary_faces().into_iter().filter(|f| f.wall).collect();
        let rest: Vec<&[u32]> = bg_walls
            .iter()
            .filter(|f| !bg_set.contains(&f.slot))
            .map(|f| f.nodes.as_slice())
            .collect();
        let all_walls: Vec<[u32; 3]> = bg_walls.iter().flat_map(|f| face_tris(&f.nodes)).collect();
        let body = InsideTest::new(bp, &all_walls).map_err(Error::InvalidMesh)?;
        let in_body = body.contains_many(world);
        let dist = |p: &[DVec3], faces: &[&[u32]]| -> Result<Vec<f64>> {
            match Triangles::new(p, faces, backend)? {
                Some(t) => t.distances(world),
                None => Ok(vec![f64::INFINITY; world.len()]),
            }
        };
        let shared_nodes: Vec<&[u32]> = shared.overset.iter().map(|f| f.nodes.as_slice()).collect();
        let to_shared = dist(op, &shared_nodes)?;
        let to_fringe = dist(op, &fringe)?;
        let rest = dist(bp, &rest)?;
        Ok(SharedCut::combine(
            own_distance,
            own_outer,
            in_body,
            &to_shared,
            &to_fringe,
            rest,
            2.0 * shared.report.tolerance_max,
        ))
    }
}

/// The zipper of one blanking ([`zipper`]).
#[derive(Debug, Clone, Default)]
pub struct Zipper3 {
    /// What the fill changes: the dropped faces and the zipper triangles.
    pub fill: SharedFill3,
    /// Background cells still kept on a degenerated face: the blanking must remove them
    /// before the fill.
    pub must_remove: Vec<u32>,
    pub kept_area: f64,
    pub degenerated_area: f64,
    pub zipper_area: f64,
    pub zipper_min_angle_deg: f64,
    /// Faces of the pieces, for the debug dump (placed coordinates): the winner's kept
    /// shared faces, the loser's degenerated faces, the zipper triangles.
    pub kept: Vec<[DVec3; 3]>,
    pub degenerated: Vec<[DVec3; 3]>,
    pub triangles: Vec<[DVec3; 3]>,
    /// Wall-clock seconds of building it.
    pub seconds: f64,
}

/// Smallest angle of a triangle in space (radians).
fn min_angle3(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let ang = |p: DVec3, q: DVec3, r: DVec3| (q - p).angle_between(r - p);
    ang(a, b, c).min(ang(b, c, a)).min(ang(c, a, b))
}

/// Boundary edges of a set of faces (edges in exactly one of them).
fn hem(faces: &[&[u32]]) -> Vec<[u32; 2]> {
    let mut count: FastMap<(u32, u32), (u32, [u32; 2])> = FastMap::default();
    for f in faces {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            count.entry((a.min(b), a.max(b))).or_insert((0, [a, b])).0 += 1;
        }
    }
    let mut out: Vec<[u32; 2]> = count
        .into_values()
        .filter(|(n, _)| *n == 1)
        .map(|(_, e)| e)
        .collect();
    out.sort_unstable();
    out
}

fn orient2(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    (b - a).perp_dot(c - a)
}

/// `p` inside or on the triangle, up to `eps` (a length).
fn in_triangle(p: DVec2, t: [DVec2; 3], eps: f64) -> bool {
    let area = orient2(t[0], t[1], t[2]);
    if area.abs() <= f64::MIN_POSITIVE {
        return false;
    }
    let s = area.signum();
    (0..3).all(|k| {
        let (a, b) = (t[k], t[(k + 1) % 3]);
        s * orient2(a, b, p) >= -eps * (b - a).length()
    })
}

/// The segments ab and cd cross at a point interior to both.
fn segments_cross(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let (o1, o2) = (orient2(a, b, c), orient2(a, b, d));
    let (o3, o4) = (orient2(c, d, a), orient2(c, d, b));
    o1 * o2 < 0.0 && o3 * o4 < 0.0
}

/// The zipper after blanking, when the overset wins (module doc). `keep` flags are those of
/// `blanked`.
///
/// Errors: the overset keeps none of its shared wall; the wall turns too much under the
/// strip for one planar projection; the two hems cross; the triangulation needed new points.
pub fn zipper(
    tb: &Topo3,
    to: &Topo3,
    blanked: &Blanked,
    shared: &SharedWall3,
    backend: Backend,
) -> Result<Zipper3> {
    let clock = std::time::Instant::now();
    let (bg, ov) = (tb.mesh(), to.mesh());
    let (bp, op) = (&bg.points, &ov.points);
    let nb = bp.len() as u32;
    let unsupported = |msg: String| Error::Unsupported(format!("shared wall (3D zipper): {msg}"));
    let kept: Vec<&BoundaryFace3> = shared
        .overset
        .iter()
        .filter(|f| blanked.overset.keep[f.cell])
        .collect();
    if kept.is_empty() {
        return Err(unsupported(
            "the overset keeps none of its shared wall (is its fringe margin wider than the \
             block?)"
                .into(),
        ));
    }
    let kept_nodes: Vec<&[u32]> = kept.iter().map(|f| f.nodes.as_slice()).collect();
    // Projection plane: normal into the fluid (faces run out of their cells, into the body).
    let mut normal = DVec3::ZERO;
    let mut centre = DVec3::ZERO;
    let mut kept_area = 0.0;
    let mut weight = 0.0;
    for f in &kept_nodes {
        let (n, c, _) = face_geom(op, f);
        normal -= n;
        centre += c * n.length();
        weight += n.length();
        kept_area += face_area(op, f);
    }
    let n = normal.normalize_or_zero();
    centre /= weight.max(f64::MIN_POSITIVE);
    let u = n.any_orthonormal_vector();
    let v = n.cross(u);
    let proj = |p: DVec3| DVec2::new((p - centre).dot(u), (p - centre).dot(v));
    let min_cos = MAX_TILT_DEG.to_radians().cos();
    let tilted = |p: &[DVec3], f: &[u32]| -(face_geom(p, f).0.normalize_or_zero().dot(n)) < min_cos;
    if let Some(f) = kept_nodes.iter().find(|f| tilted(op, f)) {
        let c = face_geom(op, f).1;
        return Err(unsupported(format!(
            "the overset's kept shared wall turns by more than {MAX_TILT_DEG}° from its mean \
             normal at ({:.6}, {:.6}, {:.6}): one planar projection cannot zip it",
            c.x, c.y, c.z
        )));
    }
    // The kept wall in the plane: its triangles and its hem.
    let kept_tris: Vec<[DVec2; 3]> = kept_nodes
        .iter()
        .flat_map(|f| face_tris(f))
        .map(|t| t.map(|i| proj(op[i as usize])))
        .collect();
    let ov_hem = hem(&kept_nodes);
    let ov_hem2: Vec<[DVec2; 2]> = ov_hem
        .iter()
        .map(|e| e.map(|i| proj(op[i as usize])))
        .collect();
    let scale = kept_area.sqrt();
    let eps = 1e-9 * scale;
    // Degenerated: every near background wall face overlapping the kept wall in the plane.
    let overlaps = |f: &[u32]| -> bool {
        let fp: Vec<DVec2> = f.iter().map(|&i| proj(bp[i as usize])).collect();
        let ft: Vec<[DVec2; 3]> = face_tris(f)
            .iter()
            .map(|t| t.map(|i| proj(bp[i as usize])))
            .collect();
        let (lo, hi) = fp
            .iter()
            .fold((DVec2::INFINITY, DVec2::NEG_INFINITY), |(l, h), &p| {
                (l.min(p), h.max(p))
            });
        let boxed = |t: &[DVec2]| {
            t.iter()
                .any(|p| p.cmpge(lo - eps).all() && p.cmple(hi + eps).all())
        };
        fp.iter()
            .any(|&p| kept_tris.iter().any(|t| in_triangle(p, *t, eps)))
            || ov_hem2
                .iter()
                .filter(|e| boxed(&e[..]))
                .any(|e| ft.iter().any(|t| in_triangle(e[0], *t, eps)))
            || (0..fp.len()).any(|k| {
                let (a, b) = (fp[k], fp[(k + 1) % fp.len()]);
                ov_hem2.iter().any(|e| segments_cross(a, b, e[0], e[1]))
            })
    };
    // A background vertex much closer to the kept wall's hem than its face's size would make
    // a sliver of the zipper: its faces are degenerated too (the 2D zipper skips such a
    // point likewise).
    let hem_distance = |p: DVec2| {
        ov_hem2
            .iter()
            .map(|e| {
                let d = e[1] - e[0];
                let t =
                    ((p - e[0]).dot(d) / d.length_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
                (e[0] + t * d - p).length()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let too_close = |f: &[u32]| {
        let h = face_geom(bp, f).2;
        f.iter()
            .any(|&i| hem_distance(proj(bp[i as usize])) < CLOSE_FRACTION * h)
    };
    let degen: Vec<&BoundaryFace3> = shared
        .background_near
        .iter()
        .filter(|f| overlaps(&f.nodes) || too_close(&f.nodes))
        .collect();
    let degen_nodes: Vec<&[u32]> = degen.iter().map(|f| f.nodes.as_slice()).collect();
    let mut must_remove: Vec<u32> = degen
        .iter()
        .filter(|f| blanked.background.keep[f.cell])
        .map(|f| f.cell as u32)
        .collect();
    must_remove.sort_unstable();
    must_remove.dedup();
    if let Some(f) = degen_nodes.iter().find(|f| tilted(bp, f)) {
        let c = face_geom(bp, f).1;
        return Err(unsupported(format!(
            "the background's wall under the zipper turns by more than {MAX_TILT_DEG}° from \
             the kept wall's mean normal at ({:.6}, {:.6}, {:.6})",
            c.x, c.y, c.z
        )));
    }
    let bg_hem = hem(&degen_nodes);
    // One constrained Delaunay triangulation of both hems: the strip is the region between
    // the degenerated faces' outer hem and the kept wall's hem (odd nesting).
    let mut ids: Vec<u32> = Vec::new();
    let mut local: FastMap<u32, u32> = FastMap::default();
    let mut pts2: Vec<DVec2> = Vec::new();
    let mut add = |g: u32, p: DVec3, ids: &mut Vec<u32>, pts2: &mut Vec<DVec2>| -> u32 {
        *local.entry(g).or_insert_with(|| {
            ids.push(g);
            pts2.push(proj(p));
            (ids.len() - 1) as u32
        })
    };
    let mut segs: Vec<[u32; 2]> = Vec::new();
    for e in &bg_hem {
        segs.push(e.map(|i| add(i, bp[i as usize], &mut ids, &mut pts2)));
    }
    for e in &ov_hem {
        segs.push(e.map(|i| add(i + nb, op[i as usize], &mut ids, &mut pts2)));
    }
    let cdt = backend.constrained_triangulator()?;
    let out = cdt
        .triangulate(&Cdt2Input {
            points: &pts2,
            segments: &segs,
            crossing: CrossingPolicy::Reject,
            inside_only: true,
            refinement: None,
        })
        .map_err(|e| {
            unsupported(format!(
                "the two hems cannot be triangulated in the plane of the kept wall ({e}): \
                 they cross or touch"
            ))
        })?;
    if out.points.len() != pts2.len() {
        return Err(unsupported(format!(
            "the triangulation of the hems needed {} new points (the hems cross)",
            out.points.len() - pts2.len()
        )));
    }
    let at = |g: u32| {
        if g < nb {
            bp[g as usize]
        } else {
            op[(g - nb) as usize]
        }
    };
    let zip: Vec<[u32; 3]> = out
        .triangles
        .iter()
        .map(|t| t.map(|i| ids[i as usize]))
        .collect();
    // Conformal with both hems: each hem edge in exactly one zipper triangle.
    let mut uses: FastMap<(u32, u32), u32> = FastMap::default();
    for t in &zip {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *uses.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let hem_edges = bg_hem
        .iter()
        .copied()
        .chain(ov_hem.iter().map(|e| e.map(|i| i + nb)));
    for e in hem_edges {
        let k = (e[0].min(e[1]), e[0].max(e[1]));
        if uses.get(&k) != Some(&1) {
            let p = at(e[0]);
            return Err(unsupported(format!(
                "the zipper is not conformal with the hem edge at ({:.6}, {:.6}, {:.6})",
                p.x, p.y, p.z
            )));
        }
    }
    let tri3 = |t: &[u32; 3]| t.map(at);
    let zipper_area = zip
        .iter()
        .map(|t| {
            let [a, b, c] = tri3(t);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    let zipper_min_angle_deg = zip
        .iter()
        .map(|t| {
            let [a, b, c] = tri3(t);
            min_angle3(a, b, c).to_degrees()
        })
        .fold(90.0, f64::min);
    let marker = {
        let key = |f: &[u32]| {
            let mut k = f.to_vec();
            k.sort_unstable();
            k
        };
        let want: Option<Vec<u32>> = degen_nodes.first().map(|f| key(f));
        bg.boundary
            .iter()
            .zip(&bg.boundary_marker)
            .find(|((_, f), _)| Some(key(f)) == want)
            .map_or(NO_MARKER, |(_, &m)| m)
    };
    let pieces = |p: &[DVec3], fs: &[&[u32]]| -> Vec<[DVec3; 3]> {
        fs.iter()
            .flat_map(|f| face_tris(f))
            .map(|t| t.map(|i| p[i as usize]))
            .collect()
    };
    let degenerated_area = degen_nodes.iter().map(|f| face_area(bp, f)).sum();
    Ok(Zipper3 {
        fill: SharedFill3 {
            drop: [
                degen.iter().map(|f| f.slot).collect(),
                shared.overset.iter().map(|f| f.slot).collect(),
            ],
            zipper: zip.clone(),
            marker,
        },
        must_remove,
        kept_area,
        degenerated_area,
        zipper_area,
        zipper_min_angle_deg,
        kept: pieces(op, &kept_nodes),
        degenerated: pieces(bp, &degen_nodes),
        triangles: zip.iter().map(tri3).collect(),
        seconds: clock.elapsed().as_secs_f64(),
    })
}

/// Background prism columns (boundary layers) standing on the wall near the shared wall
/// that the blanking cut partway: their kept cells, which would leave a layer a few
/// first-cell heights thin beside the zipper, with fill slivers on its top; the driver
/// removes them so the column goes down to the wall and the fill meets the bare wall.
pub fn cut_layer_columns(tb: &Topo3, blanked: &Blanked, shared: &SharedWall3) -> Vec<u32> {
    let m = tb.mesh();
    let keep = &blanked.background.keep;
    let mut out = Vec::new();
    let mut seen: FastSet<usize> = FastSet::default();
    for f in &shared.background_near {
        if m.cells.kind(f.cell) != CellKind::Prism || !seen.insert(f.cell) {
            continue;
        }
        // Up the column: across the prism's triangle that is not the one we came in by.
        let mut column = vec![f.cell];
        let mut from_slot = f.slot;
        let mut c = f.cell;
        loop {
            let kind = m.cells.kind(c);
            let next = kind
                .faces()
                .iter()
                .enumerate()
                .filter(|(_, lf)| lf.len() == 3)
                .map(|(k, _)| tb.face_slot(c, k))
                .find(|&s| s != from_slot);
            let Some(s) = next else { break };
            let Some(o) = tb.across_cell(s) else { break };
            let o = o as usize;
            if m.cells.kind(o) != CellKind::Prism || column.contains(&o) {
                break;
            }
            // The slot of the same face in the next cell.
            let back = (0..m.cells.kind(o).faces().len())
                .map(|k| tb.face_slot(o, k))
                .find(|&t| tb.across_cell(t) == Some(c as u32));
            let Some(back) = back else { break };
            column.push(o);
            from_slot = back;
            c = o;
        }
        let kept = column.iter().filter(|&&c| keep[c]).count();
        if kept > 0 && kept < column.len() {
            out.extend(column.iter().filter(|&&c| keep[c]).map(|&c| c as u32));
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Quads of a cylinder of radius `r` (axis z): `nt` around, `nz` along, height `h` each.
    fn cylinder(r: f64, nt: usize, nz: usize, h: f64) -> (Vec<DVec3>, Vec<Vec<u32>>) {
        let mut p = Vec::new();
        for k in 0..=nz {
            for i in 0..nt {
                let a = std::f64::consts::TAU * i as f64 / nt as f64;
                p.push(DVec3::new(r * a.cos(), r * a.sin(), k as f64 * h));
            }
        }
        let id = |i: usize, k: usize| (k * nt + i % nt) as u32;
        let mut f = Vec::new();
        for k in 0..nz {
            for i in 0..nt {
                f.push(vec![id(i, k), id(i + 1, k), id(i + 1, k + 1), id(i, k + 1)]);
            }
        }
        (p, f)
    }

    #[test]
    fn the_sagitta_bounds_the_cylinder_over_each_face_and_is_of_its_order() {
        let (r, nt) = (0.5, 40);
        let (p, f) = cylinder(r, nt, 6, 0.05);
        let faces: Vec<&[u32]> = f.iter().map(|v| v.as_slice()).collect();
        let sag = sagittas(&p, &faces);
        // The cylinder lies at most r (1 − cos(π/nt)) off a face (its middle, between the
        // two vertical edges).
        let off = r * (1.0 - (std::f64::consts::PI / nt as f64).cos());
        for s in sag {
            assert!(s >= off && s <= 4.0 * off, "sagitta {s} vs {off}");
        }
    }

    #[test]
    fn a_flat_wall_has_no_sagitta_and_a_fold_is_a_feature_not_a_curvature() {
        // Two squares folded by 90° along x = 1: each is flat, the fold a feature.
        let p = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(1.0, 1.0, 1.0),
        ];
        let f: Vec<&[u32]> = vec![&[0, 1, 2, 3], &[1, 4, 5, 2]];
        assert_eq!(sagittas(&p, &f), vec![0.0, 0.0]);
    }

    #[test]
    fn the_hem_of_a_patch_is_its_boundary_and_planar_tests_agree() {
        let (_, f) = cylinder(1.0, 8, 2, 0.1);
        let faces: Vec<&[u32]> = f.iter().map(|v| v.as_slice()).collect();
        // A closed ring of 8 × 2 quads: its hem is the two end circles.
        assert_eq!(hem(&faces).len(), 16);
        let t = [DVec2::ZERO, DVec2::X, DVec2::Y];
        assert!(in_triangle(DVec2::new(0.2, 0.2), t, 0.0));
        assert!(!in_triangle(DVec2::new(0.6, 0.6), t, 0.0));
        assert!(in_triangle(DVec2::new(0.5, 0.5), t, 1e-12));
        assert!(segments_cross(DVec2::ZERO, DVec2::ONE, DVec2::X, DVec2::Y));
        assert!(!segments_cross(DVec2::ZERO, DVec2::X, DVec2::Y, DVec2::ONE));
        // A right triangle's circumradius is half its hypotenuse; a quad's, half its
        // longer diagonal.
        let q = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::new(1.0, 1.0, 0.0)];
        assert!((face_radius(&q, &[0, 1, 2]) - 0.5 * 2f64.sqrt()).abs() < 1e-15);
        assert!((face_radius(&q, &[0, 1, 3, 2]) - 0.5 * 2f64.sqrt()).abs() < 1e-15);
    }
}

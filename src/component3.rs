//! A 3D component ready for hole cutting (thesis §2.2.1.2): the 3D sibling of
//! [`crate::component`]. Boundary shells found in the mesh itself (the outermost is the far
//! field or the overset's fringe, the inner ones are walls), wall piercing by x/y/z rays, an
//! auxiliary octree refined to the pierce spacing along the walls, to the outer shell's cell
//! size along the outer shell and along the bodies' medial surface, and the signed distances
//! to the walls and to the outer shell at its nodes.
//!
//! Everything here is in the component's own frame and depends on nothing but its mesh and
//! the options, so a component is prepared once per session (or read from the prepare
//! cache, [`PreparedData3`]). A rigid motion ([`Motion3`], resolved to a [`Rigid3`]) places
//! it in the merge: every query against it maps the world point into its own frame
//! ([`Placed3`]), and only the blanking and the gap fill see its moved mesh
//! ([`transform_mesh3`]).

use std::sync::Arc;

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::auxgrid::medial3::{medial_targets, MedialOptions3};
use crate::auxgrid::octree::Octree;
use crate::auxgrid::piercing::Spacing;
use crate::auxgrid::piercing3::{pierce3, PiercePoint3};
use crate::auxgrid::GridOptions;
use crate::distance::signed3::signed_distance_on_octree;
use crate::distance::Inside;
use crate::kernels::Backend;
use crate::mesh::shells::{shells, shells_of_faces, Shell};
use crate::mesh::validate::{validate_with_faces, FindingKind};
use crate::mesh::Mesh;
use crate::{Error, Result};

/// A closed boundary surface of a component, as triangles (quads split) over the mesh points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Surface {
    /// Triangles into the component mesh's points, oriented out of the fluid.
    pub triangles: Vec<[u32; 3]>,
    /// Marker names on the shell's boundary elements.
    pub markers: Vec<String>,
    /// Area of the shell.
    pub area: f64,
    /// Median edge length of the shell's faces.
    pub edge_length: f64,
}

/// A 3D component ready for hole cutting.
#[derive(Debug, Clone)]
pub struct Component3 {
    pub name: String,
    pub mesh: Mesh,
    /// The walls: every inner shell, each a body (a background may have none).
    pub walls: Vec<Surface>,
    /// The outer shell: far field (background) or fringe (overset).
    pub outer: Surface,
    /// Wall pierce points (facet ids index the concatenated wall triangles).
    pub pierce: Vec<PiercePoint3>,
    /// Pierce spacing used.
    pub spacing: f64,
    /// The auxiliary octree.
    pub tree: Octree,
    /// Per octree node: signed distance to the walls (negative inside a body; `+∞` when the
    /// component has no walls).
    pub distance: Vec<f64>,
    /// Per octree node: signed distance to the outer shell (positive inside the domain).
    pub outer_distance: Vec<f64>,
    /// How many refinement targets came from the medial surface.
    pub medial_targets: usize,
    /// The face matching of the prepare's validation (per face slot the cell across it,
    /// see `mesh::validate::MatchedFaces`), for the step's face topology; connectivity
    /// only, so it holds wherever the component is moved. None when read from the cache.
    pub face_across: Option<Arc<Vec<u32>>>,
}

impl Component3 {
    /// Checks the mesh and finds its shells (outer, walls), with the face matching the
    /// validation made. Errors name the component: not 3D, an invalid mesh (the first
    /// `validate` finding: an inverted cell, a non-manifold face, ...), an open or
    /// non-manifold boundary shell.
    #[allow(clippy::type_complexity)]
    fn boundaries(
        mesh: Mesh,
        name: &str,
    ) -> Result<(Mesh, Surface, Vec<Surface>, Option<Vec<u32>>)> {
        let bad = |msg: String| Error::Component {
            component: name.to_string(),
            msg,
        };
        if mesh.dim != 3 {
            return Err(bad(format!(
                "is a {}D mesh; the 3D merge needs 3D meshes",
                mesh.dim
            )));
        }
        mesh.check_consistency().map_err(bad)?;
        if mesh.cells.is_empty() {
            return Err(bad("has no cells".into()));
        }
        let (report, faces) = validate_with_faces(&mesh, true);
        if let Some(f) = report.of_kind(FindingKind::Inverted).next() {
            return Err(bad(format!("has an inverted cell: {}", f.message)));
        }
        if let Some(f) = report.findings.first() {
            return Err(bad(format!(
                "is not a valid mesh ({:?}): {}",
                f.kind, f.message
            )));
        }
        // Validation matched the faces already; a clean report comes with its boundary.
        let found = match &faces {
            Some(f) => shells_of_faces(&mesh, &f.boundary),
            None => shells(&mesh),
        }
        .map_err(|e| bad(format!("boundary: {e}")))?;
        let mut outer = None;
        let mut walls = Vec::new();
        for s in &found {
            let surface = surface_of(&mesh, s);
            if s.outer {
                outer = Some(surface);
            } else {
                walls.push(surface);
            }
        }
        let outer = outer.ok_or_else(|| bad("has no outer boundary shell".into()))?;
        Ok((mesh, outer, walls, faces.map(|f| f.across)))
    }

    /// Shells, pierce points, octree and distances (items 1–4 of thesis §2.1, in 3D).
    pub fn prepare(
        mesh: Mesh,
        name: &str,
        opts: &GridOptions,
        backend: Backend,
    ) -> Result<Component3> {
        let (mesh, outer, walls, across) = Self::boundaries(mesh, name)?;
        let bad = |msg: String| Error::Component {
            component: name.to_string(),
            msg,
        };
        let wall_tris: Vec<[u32; 3]> = walls.iter().flat_map(|w| w.triangles.clone()).collect();
        let spacing = |rule: Spacing, surfaces: &[&Surface]| -> f64 {
            match rule {
                Spacing::Fixed(h) => h,
                // Per-shell medians; the finest shell sets the spacing, as in 2D.
                Spacing::Median | Spacing::Min => surfaces
                    .iter()
                    .map(|s| s.edge_length)
                    .fold(f64::INFINITY, f64::min),
            }
        };
        let h_outer = spacing(opts.outer_spacing, &[&outer]);
        let h = if walls.is_empty() {
            h_outer
        } else {
            spacing(opts.wall_spacing, &walls.iter().collect::<Vec<_>>())
        };
        if !(h.is_finite() && h > 0.0 && h_outer.is_finite() && h_outer > 0.0) {
            return Err(bad(format!(
                "cannot choose an auxiliary-grid spacing (wall {h}, outer {h_outer})"
            )));
        }
        let points = &mesh.points;
        let pierce = if wall_tris.is_empty() {
            Vec::new()
        } else {
            pierce3(points, &wall_tris, h).map_err(|e| bad(format!("wall piercing: {e}")))?
        };
        let (lo, hi, outer_targets) = outer_box_and_targets(points, &outer, h_outer);
        // Refinement targets: the walls at the pierce spacing, the outer shell at its own
        // cell size (it bounds D through the fringe term), the medial surface.
        let mut targets: Vec<(DVec3, f64)> = pierce.iter().map(|p| (p.point, h)).collect();
        targets.extend(outer_targets);
        let mut medial_count = 0;
        if opts.medial && !pierce.is_empty() {
            let dt = backend.delaunay3().map_err(|e| {
                Error::from(e).in_stage(name, "medial-surface Delaunay (use --no-medial)")
            })?;
            let pts: Vec<DVec3> = pierce.iter().map(|p| p.point).collect();
            // Shell faces run outward from the cells, so a wall's normal points into its
            // body; the medial filter takes them out of the body.
            let normals: Vec<DVec3> = pierce.iter().map(|p| -p.normal).collect();
            let mopts = MedialOptions3 {
                threshold: opts.alpha_threshold,
                ..Default::default()
            };
            let m = medial_targets(&pts, &normals, h, lo, hi, &mopts, &*dt)
                .map_err(|e| Error::from(e).in_stage(name, "medial-surface Delaunay"))?;
            medial_count = m.len();
            targets.extend(m);
        }
        let tree = Octree::build(lo, hi, &targets, opts.max_leaves)
            .map_err(|e| bad(format!("auxiliary octree: {e}")))?;
        let cp = backend.closest_primitive()?;
        let distance = if wall_tris.is_empty() {
            vec![f64::INFINITY; tree.node_count()]
        } else {
            signed_distance_on_octree(points, &wall_tris, &tree, Inside::Negative, &*cp)
                .map_err(|e| Error::from(e).in_stage(name, "wall distance (closest primitive)"))?
        };
        let outer_distance =
            signed_distance_on_octree(points, &outer.triangles, &tree, Inside::Positive, &*cp)
                .map_err(|e| {
                    Error::from(e).in_stage(name, "outer-shell distance (closest primitive)")
                })?;
        Ok(Component3 {
            name: name.to_string(),
            mesh,
            walls,
            outer,
            pierce,
            spacing: h,
            tree,
            distance,
            outer_distance,
            medial_targets: medial_count,
            face_across: across.map(Arc::new),
        })
    }

    /// The prepare's face matching ([`Component3::face_across`]) as a slice.
    pub fn face_matching(&self) -> Option<&[u32]> {
        self.face_across.as_deref().map(Vec::as_slice)
    }

    pub fn has_walls(&self) -> bool {
        !self.walls.is_empty()
    }

    /// Every wall triangle, concatenated in wall order.
    pub fn wall_triangles(&self) -> Vec<[u32; 3]> {
        self.walls
            .iter()
            .flat_map(|w| w.triangles.iter().copied())
            .collect()
    }

    /// The centre of the bounding box of the component's bodies (of its outer shell when it
    /// has no walls): where a picture's default slice goes.
    pub fn body_centre(&self) -> DVec3 {
        let tris = if self.walls.is_empty() {
            self.outer.triangles.clone()
        } else {
            self.wall_triangles()
        };
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for t in &tris {
            for &v in t {
                lo = lo.min(self.mesh.points[v as usize]);
                hi = hi.max(self.mesh.points[v as usize]);
            }
        }
        (lo + hi) / 2.0
    }

    /// Whether the point (own frame) lies inside the outer shell, by the interpolated outer
    /// distance: the transfer's domain test, resolved to the outer shell's cell size.
    pub fn in_outer(&self, p: DVec3) -> bool {
        self.tree
            .trilinear(&self.outer_distance, p)
            .is_some_and(|d| d > 0.0)
    }
}

/// The auxiliary octree's box (the outer shell's bounding box) and the outer shell's
/// refinement targets, its triangles' centroids at size `h_outer`.
pub(crate) fn outer_box_and_targets(
    points: &[DVec3],
    outer: &Surface,
    h_outer: f64,
) -> (DVec3, DVec3, Vec<(DVec3, f64)>) {
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for t in &outer.triangles {
        for &v in t {
            lo = lo.min(points[v as usize]);
            hi = hi.max(points[v as usize]);
        }
    }
    let targets = outer
        .triangles
        .iter()
        .map(|t| {
            let c = (points[t[0] as usize] + points[t[1] as usize] + points[t[2] as usize]) / 3.0;
            (c, h_outer)
        })
        .collect();
    (lo, hi, targets)
}

/// Everything [`Component3::prepare`] computes, without the mesh: what the prepare cache
/// stores (`merge::session3::Session3::with_cache`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PreparedData3 {
    pub walls: Vec<Surface>,
    pub outer: Surface,
    pub pierce: Vec<PiercePoint3>,
    pub spacing: f64,
    pub tree: Octree,
    pub distance: Vec<f64>,
    pub outer_distance: Vec<f64>,
    pub medial_targets: usize,
}

impl Component3 {
    /// The prepared work without the mesh (for the cache).
    pub fn data(&self) -> PreparedData3 {
        PreparedData3 {
            walls: self.walls.clone(),
            outer: self.outer.clone(),
            pierce: self.pierce.clone(),
            spacing: self.spacing,
            tree: self.tree.clone(),
            distance: self.distance.clone(),
            outer_distance: self.outer_distance.clone(),
            medial_targets: self.medial_targets,
        }
    }

    /// A component from prepared work and its mesh. The mesh must be the one the work was
    /// prepared from (the cache keys entries by the mesh's content); sizes that do not fit
    /// (distances per octree node, triangle point ids) are refused.
    pub fn from_data(mesh: Mesh, name: &str, data: PreparedData3) -> Result<Component3> {
        let n = data.tree.node_count();
        let np = mesh.points.len();
        let fits = |s: &Surface| s.triangles.iter().flatten().all(|&v| (v as usize) < np);
        if mesh.dim != 3
            || data.distance.len() != n
            || data.outer_distance.len() != n
            || !fits(&data.outer)
            || !data.walls.iter().all(fits)
        {
            return Err(Error::Component {
                component: name.to_string(),
                msg: "prepared 3D data does not match the mesh".into(),
            });
        }
        Ok(Component3 {
            name: name.to_string(),
            mesh,
            walls: data.walls,
            outer: data.outer,
            pierce: data.pierce,
            spacing: data.spacing,
            tree: data.tree,
            distance: data.distance,
            outer_distance: data.outer_distance,
            medial_targets: data.medial_targets,
            face_across: None,
        })
    }

    /// The default pivot of a rotation: the volume centroid of the component's bodies (the
    /// solids inside its walls, all together), or of the domain inside its outer shell when
    /// it has no walls. In the component's own frame.
    pub fn default_pivot(&self) -> DVec3 {
        let tris = if self.walls.is_empty() {
            self.outer.triangles.clone()
        } else {
            self.wall_triangles()
        };
        let pts = &self.mesh.points;
        // Tetrahedra from one shell vertex to each triangle (divergence theorem); relative
        // to that vertex for less cancellation far from the origin. Every shell is oriented
        // the same way, so the signs agree.
        let o = tris.first().map(|t| pts[t[0] as usize]).unwrap_or_default();
        let (mut v6, mut c) = (0.0, DVec3::ZERO);
        for t in &tris {
            let [a, b, d] = t.map(|v| pts[v as usize] - o);
            let w = a.dot(b.cross(d));
            v6 += w;
            c += (a + b + d) * w;
        }
        if v6 != 0.0 {
            o + c / (4.0 * v6)
        } else {
            o
        }
    }
}

/// A rigid motion of a 3D component as the user gives it: a rotation by `angle_deg` degrees
/// about the axis of direction `axis` through `pivot` (right-handed: counter-clockwise seen
/// from the tip of `axis`), then a translation by `translate`. `pivot` is in the component's
/// own frame; None means [`Component3::default_pivot`] (the centroid of its bodies).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Motion3 {
    pub translate: [f64; 3],
    pub axis: [f64; 3],
    pub angle_deg: f64,
    pub pivot: Option<[f64; 3]>,
}

impl Default for Motion3 {
    fn default() -> Self {
        Motion3 {
            translate: [0.0; 3],
            axis: [0.0, 0.0, 1.0],
            angle_deg: 0.0,
            pivot: None,
        }
    }
}

impl Motion3 {
    /// The transform of this motion for `component` (whose default pivot it may need).
    /// Errors on a non-finite number and on a zero (or non-finite-length) axis of a rotation.
    pub fn resolve(&self, component: &Component3) -> Result<Rigid3> {
        let nums = self
            .translate
            .iter()
            .chain(&self.axis)
            .chain(std::iter::once(&self.angle_deg))
            .chain(self.pivot.iter().flatten());
        if nums.into_iter().any(|v| !v.is_finite()) {
            return Err(Error::BadOption(format!(
                "motion of '{}': every number must be finite ({self:?})",
                component.name
            )));
        }
        let pivot = match self.pivot {
            Some(p) => DVec3::from_array(p),
            None if self.angle_deg == 0.0 => DVec3::ZERO,
            None => component.default_pivot(),
        };
        Rigid3::new(
            DVec3::from_array(self.axis),
            self.angle_deg,
            pivot,
            DVec3::from_array(self.translate),
        )
        .map_err(|msg| Error::BadOption(format!("motion of '{}': {msg}", component.name)))
    }

    /// The pivot the motion turns about, resolved as [`Motion3::resolve`] does.
    pub fn resolved_pivot(&self, component: &Component3) -> [f64; 3] {
        match self.pivot {
            Some(p) => p,
            None if self.angle_deg == 0.0 => [0.0; 3],
            None => component.default_pivot().to_array(),
        }
    }

    pub fn is_none(&self) -> bool {
        self.translate == [0.0; 3] && self.angle_deg == 0.0
    }
}

/// A rigid transform p ↦ pivot + R(p − pivot) + shift of space (R a rotation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rigid3 {
    rot: DMat3,
    pivot: DVec3,
    shift: DVec3,
}

impl Default for Rigid3 {
    fn default() -> Self {
        Rigid3::IDENTITY
    }
}

impl Rigid3 {
    pub const IDENTITY: Rigid3 = Rigid3 {
        rot: DMat3::IDENTITY,
        pivot: DVec3::ZERO,
        shift: DVec3::ZERO,
    };

    /// The rotation by `angle_deg` about `axis` (any length but zero) through `pivot`, then
    /// the translation by `shift`. An angle of 0 gives exactly the identity rotation (and
    /// then `axis` is not looked at), so a translated component's points move by one
    /// addition.
    pub fn new(
        axis: DVec3,
        angle_deg: f64,
        pivot: DVec3,
        shift: DVec3,
    ) -> std::result::Result<Rigid3, String> {
        if !(axis.is_finite() && pivot.is_finite() && shift.is_finite() && angle_deg.is_finite()) {
            return Err(format!(
                "axis {axis}, angle {angle_deg}, pivot {pivot} and translation {shift} must be \
                 finite"
            ));
        }
        let rot = if angle_deg == 0.0 {
            DMat3::IDENTITY
        } else {
            let len = axis.length();
            if !(len.is_finite() && len > 0.0) {
                return Err(format!(
                    "the rotation axis ({}, {}, {}) has zero length: give a direction",
                    axis.x, axis.y, axis.z
                ));
            }
            DMat3::from_axis_angle(axis / len, angle_deg.to_radians())
        };
        Ok(Rigid3 { rot, pivot, shift })
    }

    /// The translation alone.
    pub fn translation(shift: DVec3) -> Rigid3 {
        Rigid3 {
            shift,
            ..Rigid3::IDENTITY
        }
    }

    pub fn is_identity(&self) -> bool {
        self.rotation_free() && self.shift == DVec3::ZERO
    }

    fn rotation_free(&self) -> bool {
        self.rot == DMat3::IDENTITY
    }

    /// The rotation matrix.
    pub fn rotation(&self) -> DMat3 {
        self.rot
    }

    /// Own frame → world.
    #[inline]
    pub fn apply(&self, p: DVec3) -> DVec3 {
        if self.rotation_free() {
            return p + self.shift;
        }
        self.pivot + self.rot * (p - self.pivot) + self.shift
    }

    /// World → own frame.
    #[inline]
    pub fn inverse_apply(&self, p: DVec3) -> DVec3 {
        if self.rotation_free() {
            return p - self.shift;
        }
        self.pivot + self.rot.transpose() * (p - self.shift - self.pivot)
    }

    pub fn apply_all(&self, pts: &[DVec3]) -> Vec<DVec3> {
        pts.iter().map(|&p| self.apply(p)).collect()
    }
}

/// overmend's own rigid transform of a 3D mesh: every point moved by `rigid`. Cells,
/// boundary elements, markers and fields are carried unchanged (vector fields are not
/// rotated). Rotations keep orientation, so a valid mesh stays valid.
pub fn transform_mesh3(mesh: &Mesh, rigid: &Rigid3) -> Mesh {
    let mut m = mesh.clone();
    if !rigid.is_identity() {
        for p in &mut m.points {
            *p = rigid.apply(*p);
        }
    }
    m
}

/// A 3D component placed in the merge: its prepared work (own frame) and its motion. Every
/// query takes world points and maps them into the component's frame.
#[derive(Debug, Clone, Copy)]
pub struct Placed3<'a> {
    pub component: &'a Component3,
    pub rigid: Rigid3,
}

impl<'a> Placed3<'a> {
    pub fn new(component: &'a Component3, rigid: Rigid3) -> Self {
        Placed3 { component, rigid }
    }

    /// Unmoved.
    pub fn fixed(component: &'a Component3) -> Self {
        Placed3::new(component, Rigid3::IDENTITY)
    }

    pub fn name(&self) -> &str {
        &self.component.name
    }

    /// `p` (world) into the component's frame.
    #[inline]
    pub fn to_own(&self, p: DVec3) -> DVec3 {
        self.rigid.inverse_apply(p)
    }

    /// `p` (world) inside the component's outer shell ([`Component3::in_outer`]).
    pub fn in_outer(&self, p: DVec3) -> bool {
        self.component.in_outer(self.to_own(p))
    }

    /// The component's mesh points in world coordinates.
    pub fn world_points(&self) -> Vec<DVec3> {
        self.rigid.apply_all(&self.component.mesh.points)
    }

    /// The octree's nodes in world coordinates.
    pub fn world_nodes(&self) -> Vec<DVec3> {
        self.rigid.apply_all(self.component.tree.nodes())
    }

    /// The mesh in world coordinates.
    pub fn mesh(&self) -> Mesh {
        transform_mesh3(&self.component.mesh, &self.rigid)
    }
}

fn surface_of(mesh: &Mesh, s: &Shell) -> Surface {
    Surface {
        triangles: s.triangles(),
        markers: s.marker_names(mesh),
        area: s.area(&mesh.points),
        edge_length: s.median_edge_length(&mesh.points),
    }
}

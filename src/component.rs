//! One overset component: its CFD mesh, its boundaries as found in the mesh itself, and the
//! per-component work of the hole cutting (thesis §2.1.1–2.1.2: pierce points, auxiliary
//! quadtree, medial-axis refinement, signed wall distance). This work depends only on the
//! component's own geometry, so it is done once and reused when the component moves.
//!
//! Everything a [`Component`] holds is in the component's OWN frame (the coordinates of its
//! mesh file). A rigid motion ([`Motion`], resolved to a [`Rigid`] transform) places it in
//! the merge: the hole cutting maps query points through the inverse motion into the
//! component's frame (distances, in/out tests), and only the blanking and gap fill see the
//! moved mesh points ([`transform_mesh`]).

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::auxgrid::{self, piercing::PiercePoint, AuxGrid, GridOptions, LoopSet};
use crate::distance::{signed_distance, Inside};
use crate::kernels::Backend;
use crate::mesh::validate::{validate, FindingKind};
use crate::mesh::Mesh;
use crate::{Error, Result};

/// A closed boundary loop of a component, from `validate`'s loops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoundaryLoop {
    /// Point ids in the component's mesh, in loop order (the fluid on the left).
    pub mesh_points: Vec<usize>,
    /// The same points' coordinates.
    pub points: Vec<DVec2>,
    /// Marker names on the loop's boundary elements (empty for an untagged mesh).
    pub markers: Vec<String>,
}

/// A component ready for hole cutting.
#[derive(Debug, Clone)]
pub struct Component {
    pub name: String,
    /// The mesh with every 2D cell counter-clockwise.
    pub mesh: Mesh,
    /// Inner loops: the walls of the bodies (a background may have none).
    pub walls: Vec<BoundaryLoop>,
    /// Outer loops: far field or overset fringe.
    pub outer: Vec<BoundaryLoop>,
    /// The loops as the prepare's validation of `mesh` found them: a step merging this
    /// component needs them, and need not validate the mesh again (a rigid motion keeps
    /// them).
    pub validated_loops: Vec<crate::mesh::validate::BoundaryLoop>,
    pub pierce: Vec<PiercePoint>,
    pub grid: AuxGrid,
    /// Per auxiliary node: signed distance to the walls (negative inside a body; `+∞` when
    /// the component has no walls).
    pub distance: Vec<f64>,
    /// Per auxiliary node: signed distance to the outer boundary (positive inside).
    pub outer_distance: Vec<f64>,
    outer_set: LoopSet,
}

/// Options of [`Component::prepare`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PrepareOptions {
    pub grid: GridOptions,
}

/// Everything [`Component::prepare`] computes, without the mesh (which the caller has anyway):
/// what the prepare cache (`merge::Session::with_cache`) stores.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PreparedData {
    pub walls: Vec<BoundaryLoop>,
    pub outer: Vec<BoundaryLoop>,
    pub validated_loops: Vec<crate::mesh::validate::BoundaryLoop>,
    pub pierce: Vec<PiercePoint>,
    pub grid: AuxGrid,
    pub distance: Vec<f64>,
    pub outer_distance: Vec<f64>,
}

impl Component {
    /// Orients the mesh and finds its boundaries. Errors name the component: an inverted
    /// cell (a cell turning the other way from the rest of the mesh, or a twisted quad), a
    /// boundary that is not made of closed loops, a 3D mesh.
    pub fn boundaries(
        mesh: Mesh,
        name: &str,
    ) -> Result<(Mesh, Vec<BoundaryLoop>, Vec<BoundaryLoop>)> {
        Self::boundaries_validated(mesh, name).map(|(m, w, o, _)| (m, w, o))
    }

    /// [`Component::boundaries`], and the validation's loops.
    #[allow(clippy::type_complexity)]
    fn boundaries_validated(
        mut mesh: Mesh,
        name: &str,
    ) -> Result<(
        Mesh,
        Vec<BoundaryLoop>,
        Vec<BoundaryLoop>,
        Vec<crate::mesh::validate::BoundaryLoop>,
    )> {
        let bad = |msg: String| Error::Component {
            component: name.to_string(),
            msg,
        };
        if mesh.dim != 2 {
            return Err(bad(format!(
                "is a {}D mesh; hole cutting needs 2D",
                mesh.dim
            )));
        }
        mesh.check_consistency().map_err(bad)?;
        if mesh.cells.is_empty() {
            return Err(bad("has no cells".into()));
        }
        // The majority orientation is the mesh's convention (gmsh may write every cell
        // clockwise); a cell turning the other way is inverted.
        let signs: Vec<f64> = (0..mesh.cells.len())
            .map(|i| mesh.cell_measure(i))
            .collect();
        let neg = signs.iter().filter(|&&a| a < 0.0).count();
        let majority_negative = 2 * neg > signs.len();
        if let Some(i) = signs
            .iter()
            .position(|&a| if majority_negative { a > 0.0 } else { a < 0.0 })
        {
            return Err(bad(format!(
                "cell {i} ({}) is inverted: its signed area {:.3e} has the opposite sign of \
                 the other cells'",
                mesh.cells.kind(i).name(),
                signs[i]
            )));
        }
        mesh.orient_2d_cells_ccw();
        let report = validate(&mesh);
        for kind in [
            FindingKind::Inconsistent,
            FindingKind::BadPoint,
            FindingKind::BadCell,
            FindingKind::Inverted,
            FindingKind::NonManifold,
            FindingKind::OrientationMismatch,
            FindingKind::OpenBoundary,
        ] {
            if let Some(f) = report.of_kind(kind).next() {
                let what = if kind == FindingKind::Inverted {
                    "has an inverted cell"
                } else {
                    "is not a valid mesh"
                };
                return Err(bad(format!("{what}: {}", f.message)));
            }
        }
        // The fill refuses any finding; refusing the rest here names the component.
        if let Some(f) = report.findings.first() {
            return Err(bad(format!(
                "is not a valid mesh ({:?}): {}",
                f.kind, f.message
            )));
        }
        let pts = mesh.points_2d();
        let mut walls = Vec::new();
        let mut outer = Vec::new();
        for l in &report.loops {
            let b = BoundaryLoop {
                points: l.points.iter().map(|&i| pts[i]).collect(),
                mesh_points: l.points.clone(),
                markers: l.markers.clone(),
            };
            if l.outer {
                outer.push(b);
            } else {
                walls.push(b);
            }
        }
        if outer.is_empty() {
            return Err(bad("has no outer boundary loop".into()));
        }
        Ok((mesh, walls, outer, report.loops))
    }

    /// Items 1–4 of the hole cutting for one component: boundaries, pierce points,
    /// auxiliary quadtree (with medial-axis refinement), signed wall distance and distance to
    /// the outer boundary at every auxiliary node. Kernels come from `backend` (Delaunay for
    /// the medial axis, closest primitive for the distances).
    pub fn prepare(
        mesh: Mesh,
        name: &str,
        opts: &PrepareOptions,
        backend: Backend,
    ) -> Result<Component> {
        let (mesh, walls, outer, validated_loops) = Self::boundaries_validated(mesh, name)?;
        let wall_pts: Vec<Vec<DVec2>> = walls.iter().map(|w| w.points.clone()).collect();
        let outer_pts: Vec<Vec<DVec2>> = outer.iter().map(|w| w.points.clone()).collect();
        let named = |e: Error| match e {
            Error::Component { .. } => e,
            Error::Kernel(_) => e.in_stage(name, "medial-axis Delaunay"),
            other => Error::Component {
                component: name.to_string(),
                msg: other.to_string(),
            },
        };
        let dt = if opts.grid.medial && !wall_pts.is_empty() {
            Some(backend.delaunay2()?)
        } else {
            None
        };
        let (grid, pierce) =
            auxgrid::build(&outer_pts, &wall_pts, &opts.grid, dt.as_deref()).map_err(named)?;
        let cp = backend.closest_primitive()?;
        let distance = signed_distance(&wall_pts, grid.tree.nodes(), Inside::Negative, &*cp)
            .map_err(|e| e.in_stage(name, "wall distance (closest primitive)"))?;
        let outer_distance = signed_distance(&outer_pts, grid.tree.nodes(), Inside::Positive, &*cp)
            .map_err(|e| e.in_stage(name, "outer-boundary distance (closest primitive)"))?;
        Ok(Component {
            name: name.to_string(),
            mesh,
            walls,
            outer,
            validated_loops,
            pierce,
            grid,
            distance,
            outer_distance,
            outer_set: LoopSet::new(&outer_pts),
        })
    }

    /// The prepared work without the mesh (for the cache).
    pub fn data(&self) -> PreparedData {
        PreparedData {
            walls: self.walls.clone(),
            outer: self.outer.clone(),
            validated_loops: self.validated_loops.clone(),
            pierce: self.pierce.clone(),
            grid: self.grid.clone(),
            distance: self.distance.clone(),
            outer_distance: self.outer_distance.clone(),
        }
    }

    /// A component from prepared work and its mesh. The mesh must be the one the work was
    /// prepared from (the cache keys entries by the mesh's content); its cells are oriented
    /// counter-clockwise here as [`Component::prepare`] does. Inconsistent sizes are refused.
    pub fn from_data(mut mesh: Mesh, name: &str, data: PreparedData) -> Result<Component> {
        let n = data.grid.tree.node_count();
        let max_point = data
            .walls
            .iter()
            .chain(&data.outer)
            .flat_map(|l| l.mesh_points.iter().copied())
            .max();
        if data.distance.len() != n
            || data.outer_distance.len() != n
            || data.grid.inside.len() != n
            || max_point.is_some_and(|m| m >= mesh.points.len())
            || data
                .validated_loops
                .iter()
                .flat_map(|l| &l.points)
                .any(|&p| p >= mesh.points.len())
            || data.outer.is_empty()
        {
            return Err(Error::Component {
                component: name.to_string(),
                msg: "prepared data does not match the mesh".into(),
            });
        }
        mesh.orient_2d_cells_ccw();
        let outer_pts: Vec<Vec<DVec2>> = data.outer.iter().map(|w| w.points.clone()).collect();
        Ok(Component {
            name: name.to_string(),
            mesh,
            walls: data.walls,
            outer: data.outer,
            validated_loops: data.validated_loops,
            pierce: data.pierce,
            grid: data.grid,
            distance: data.distance,
            outer_distance: data.outer_distance,
            outer_set: LoopSet::new(&outer_pts),
        })
    }

    /// The default pivot of a rotation: the area centroid of the component's bodies (the
    /// regions inside its walls, all walls together), or of its outer boundary's domain when
    /// it has no walls. In the component's own frame.
    pub fn default_pivot(&self) -> DVec2 {
        let loops = if self.walls.is_empty() {
            &self.outer
        } else {
            &self.walls
        };
        let (mut a, mut c) = (0.0, DVec2::ZERO);
        for l in loops {
            let (la, lc) = polygon_centroid(&l.points);
            a += la;
            c += lc * la;
        }
        if a.abs() > 0.0 {
            c / a
        } else {
            loops
                .first()
                .and_then(|l| l.points.first())
                .copied()
                .unwrap_or_default()
        }
    }

    /// True when `p` is inside the component's outer boundary (bodies included).
    pub fn in_outer(&self, p: DVec2) -> bool {
        self.outer_set.contains(p)
    }

    pub fn outer_set(&self) -> &LoopSet {
        &self.outer_set
    }

    pub fn has_walls(&self) -> bool {
        !self.walls.is_empty()
    }

    pub fn wall_polylines(&self) -> Vec<Vec<DVec2>> {
        self.walls.iter().map(|w| w.points.clone()).collect()
    }

    pub fn outer_polylines(&self) -> Vec<Vec<DVec2>> {
        self.outer.iter().map(|w| w.points.clone()).collect()
    }

    /// Median edge length of the outer boundary (the fringe cell size).
    pub fn outer_edge_length(&self) -> f64 {
        let mut lens: Vec<f64> = self
            .outer
            .iter()
            .flat_map(|l| {
                let n = l.points.len();
                (0..n).map(move |k| (l.points[(k + 1) % n] - l.points[k]).length())
            })
            .collect();
        lens.sort_by(f64::total_cmp);
        lens.get(lens.len() / 2).copied().unwrap_or(0.0)
    }
}

/// Signed area and centroid of a simple polygon.
fn polygon_centroid(p: &[DVec2]) -> (f64, DVec2) {
    let n = p.len();
    let (mut a2, mut c) = (0.0, DVec2::ZERO);
    // Relative to the first vertex: less cancellation far from the origin.
    let o = p.first().copied().unwrap_or_default();
    for k in 0..n {
        let (u, v) = (p[k] - o, p[(k + 1) % n] - o);
        let w = u.perp_dot(v);
        a2 += w;
        c += (u + v) * w;
    }
    if a2 == 0.0 {
        return (0.0, o);
    }
    (a2 / 2.0, o + c / (3.0 * a2))
}

/// A rigid motion of a component as the user gives it: a rotation by `angle_deg` degrees
/// (counter-clockwise) about `pivot`, then a translation by (`dx`, `dy`). `pivot` is in the
/// component's own frame; None means [`Component::default_pivot`] (the centroid of its bodies).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Motion {
    pub dx: f64,
    pub dy: f64,
    pub angle_deg: f64,
    pub pivot: Option<[f64; 2]>,
}

impl Motion {
    /// The transform of this motion for `component` (whose default pivot it may need).
    /// Errors on a non-finite number.
    pub fn resolve(&self, component: &Component) -> Result<Rigid> {
        let nums = [self.dx, self.dy, self.angle_deg]
            .into_iter()
            .chain(self.pivot.into_iter().flatten());
        if nums.into_iter().any(|v| !v.is_finite()) {
            return Err(Error::BadOption(format!(
                "motion of '{}': every number must be finite ({self:?})",
                component.name
            )));
        }
        let pivot = match self.pivot {
            Some([x, y]) => DVec2::new(x, y),
            None if self.angle_deg == 0.0 => DVec2::ZERO,
            None => component.default_pivot(),
        };
        Ok(Rigid::new(
            self.angle_deg,
            pivot,
            DVec2::new(self.dx, self.dy),
        ))
    }

    pub fn is_none(&self) -> bool {
        self.dx == 0.0 && self.dy == 0.0 && self.angle_deg == 0.0
    }
}

/// A rigid transform p ↦ pivot + R(p − pivot) + shift of the plane (R a rotation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rigid {
    cos: f64,
    sin: f64,
    pivot: DVec2,
    shift: DVec2,
}

impl Default for Rigid {
    fn default() -> Self {
        Rigid::IDENTITY
    }
}

impl Rigid {
    pub const IDENTITY: Rigid = Rigid {
        cos: 1.0,
        sin: 0.0,
        pivot: DVec2::ZERO,
        shift: DVec2::ZERO,
    };

    pub fn new(angle_deg: f64, pivot: DVec2, shift: DVec2) -> Rigid {
        // Exact for no rotation, so a translated or unmoved component's points are moved by
        // exactly one addition.
        let (sin, cos) = if angle_deg == 0.0 {
            (0.0, 1.0)
        } else {
            angle_deg.to_radians().sin_cos()
        };
        Rigid {
            cos,
            sin,
            pivot,
            shift,
        }
    }

    pub fn is_identity(&self) -> bool {
        self.rotation_free() && self.shift == DVec2::ZERO
    }

    fn rotation_free(&self) -> bool {
        self.cos == 1.0 && self.sin == 0.0
    }

    /// Own frame → world.
    #[inline]
    pub fn apply(&self, p: DVec2) -> DVec2 {
        if self.rotation_free() {
            return p + self.shift;
        }
        let q = p - self.pivot;
        self.pivot
            + DVec2::new(
                self.cos * q.x - self.sin * q.y,
                self.sin * q.x + self.cos * q.y,
            )
            + self.shift
    }

    /// World → own frame.
    #[inline]
    pub fn inverse_apply(&self, p: DVec2) -> DVec2 {
        if self.rotation_free() {
            return p - self.shift;
        }
        let q = p - self.shift - self.pivot;
        self.pivot
            + DVec2::new(
                self.cos * q.x + self.sin * q.y,
                -self.sin * q.x + self.cos * q.y,
            )
    }

    pub fn apply_all(&self, pts: &[DVec2]) -> Vec<DVec2> {
        pts.iter().map(|&p| self.apply(p)).collect()
    }
}

/// overmend's own rigid transform of a mesh: every point moved by `rigid` (z kept). Cells,
/// boundary elements, markers and fields are carried unchanged (vector fields are not
/// rotated). Rotations keep orientation, so a valid mesh stays valid.
pub fn transform_mesh(mesh: &Mesh, rigid: &Rigid) -> Mesh {
    let mut m = mesh.clone();
    if !rigid.is_identity() {
        for p in &mut m.points {
            let q = rigid.apply(p.truncate());
            *p = DVec3::new(q.x, q.y, p.z);
        }
    }
    m
}

/// A component placed in the merge: its prepared work (own frame) and its motion.
#[derive(Debug, Clone, Copy)]
pub struct Placed<'a> {
    pub component: &'a Component,
    pub rigid: Rigid,
}

impl<'a> Placed<'a> {
    pub fn new(component: &'a Component, rigid: Rigid) -> Self {
        Placed { component, rigid }
    }

    /// Unmoved.
    pub fn fixed(component: &'a Component) -> Self {
        Placed::new(component, Rigid::IDENTITY)
    }

    pub fn name(&self) -> &str {
        &self.component.name
    }

    /// `p` (world) inside the component's outer boundary.
    pub fn in_outer(&self, p: DVec2) -> bool {
        self.component.in_outer(self.rigid.inverse_apply(p))
    }

    /// Wall loops in world coordinates.
    pub fn wall_polylines(&self) -> Vec<Vec<DVec2>> {
        self.component
            .walls
            .iter()
            .map(|w| self.rigid.apply_all(&w.points))
            .collect()
    }

    /// Outer loops in world coordinates.
    pub fn outer_polylines(&self) -> Vec<Vec<DVec2>> {
        self.component
            .outer
            .iter()
            .map(|w| self.rigid.apply_all(&w.points))
            .collect()
    }

    /// The mesh in world coordinates.
    pub fn mesh(&self) -> Mesh {
        transform_mesh(&self.component.mesh, &self.rigid)
    }
}

//! One overset component: its CFD mesh, its boundaries as found in the mesh itself, and the
//! per-component work of the hole cutting (thesis §2.1.1–2.1.2: pierce points, auxiliary
//! quadtree, medial-axis refinement, signed wall distance). This work depends only on the
//! component's own geometry, so it is done once and reused when the component moves.

use glam::DVec2;

use crate::auxgrid::{self, piercing::PiercePoint, AuxGrid, GridOptions, LoopSet};
use crate::distance::{signed_distance, Inside};
use crate::kernels::Backend;
use crate::mesh::validate::{validate, FindingKind};
use crate::mesh::Mesh;
use crate::{Error, Result};

/// A closed boundary loop of a component, from `validate`'s loops.
#[derive(Debug, Clone, PartialEq)]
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

impl Component {
    /// Orients the mesh and finds its boundaries. Errors name the component: an inverted
    /// cell (a cell turning the other way from the rest of the mesh, or a twisted quad), a
    /// boundary that is not made of closed loops, a 3D mesh.
    pub fn boundaries(
        mut mesh: Mesh,
        name: &str,
    ) -> Result<(Mesh, Vec<BoundaryLoop>, Vec<BoundaryLoop>)> {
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
        Ok((mesh, walls, outer))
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
        let (mesh, walls, outer) = Self::boundaries(mesh, name)?;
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
            pierce,
            grid,
            distance,
            outer_distance,
            outer_set: LoopSet::new(&outer_pts),
        })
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

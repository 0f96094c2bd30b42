//! The invariant checker (cf. spade's `sanity_check`, CGAL's `is_valid`, mmg's `chkmsh`):
//! every test calls it on what it produces.

use super::Mesh;

/// What kind of defect a finding reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub enum FindingKind {
    /// Array lengths or indices inconsistent (see [`Mesh::check_consistency`]).
    Inconsistent,
    /// A cell's vertex count does not fit its kind, or it repeats a vertex.
    BadCell,
    /// Negative signed area/volume: the cell is inverted.
    Inverted,
    /// Zero (or below tolerance) area/volume.
    Degenerate,
    /// An edge (2D) or face (3D) shared by more than two cells.
    NonManifold,
    /// Two cells share an edge/face with the same orientation (one of them is flipped, or the
    /// mesh folds over).
    OrientationMismatch,
    /// A vertex lies on the interior of another cell's edge/face without being one of its
    /// vertices (a hanging node).
    HangingNode,
    /// Two points closer than the tolerance.
    DuplicatePoint,
    /// A point used by no cell.
    UnusedPoint,
    /// A boundary element whose edge/face is not a boundary edge/face of the cells.
    BoundaryMismatch,
    /// The boundary edges do not form closed loops (2D).
    OpenBoundary,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Finding {
    pub kind: FindingKind,
    /// Cell ids involved (0-based, in file order).
    pub cells: Vec<usize>,
    /// Point ids involved (0-based).
    pub points: Vec<usize>,
    pub message: String,
}

/// A closed loop of boundary edges of a 2D mesh.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BoundaryLoop {
    /// Point ids in loop order (first not repeated).
    pub points: Vec<usize>,
    /// Signed area enclosed (positive: counter-clockwise).
    pub signed_area: f64,
    /// True for the outer boundary (far field or overset fringe), false for an inner wall.
    pub outer: bool,
    /// Marker names present on the loop's edges (boundary elements), if any.
    pub markers: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct ValidationReport {
    pub findings: Vec<Finding>,
    /// 2D only: boundary loops, the outer one(s) first.
    pub loops: Vec<BoundaryLoop>,
    /// Number of connected regions (cells connected through shared edges/faces).
    pub regions: usize,
}

impl ValidationReport {
    pub fn is_valid(&self) -> bool {
        self.findings.is_empty()
    }
}

/// Checks every invariant and reports all findings (not only the first).
pub fn validate(mesh: &Mesh) -> ValidationReport {
    todo_validate(mesh)
}

fn todo_validate(_mesh: &Mesh) -> ValidationReport {
    unimplemented!("validate: being written")
}

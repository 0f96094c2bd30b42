//! Blanking by the hole-cutting region D (thesis §2.1.3, end) and the clean-up that makes
//! the two blanked meshes fit for gap filling: [`blank`] / [`blank_with`] (module `blank`)
//! remove the cells the D rule condemns, then the clean-up sweeps (module `cleanup`: forbidden
//! regions, overlap and narrow gap, topology) remove what would still overlap, hang by a
//! vertex or leave a gap too narrow to fill. Both read a component's connectivity from
//! [`Topo`] (module `topo`). The 2D predicates and indexes they use live in
//! [`crate::geometry`].

mod blank;
pub mod blank3;
mod cleanup;
mod topo;

#[cfg(test)]
mod tests;

pub use blank::{blank, blank_with};
pub(crate) use blank::{blank_topo, give_way_2d};
pub(crate) use topo::Topo;

/// Clean-up parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CleanupOptions {
    /// Two cells of different meshes closer than `gap_factor · max(h_a, h_b)` conflict.
    pub gap_factor: f64,
    /// Teeth sharper than this (degrees) are removed.
    pub tip_angle_deg: f64,
    /// Upper bound on clean-up passes (each pass removes at least one cell or stops).
    pub max_passes: usize,
}

impl Default for CleanupOptions {
    fn default() -> Self {
        CleanupOptions {
            gap_factor: 0.75,
            tip_angle_deg: 40.0,
            max_passes: 100,
        }
    }
}

/// Why the clean-up removed a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub enum Reason {
    /// Meets a body (wall loop interior) of the other mesh.
    InsideBody,
    /// Overset cell reaching outside the background's far field.
    OutsideDomain,
    /// Overlaps or touches a kept cell of the other mesh.
    Overlap,
    /// Closer to a kept cell of the other mesh than the gap factor allows.
    NarrowGap,
    /// No kept neighbour in its own mesh.
    Isolated,
    /// Attached to the rest of its mesh only through a vertex.
    Pinch,
    /// Part of a one-cell-wide channel or a sharp tooth of the front.
    Strip,
    /// 3D: one of its hull faces makes a notch (a sharp gap angle) with a neighbouring hull
    /// face of its mesh.
    Notch,
    /// Its hull vertices forced a fill sliver (3D: or a concave pyramid; 2D: beside a shared
    /// wall's zipper).
    FillQuality,
    /// 3D: stands on the loser's degenerated shared wall, or in a boundary-layer column the
    /// blanking cut beside it ([`crate::sharedwall::space`]).
    SharedWall,
}

/// One clean-up removal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Removal {
    pub cell: usize,
    pub reason: Reason,
}

/// What blanking and clean-up did to one component.
#[derive(Debug, Clone, PartialEq)]
pub struct ComponentCut {
    /// Cells in the input.
    pub cells_in: usize,
    /// Cells removed by the D rule.
    pub blanked: usize,
    /// Cells removed by the clean-up, in order.
    pub removed: Vec<Removal>,
    /// Per input cell: kept in the output.
    pub keep: Vec<bool>,
}

impl ComponentCut {
    pub fn kept(&self) -> usize {
        self.keep.iter().filter(|&&k| k).count()
    }

    /// Clean-up removals by reason.
    pub fn removed_by(&self, reason: Reason) -> usize {
        self.removed.iter().filter(|r| r.reason == reason).count()
    }
}

/// Result of [`blank`]: component 0 is the background, 1 the overset.
#[derive(Debug, Clone, PartialEq)]
pub struct Blanked {
    pub background: ComponentCut,
    pub overset: ComponentCut,
    /// Clean-up passes run.
    pub passes: usize,
}

/// Role of an input boundary edge. Walls (inner loops of either mesh) and the background's
/// far field (its outer loops) stay boundary in the merged mesh; the overset's fringe (its
/// outer loops) does not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdgeRole {
    FarField,
    Wall,
    Fringe,
}

impl EdgeRole {
    pub fn stays(self) -> bool {
        self != EdgeRole::Fringe
    }
}

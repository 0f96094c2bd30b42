//! Shared walls (thesis §2.2 and §2.2.1): a component lying on another's wall (a finer block
//! over a leading edge, a collar, a refinement patch on a surface) discretizes the same
//! geometry with other points. The wall-distance criterion cannot decide there (both
//! distances vanish on the wall), so one component has priority: the other's wall is
//! degenerated (its wall edges on the winner's wall, and the cells standing on them, go) and
//! the two walls are zipped together where the winner's wall ends.
//!
//! The stage runs between the components' prepare and the hole cutting of a step:
//! [`plane::find`] finds the shared wall, [`plane::SharedCut`] gives the hole cutting the
//! fields that keep the winner's region along it, [`plane::zipper`] joins the hems after the
//! blanking. 2D (wall curves) lives in [`plane`]; 3D (wall surfaces) in [`space`], with
//! the same steps: [`space::find`], [`space::SharedCut3`], [`space::zipper`].

pub mod plane;
pub mod space;

use serde::Serialize;

/// The default wall tolerance at an edge is the larger of `TOLERANCE_FACTOR` times the
/// longer of the two wall edges there and [`SAGITTA_FACTOR`] times the larger sagitta of
/// the two walls there. Two discretizations of a curve of radius R with edges of length h
/// differ by up to the sagitta h²/(8R) (= h·θ/8, θ the turning angle per edge); on a straight
/// wall they coincide, so a boundary running beside a straight wall a fraction of a cell
/// away (a rotor's fringe next to another rotor's wall) is not taken for a second
/// discretization of it.
pub const TOLERANCE_FACTOR: f64 = 0.02;

/// See [`TOLERANCE_FACTOR`].
pub const SAGITTA_FACTOR: f64 = 2.0;

/// Options of the shared-wall stage.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SharedWallOptions {
    /// Largest distance between two discretizations of one wall (model units). None: at each
    /// edge the local default of [`TOLERANCE_FACTOR`] (from the local wall edge length and
    /// turning).
    pub tolerance: Option<f64>,
    /// Priorities on shared walls by component index (default: the merge index, so a later
    /// component wins).
    pub priority: Vec<(usize, i64)>,
}

impl SharedWallOptions {
    /// Component `k`'s priority on shared walls.
    pub fn priority_of(&self, k: usize) -> i64 {
        self.priority
            .iter()
            .rev()
            .find(|(c, _)| *c == k)
            .map_or(k as i64, |&(_, p)| p)
    }
}

/// Which side of a step keeps its wall where the two are shared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Winner {
    Background,
    Overset,
}

/// What the shared-wall stage found and did in one step (the merge report's entry).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SharedWallReport {
    /// The component owning the background's shared wall, and the overset.
    pub background: String,
    pub overset: String,
    pub winner: String,
    pub background_priority: i64,
    pub overset_priority: i64,
    /// Length of the background's wall found shared, and of the overset's.
    pub background_length: f64,
    pub overset_length: f64,
    /// The tolerance used: the given one, or the smallest and largest local default.
    pub tolerance_min: f64,
    pub tolerance_max: f64,
    pub tolerance_given: bool,
    /// Largest distance between the two discretizations (either to the other's polyline)
    /// and where.
    pub max_distance: f64,
    pub max_distance_at: [f64; 2],
    /// The winner's wall kept in the output, the loser's wall degenerated (removed), and the
    /// zipper edges joining the hems (length and count).
    pub kept_length: f64,
    pub degenerated_length: f64,
    pub zipper_length: f64,
    pub zipper_edges: usize,
    /// Smallest angle of the fill triangles standing on the zipper edges (degrees; 90 when
    /// there are none).
    pub zipper_min_angle_deg: f64,
}

/// The local default tolerance at a wall edge or face of size `len` whose wall turns by up to
/// `sagitta` (see [`TOLERANCE_FACTOR`]).
pub(crate) fn local_tolerance(len: f64, sagitta: f64) -> f64 {
    (TOLERANCE_FACTOR * len).max(SAGITTA_FACTOR * sagitta)
}

/// Names and priorities of the two sides of a step.
pub struct Sides<'a> {
    /// The step's background (its components joined by `+`), for errors.
    pub background: &'a str,
    pub overset: &'a str,
    pub overset_priority: i64,
    /// The component owning a background cell, and its priority.
    pub owner: &'a dyn Fn(usize) -> (String, i64),
}

impl std::fmt::Debug for Sides<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sides")
            .field("background", &self.background)
            .field("overset", &self.overset)
            .field("overset_priority", &self.overset_priority)
            .finish_non_exhaustive()
    }
}

/// The hole cutting's fields at the overset's auxiliary nodes (quadtree or octree) when the
/// overset wins a shared wall: built by `SharedCut::new` (2D, [`plane`]) and
/// `SharedCut::new_on_octree` (3D, [`space`]) from their searches,
/// combined here the same way in 2D and 3D.
#[derive(Debug, Clone)]
pub struct SharedCut {
    /// The overset's wall distance: to its own walls and its shared edges or faces.
    pub distance: Vec<f64>,
    /// Its distance to the rest of its outer boundary, positive inside its domain, inside a
    /// background body with a shared wall or within twice the tolerance of its shared wall
    /// (so that the level function is continuous across the shared wall and D reaches into
    /// the body).
    pub outer_distance: Vec<f64>,
    /// The background's distance to its walls minus the shared part (+∞ when none is left).
    rest: Vec<f64>,
    /// The node lies in a background body with a shared wall.
    in_body: Vec<bool>,
}

impl SharedCut {
    /// The fields from the overset's own distances at its nodes (`own_distance`,
    /// `own_outer`) and the distances the search measured there: to its shared wall, to the
    /// rest of its fringe, to the background's remaining walls; `band` is twice the largest
    /// tolerance.
    fn combine(
        own_distance: &[f64],
        own_outer: &[f64],
        in_body: Vec<bool>,
        to_shared: &[f64],
        to_fringe: &[f64],
        rest: Vec<f64>,
        band: f64,
    ) -> SharedCut {
        let distance = own_distance
            .iter()
            .zip(to_shared)
            .map(|(&a, &b)| a.min(b))
            .collect();
        // Between the two discretizations (a sliver outside both the overset's domain and
        // the body) the sign must not flip either, or D gets a hole on the wall there.
        let outer_distance = (0..own_outer.len())
            .map(|i| {
                if own_outer[i] > 0.0 || in_body[i] || to_shared[i] <= band {
                    to_fringe[i]
                } else {
                    -to_fringe[i]
                }
            })
            .collect();
        SharedCut {
            distance,
            outer_distance,
            rest,
            in_body,
        }
    }

    /// The background's transferred distance with the shared wall taken out: inside the
    /// background's domain, the distance to its remaining walls (also inside a body with a
    /// shared wall, where the overset may claim); elsewhere as transferred.
    pub fn other(
        &self,
        transferred: Vec<crate::distance::Transferred>,
    ) -> Vec<crate::distance::Transferred> {
        use crate::distance::Transferred;
        transferred
            .into_iter()
            .enumerate()
            .map(|(i, t)| match t {
                Transferred::Outside => Transferred::Outside,
                Transferred::Blanked if !self.in_body[i] => Transferred::Blanked,
                _ => Transferred::Value(self.rest[i]),
            })
            .collect()
    }
}

/// What the shared-wall search found over the overset's boundary pieces (edges in 2D, faces
/// in 3D), written once for both: the tolerance range of the pieces found shared, the
/// largest distance between the two discretizations and where (at points `P`), and the
/// farthest piece that runs along the wall 1–3 tolerances away (a discretization too far
/// off to be the same wall, refused).
#[derive(Debug, Clone)]
pub(crate) struct Tally<P> {
    pub tol_range: [f64; 2],
    pub max_d: (f64, P),
    too_far: Option<(f64, P, f64)>,
}

impl<P: Copy> Tally<P> {
    pub fn new(origin: P) -> Self {
        Tally {
            tol_range: [f64::INFINITY, 0.0],
            max_d: (0.0, origin),
            too_far: None,
        }
    }

    /// One overset piece along the wall, `d` from the background's wall at its farthest
    /// probe `at`, with tolerance `tol`: true when it is shared.
    pub fn add(&mut self, d: f64, at: P, tol: f64) -> bool {
        if d <= tol {
            self.tol_range = [self.tol_range[0].min(tol), self.tol_range[1].max(tol)];
            self.farther(d, at);
            true
        } else {
            if d <= 3.0 * tol && self.too_far.map_or(true, |w| d > w.0) {
                self.too_far = Some((d, at, tol));
            }
            false
        }
    }

    /// A distance between the discretizations measured later (the background's side).
    pub fn farther(&mut self, d: f64, at: P) {
        if d > self.max_d.0 {
            self.max_d = (d, at);
        }
    }

    /// The refusal of the farthest piece 1–3 tolerances away, if any: `coords` gives a
    /// point's coordinates, `geometry` what both walls should lie on ("curve", "surface").
    pub fn refuse_too_far(
        &self,
        sides: &Sides,
        coords: impl Fn(P) -> Vec<f64>,
        geometry: &str,
    ) -> crate::Result<()> {
        let Some((d, at, tol)) = self.too_far else {
            return Ok(());
        };
        let at: Vec<String> = coords(at).iter().map(|c| format!("{c:.6}")).collect();
        Err(crate::Error::Components {
            first: sides.background.to_string(),
            second: sides.overset.to_string(),
            msg: format!(
                "shared wall too far apart: the two discretizations of the wall are {d:.3e} \
                 apart at ({}), more than the wall tolerance {tol:.3e} there; give a larger \
                 --wall-tolerance or put both walls on the same {geometry}",
                at.join(", ")
            ),
        })
    }
}

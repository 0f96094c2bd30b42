//! Between 3D components: the criterion on the overset's octree and region D, the 3D sibling
//! of [`super::hole_region_placed`]. The level function is the same as in 2D,
//!
//! φ = min(c, max(d_outer − fringe, (d_outer − d_ov)/2)),
//!
//! with c the overset's claim ([`super::Criterion`], dimension-free) from its own wall
//! distance and the background's, transferred trilinearly from the background's octree, and
//! D = {φ > 0} under the piecewise-linear interpolation of φ on the conforming tetrahedral
//! decomposition of the overset's octree ([`super::marching3`]), whose zero level is D's
//! closed boundary surface.
//!
//! Components may be moved ([`Placed3`]): φ lives on the overset's octree in the overset's
//! own frame, each node is placed in the world by the overset's motion and mapped from there
//! into each background part's frame for its distances, so no prepared data is rebuilt.

use glam::DVec3;
use rayon::prelude::*;

use super::marching3::{zero_level, Region3, Surface3};
use super::{level_function, CutOptions};
use crate::component3::{Placed3, Rigid3};
use crate::distance::signed3::InsideTest;
use crate::distance::Transferred;
use crate::sharedwall::space::SharedCut3;
use crate::{Error, Result};

/// Region D between a (union of) background component(s) and an overset.
#[derive(Debug, Clone)]
pub struct HoleCut3 {
    /// D = {φ > 0}, in the overset's OWN coordinates (its octree's frame); see
    /// [`HoleCut3::contains_world`].
    pub region: Region3,
    /// D's boundary: the zero level of φ (closed, normals out of D), overset's own frame.
    pub surface: Surface3,
    /// The overset's motion: own frame → world.
    pub placement: Rigid3,
    /// The fringe margin used.
    pub fringe: f64,
    /// Per overset octree node: the background's wall distance there.
    pub distance_other: Vec<Transferred>,
    /// Per overset octree node: the claim c, clamped to ±(root size).
    pub criterion: Vec<f64>,
    /// Per overset octree node: φ.
    pub phi: Vec<f64>,
}

impl HoleCut3 {
    /// Whether the world point `p` lies in D.
    pub fn contains_world(&self, p: DVec3) -> bool {
        self.region.contains(self.placement.inverse_apply(p))
    }

    /// D's boundary surface in world coordinates.
    pub fn world_surface(&self) -> Surface3 {
        Surface3 {
            points: self.placement.apply_all(&self.surface.points),
            triangles: self.surface.triangles.clone(),
        }
    }
}

/// Chunk of the node loops: fixed, so results do not depend on the thread count.
const CHUNK: usize = 4096;

/// The background union's wall distance at world points: `Outside` outside the first part's
/// domain; `Blanked` where the point's leaf in a part lies entirely inside that part's body;
/// else the minimum over the parts whose domain holds the point (as in 2D). Each part is
/// queried in its own frame (the world point mapped through its motion's inverse).
pub fn transfer_union3(world: &[DVec3], parts: &[Placed3]) -> Vec<Transferred> {
    world
        .par_chunks(CHUNK)
        .flat_map_iter(|chunk| {
            chunk.iter().map(|&w| {
                let mut best: Option<f64> = None;
                for (k, placed) in parts.iter().enumerate() {
                    let (part, p) = (placed.component, placed.to_own(w));
                    if !part.in_outer(p) {
                        if k == 0 {
                            return Transferred::Outside;
                        }
                        continue;
                    }
                    if !part.has_walls() {
                        continue;
                    }
                    let Some(leaf) = part.tree.locate(p) else {
                        continue;
                    };
                    let corners = part.tree.leaf(leaf).corners;
                    if corners.iter().all(|&c| part.distance[c as usize] < 0.0) {
                        return Transferred::Blanked;
                    }
                    if let Some(d) = part.tree.trilinear(&part.distance, p) {
                        best = Some(best.map_or(d, |b: f64| b.min(d)));
                    }
                }
                match best {
                    Some(d) => Transferred::Value(d),
                    // In the background's domain but no part has walls there: no distance,
                    // which the criterion reads as "the background makes no claim".
                    None => Transferred::Value(f64::INFINITY),
                }
            })
        })
        .collect()
}

/// Hole cutting of `overset` against the union of `background` (items 5–8 of thesis §2.1,
/// in 3D). Errors: the overset sticks out of the first background's far field; a wall of
/// one crosses a wall of the other; they do not overlap; D is empty. Every component is
/// placed by its motion.
pub fn hole_region3(
    background: &[Placed3],
    overset: Placed3,
    opts: &CutOptions,
) -> Result<HoleCut3> {
    hole_region3_shared(background, overset, opts, None)
}

/// [`hole_region3`] where the overset wins a shared wall: its wall and outer-shell distances
/// and the background's transferred distance come from `shared`
/// ([`crate::sharedwall::space`]), so the overset's region reaches the shared wall.
pub fn hole_region3_shared(
    background: &[Placed3],
    overset: Placed3,
    opts: &CutOptions,
    shared: Option<&SharedCut3>,
) -> Result<HoleCut3> {
    let first = background
        .first()
        .ok_or_else(|| Error::BadOption("hole cutting needs a background".into()))?;
    let bg_name = background
        .iter()
        .map(|b| b.name())
        .collect::<Vec<_>>()
        .join("+");
    let pair_err = |msg: String| Error::Components {
        first: bg_name.clone(),
        second: overset.name().to_string(),
        msg,
    };
    check_inside(first, &overset).map_err(&pair_err)?;
    for part in background {
        walls_apart(part, &overset).map_err(&pair_err)?;
    }
    let ov = overset.component;
    let mut other = if overset.rigid.is_identity() {
        transfer_union3(ov.tree.nodes(), background)
    } else {
        transfer_union3(&overset.world_nodes(), background)
    };
    if let Some(sc) = shared {
        other = sc.other(other);
    }
    let (distance, outer_distance, walls) = match shared {
        Some(sc) => (&sc.distance, &sc.outer_distance, true),
        None => (&ov.distance, &ov.outer_distance, ov.has_walls()),
    };
    let overlap = other
        .iter()
        .zip(outer_distance)
        .any(|(t, &d)| d > 0.0 && *t != Transferred::Outside);
    if !overlap {
        return Err(pair_err("do not overlap".into()));
    }
    let fringe = opts.fringe.unwrap_or(ov.outer.edge_length);
    if !(fringe.is_finite() && fringe >= 0.0) {
        return Err(Error::BadOption(format!(
            "fringe {fringe} must be a non-negative length"
        )));
    }
    let big = background
        .iter()
        .map(|b| b.component.tree.root_size())
        .fold(ov.tree.root_size(), f64::max);
    let (criterion, phi) = level_function(
        &opts.criterion,
        &other,
        distance,
        outer_distance,
        fringe,
        walls,
        big,
    );
    let region = Region3::new(&ov.tree, &phi);
    if region.is_empty() {
        return Err(pair_err(format!(
            "the hole-cutting region is empty: '{}' wins nowhere over '{bg_name}'",
            ov.name
        )));
    }
    let surface = zero_level(&ov.tree, &phi);
    Ok(HoleCut3 {
        region,
        surface,
        placement: overset.rigid,
        fringe,
        distance_other: other,
        criterion,
        phi,
    })
}

/// Every vertex of the overset's outer shell must lie inside the background's outer shell
/// (both placed by their motions; the message gives world coordinates).
fn check_inside(bg: &Placed3, ov: &Placed3) -> std::result::Result<(), String> {
    let (b, o) = (bg.component, ov.component);
    let inside = InsideTest::new(&b.mesh.points, &b.outer.triangles)
        .map_err(|e| format!("far field of '{}': {e}", b.name))?;
    let mut seen = vec![false; o.mesh.points.len()];
    for t in &o.outer.triangles {
        for &v in t {
            if std::mem::replace(&mut seen[v as usize], true) {
                continue;
            }
            let p = ov.rigid.apply(o.mesh.points[v as usize]);
            if !inside.contains(bg.to_own(p)) {
                return Err(format!(
                    "'{}' sticks out of the far field of '{}': its outer-shell point {v} at \
                     ({:.6}, {:.6}, {:.6}) lies outside; an overset must lie inside the \
                     background's domain{}",
                    o.name,
                    b.name,
                    p.x,
                    p.y,
                    p.z,
                    if bg.rigid.is_identity() && ov.rigid.is_identity() {
                        ""
                    } else {
                        " (coordinates after the components' motions)"
                    }
                ));
            }
        }
    }
    Ok(())
}

/// Bodies must not intersect: no wall vertex of one lies inside a body of the other (each
/// placed by its motion).
fn walls_apart(a: &Placed3, b: &Placed3) -> std::result::Result<(), String> {
    for (x, y) in [(a, b), (b, a)] {
        let (xc, yc) = (x.component, y.component);
        if !yc.has_walls() || !xc.has_walls() {
            continue;
        }
        let body = InsideTest::new(&yc.mesh.points, &yc.wall_triangles())
            .map_err(|e| format!("walls of '{}': {e}", yc.name))?;
        for t in xc.wall_triangles() {
            for v in t {
                let p = x.rigid.apply(xc.mesh.points[v as usize]);
                if body.contains(y.to_own(p)) {
                    return Err(format!(
                        "a wall of '{}' crosses a wall of '{}': wall point {v} of '{}' at \
                         ({:.6}, {:.6}, {:.6}) lies inside a body of '{}'; bodies must not \
                         intersect",
                        xc.name, yc.name, xc.name, p.x, p.y, p.z, yc.name
                    ));
                }
            }
        }
    }
    Ok(())
}

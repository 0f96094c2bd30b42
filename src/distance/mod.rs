//! Signed distances at auxiliary nodes and their transfer between components (thesis
//! §2.1.2–2.1.3).
//!
//! Convention: the distance of a component to its walls is positive in the fluid, negative
//! inside a body; a component without walls has distance `+∞` everywhere (the minimum over an
//! empty set), which the criterion treats as "no claim" (see `interface::criterion`).

pub mod feature;
pub mod feature3;
pub mod signed3;

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::auxgrid::{quadtree::QuadTree, LoopSet};
use crate::kernels::{Closest, ClosestPrimitiveBuilder, ClosestPrimitiveIndex};
use crate::Result;

/// Distance from a point to a closed segment (one of the 2D predicates of `geometry`).
pub use crate::geometry::plane::point_segment_distance;

/// Queries per closest-primitive batch (one kernel call, one rayon task).
const BATCH: usize = 4096;

/// Which side of the loops counts as positive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inside {
    /// Inside the loops is negative (walls: inside is the body).
    Negative,
    /// Inside the loops is positive (the outer boundary: inside is the domain).
    Positive,
}

/// Signed distance from each of `points` to the closed loops `loops` (as oriented by
/// `validate`: the fluid on the left of each edge), through the kernel's closest-primitive
/// index. Batched and split across threads; the result does not depend on the split.
///
/// The sign: when the closest point lies strictly inside a segment, the side of that segment
/// (left = fluid side) decides, which is exact however close the point is to the wall; when
/// it is at a segment end (a vertex region, where the side of either adjacent segment may be
/// wrong at a reflex or sharp corner) the even–odd crossing test against the loops decides.
/// Points exactly on a wall get 0. With no loops every distance is `+∞`.
pub fn signed_distance(
    loops: &[Vec<DVec2>],
    points: &[DVec2],
    inside: Inside,
    builder: &dyn ClosestPrimitiveBuilder,
) -> Result<Vec<f64>> {
    let mut pts = Vec::new();
    let mut segs = Vec::new();
    for l in loops {
        let base = pts.len() as u32;
        let n = l.len() as u32;
        pts.extend_from_slice(l);
        for k in 0..n {
            segs.push([base + k, base + (k + 1) % n]);
        }
    }
    if segs.is_empty() {
        return Ok(vec![f64::INFINITY; points.len()]);
    }
    let index = builder.segments_2d(&pts, &segs)?;
    let set = LoopSet::new(loops);
    let in_sign = match inside {
        Inside::Negative => -1.0,
        Inside::Positive => 1.0,
    };
    let closest = closest_batched(&*index, points)?;
    Ok(points
        .par_iter()
        .zip(&closest)
        .map(|(&p, c)| {
            let d = c.distance;
            if d == 0.0 {
                return 0.0;
            }
            let [ia, ib] = segs[c.primitive as usize];
            let (a, b) = (pts[ia as usize], pts[ib as usize]);
            let e = b - a;
            let t = (c.point.truncate() - a).dot(e) / e.length_squared();
            let side = e.perp_dot(p - a);
            let fluid = if t > 1e-9 && t < 1.0 - 1e-9 && side != 0.0 {
                side > 0.0
            } else {
                (in_sign > 0.0) == set.contains(p)
            };
            if fluid {
                d
            } else {
                -d
            }
        })
        .collect())
}

/// The closest primitive of `index` to each of `points` (z = 0), in batches over the thread
/// pool; fixed batches, so the result does not depend on the thread count.
pub(crate) fn closest_batched(
    index: &dyn ClosestPrimitiveIndex,
    points: &[DVec2],
) -> Result<Vec<Closest>> {
    let chunks: Vec<Vec<Closest>> = points
        .par_chunks(BATCH)
        .map(|chunk| -> Result<Vec<Closest>> {
            let q: Vec<DVec3> = chunk.iter().map(|p| p.extend(0.0)).collect();
            let mut out = vec![
                Closest {
                    point: DVec3::ZERO,
                    primitive: 0,
                    distance: 0.0
                };
                q.len()
            ];
            index.closest(&q, &mut out)?;
            Ok(out)
        })
        .collect::<Result<_>>()?;
    Ok(chunks.concat())
}

/// Unsigned distance from each point to the nearest segment, by brute force (for tests and
/// for checking a kernel).
pub fn brute_force_distance(loops: &[Vec<DVec2>], p: DVec2) -> f64 {
    let mut best = f64::INFINITY;
    for l in loops {
        let n = l.len();
        for k in 0..n {
            best = best.min(point_segment_distance(p, l[k], l[(k + 1) % n]));
        }
    }
    best
}

/// What a node of one component learns from another component's auxiliary grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Transferred {
    /// The node is outside the other component's outer boundary (or its root box).
    Outside,
    /// Every corner of the other grid's leaf containing the node is inside the other's body:
    /// the node is blanked outright, no interpolation (thesis §2.1.2).
    Blanked,
    /// The other's wall distance, interpolated bilinearly in its leaf.
    Value(f64),
}

impl Transferred {
    pub fn value(self) -> Option<f64> {
        match self {
            Transferred::Value(v) => Some(v),
            _ => None,
        }
    }
}

/// Bilinear interpolation of the node field `values` of `tree` at each point (None outside
/// the root box). Each point costs one O(depth) descent.
pub fn interpolate_field(points: &[DVec2], tree: &QuadTree, values: &[f64]) -> Vec<Option<f64>> {
    points
        .par_iter()
        .map(|&p| tree.locate(p).map(|l| tree.interpolate(l, values, p)))
        .collect()
}

/// Transfers the signed wall distance `distance` of grid `tree` (with domain `domain`, the
/// other component's outer loops) to `points`.
pub fn transfer(
    points: &[DVec2],
    tree: &QuadTree,
    distance: &[f64],
    domain: &LoopSet,
) -> Vec<Transferred> {
    points
        .par_iter()
        .map(|&p| {
            if !domain.contains(p) {
                return Transferred::Outside;
            }
            let Some(l) = tree.locate(p) else {
                return Transferred::Outside;
            };
            let c = tree.leaf_corners(l).map(|n| distance[n as usize]);
            if c.iter().all(|&d| d < 0.0) {
                return Transferred::Blanked;
            }
            if c.iter().any(|d| d.is_infinite()) {
                // No walls (all +∞): nothing to interpolate.
                return Transferred::Value(f64::INFINITY);
            }
            Transferred::Value(tree.interpolate(l, distance, p))
        })
        .collect()
}

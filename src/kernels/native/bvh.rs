//! Closest-primitive search over 2D segments (at z = 0) and 3D triangles: a compact
//! bounding-volume hierarchy (median splits, leaves of up to [`LEAF`] primitives) searched
//! depth first, nearer child first, seeded with the previous query's answer.
//!
//! Answers are exact minima over all primitives: a node is skipped only when its box is
//! farther than the best squared distance so far, so every primitive at the minimum is seen,
//! and among equally close primitives the lowest index wins. The result therefore depends on
//! neither the traversal, the seed nor the thread count. (CGAL's AABB tree keeps whichever
//! tied primitive it meets first, which depends on its tree and hint.)

use std::fmt;

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use super::{check_indices, check_points_2d, check_points_3d, MAX_COORDINATE};
use crate::error::KernelError;
use crate::geometry::space::closest_on_triangle;
use crate::kernels::input::check_count;
use crate::kernels::{Closest, ClosestPrimitiveIndex, KernelResult};

/// Most primitives in a leaf.
const LEAF: usize = 4;

/// Queries per rayon task (and per seed chain): fixed, so work splits the same way whatever
/// the thread count (the answers would not change anyway, see the module doc).
const CHUNK: usize = 1024;

/// The coordinates a tree works in: 2D for segments (half the box arithmetic of 3D at z = 0,
/// with bit-identical answers: every z term was an exact +0), 3D for triangles.
trait Coord: Copy + Send + Sync + std::ops::Sub<Output = Self> {
    const ZERO: Self;
    fn splat(v: f64) -> Self;
    fn min(self, o: Self) -> Self;
    fn max(self, o: Self) -> Self;
    fn half_sum(self, o: Self) -> Self;
    fn length_squared(self) -> f64;
    fn axis(self, i: usize) -> f64;
    /// The axis of largest extent, ties to the lower axis.
    fn longest(self) -> usize;
    /// The query in these coordinates, and what the dropped coordinates add to a squared
    /// distance (z² for a 2D tree).
    fn from_query(q: DVec3) -> (Self, f64);
    fn to_point(self) -> DVec3;
}

impl Coord for DVec2 {
    const ZERO: Self = DVec2::ZERO;
    fn splat(v: f64) -> Self {
        DVec2::splat(v)
    }
    fn min(self, o: Self) -> Self {
        DVec2::min(self, o)
    }
    fn max(self, o: Self) -> Self {
        DVec2::max(self, o)
    }
    fn half_sum(self, o: Self) -> Self {
        0.5 * (self + o)
    }
    fn length_squared(self) -> f64 {
        DVec2::length_squared(self)
    }
    fn axis(self, i: usize) -> f64 {
        self[i]
    }
    fn longest(self) -> usize {
        // As the 3D rule with a zero z extent.
        usize::from(self.x < self.y)
    }
    fn from_query(q: DVec3) -> (Self, f64) {
        (q.truncate(), q.z * q.z)
    }
    fn to_point(self) -> DVec3 {
        self.extend(0.0)
    }
}

impl Coord for DVec3 {
    const ZERO: Self = DVec3::ZERO;
    fn splat(v: f64) -> Self {
        DVec3::splat(v)
    }
    fn min(self, o: Self) -> Self {
        DVec3::min(self, o)
    }
    fn max(self, o: Self) -> Self {
        DVec3::max(self, o)
    }
    fn half_sum(self, o: Self) -> Self {
        0.5 * (self + o)
    }
    fn length_squared(self) -> f64 {
        DVec3::length_squared(self)
    }
    fn axis(self, i: usize) -> f64 {
        self[i]
    }
    fn longest(self) -> usize {
        if self.x >= self.y && self.x >= self.z {
            0
        } else if self.y >= self.z {
            1
        } else {
            2
        }
    }
    fn from_query(q: DVec3) -> (Self, f64) {
        (q, 0.0)
    }
    fn to_point(self) -> DVec3 {
        self
    }
}

trait Primitive: Send + Sync + Copy {
    type V: Coord;
    fn bounds(&self) -> (Self::V, Self::V);
    fn closest(&self, q: Self::V) -> Self::V;
}

#[derive(Debug, Clone, Copy)]
struct Segment(DVec2, DVec2);

#[derive(Debug, Clone, Copy)]
struct Triangle(DVec3, DVec3, DVec3);

impl Primitive for Segment {
    type V = DVec2;
    fn bounds(&self) -> (DVec2, DVec2) {
        (self.0.min(self.1), self.0.max(self.1))
    }
    fn closest(&self, q: DVec2) -> DVec2 {
        closest_on_segment_2d(q, self.0, self.1)
    }
}

impl Primitive for Triangle {
    type V = DVec3;
    fn bounds(&self) -> (DVec3, DVec3) {
        (
            self.0.min(self.1).min(self.2),
            self.0.max(self.1).max(self.2),
        )
    }
    fn closest(&self, q: DVec3) -> DVec3 {
        closest_on_triangle(q, self.0, self.1, self.2)
    }
}

/// [`closest_on_segment`](crate::geometry::space::closest_on_segment) in the plane: the same operations without the z terms.
fn closest_on_segment_2d(p: DVec2, a: DVec2, b: DVec2) -> DVec2 {
    let ab = b - a;
    let l2 = ab.length_squared();
    if l2 == 0.0 {
        return a;
    }
    let t = ((p - a).dot(ab) / l2).clamp(0.0, 1.0);
    if t == 1.0 {
        b
    } else {
        a + t * ab
    }
}

/// A node: a leaf holds `order[start..start + count]`, an inner node (`count == 0`) has its
/// children at `start` and `start + 1`.
#[derive(Debug, Clone, Copy)]
struct Node<V> {
    lo: V,
    hi: V,
    start: u32,
    count: u32,
}

fn box_distance_squared<V: Coord>(lo: V, hi: V, q: V) -> f64 {
    (lo - q).max(q - hi).max(V::ZERO).length_squared()
}

struct Bvh<P: Primitive> {
    prims: Vec<P>,
    /// Primitive indices in leaf order.
    order: Vec<u32>,
    /// `prims` in leaf order (`sorted[k] = prims[order[k]]`): a leaf's primitives are
    /// contiguous in memory.
    sorted: Vec<P>,
    nodes: Vec<Node<P::V>>,
    kind: &'static str,
}

impl<P: Primitive> fmt::Debug for Bvh<P> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Bvh")
            .field("kind", &self.kind)
            .field("primitives", &self.prims.len())
            .field("nodes", &self.nodes.len())
            .finish()
    }
}

impl<P: Primitive> Bvh<P> {
    fn new(prims: Vec<P>, kind: &'static str) -> Self {
        let bounds: Vec<(P::V, P::V)> = prims.iter().map(|p| p.bounds()).collect();
        let centre: Vec<P::V> = bounds.iter().map(|(lo, hi)| lo.half_sum(*hi)).collect();
        let mut order: Vec<u32> = (0..prims.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * prims.len() / LEAF + 1);
        if !prims.is_empty() {
            nodes.push(Node {
                lo: P::V::ZERO,
                hi: P::V::ZERO,
                start: 0,
                count: 0,
            });
            // (node, range) to fill.
            let mut todo = vec![(0usize, 0usize, prims.len())];
            while let Some((node, s, e)) = todo.pop() {
                let ids = &mut order[s..e];
                let (lo, hi) = ids.iter().fold(
                    (P::V::splat(f64::INFINITY), P::V::splat(f64::NEG_INFINITY)),
                    |(lo, hi), &i| (lo.min(bounds[i as usize].0), hi.max(bounds[i as usize].1)),
                );
                nodes[node].lo = lo;
                nodes[node].hi = hi;
                if e - s <= LEAF {
                    nodes[node].start = s as u32;
                    nodes[node].count = (e - s) as u32;
                    continue;
                }
                let (clo, chi) = ids.iter().fold(
                    (P::V::splat(f64::INFINITY), P::V::splat(f64::NEG_INFINITY)),
                    |(lo, hi), &i| (lo.min(centre[i as usize]), hi.max(centre[i as usize])),
                );
                let axis = (chi - clo).longest();
                let mid = (e - s) / 2;
                // Ties by index keep the build deterministic.
                ids.select_nth_unstable_by(mid, |&i, &j| {
                    centre[i as usize]
                        .axis(axis)
                        .total_cmp(&centre[j as usize].axis(axis))
                        .then(i.cmp(&j))
                });
                let child = nodes.len();
                let blank = Node {
                    lo: P::V::ZERO,
                    hi: P::V::ZERO,
                    start: 0,
                    count: 0,
                };
                nodes.push(blank);
                nodes.push(blank);
                nodes[node].start = child as u32;
                todo.push((child, s, s + mid));
                todo.push((child + 1, s + mid, e));
            }
        }
        let sorted = order.iter().map(|&i| prims[i as usize]).collect();
        Bvh {
            prims,
            order,
            sorted,
            nodes,
            kind,
        }
    }

    /// The lowest-index primitive at the minimum squared distance, seeded with `seed`.
    fn query(&self, q3: DVec3, seed: Option<u32>) -> Closest {
        // Squared distances in the tree's coordinates; `extra` (the query's z² for a 2D tree)
        // is the same for every primitive, so it is added once at the end, in the order the
        // 3D sum x² + y² + z² would add it.
        let (q, extra) = P::V::from_query(q3);
        let mut best_id = seed.unwrap_or(self.order[0]);
        let mut best_p = self.prims[best_id as usize].closest(q);
        let mut best = (best_p - q).length_squared();
        // Median splits keep the depth ≤ 32 for u32 indices, and the stack holds at most one
        // entry per level plus one.
        let mut stack = [(0u32, 0.0f64); 64];
        stack[0] = (
            0,
            box_distance_squared(self.nodes[0].lo, self.nodes[0].hi, q),
        );
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let (n, d) = stack[top];
            if d > best {
                continue;
            }
            let node = self.nodes[n as usize];
            if node.count > 0 {
                let s = node.start as usize;
                let e = s + node.count as usize;
                for (prim, &i) in self.sorted[s..e].iter().zip(&self.order[s..e]) {
                    let p = prim.closest(q);
                    let d2 = (p - q).length_squared();
                    if d2 < best || (d2 == best && i < best_id) {
                        (best, best_id, best_p) = (d2, i, p);
                    }
                }
                continue;
            }
            let (l, r) = (node.start, node.start + 1);
            let dl = {
                let c = self.nodes[l as usize];
                box_distance_squared(c.lo, c.hi, q)
            };
            let dr = {
                let c = self.nodes[r as usize];
                box_distance_squared(c.lo, c.hi, q)
            };
            // Nearer child on top; a child farther than the best so far is never needed.
            let (near, far) = if dl <= dr {
                ((l, dl), (r, dr))
            } else {
                ((r, dr), (l, dl))
            };
            if far.1 <= best {
                stack[top] = far;
                top += 1;
            }
            if near.1 <= best {
                stack[top] = near;
                top += 1;
            }
        }
        Closest {
            point: best_p.to_point(),
            primitive: best_id,
            distance: (best + extra).sqrt(),
        }
    }
}

impl<P: Primitive> ClosestPrimitiveIndex for Bvh<P> {
    fn closest(&self, queries: &[DVec3], out: &mut [Closest]) -> KernelResult<()> {
        if queries.len() != out.len() {
            return Err(KernelError::InvalidInput(format!(
                "closest: {} queries but room for {} answers",
                queries.len(),
                out.len()
            )));
        }
        if let Some(i) = queries
            .iter()
            .position(|p| !p.is_finite() || p.abs().max_element() > MAX_COORDINATE)
        {
            return Err(KernelError::InvalidInput(format!(
                "closest: query point {i} = {} is not finite or exceeds {MAX_COORDINATE:e} in \
                 magnitude",
                queries[i]
            )));
        }
        if queries.is_empty() {
            return Ok(());
        }
        if self.prims.is_empty() {
            return Err(KernelError::InvalidInput(format!(
                "closest: the index of {} has no primitives to be closest to",
                self.kind
            )));
        }
        queries
            .par_chunks(CHUNK)
            .zip(out.par_chunks_mut(CHUNK))
            .for_each(|(q, o)| {
                let mut seed = None;
                for (q, o) in q.iter().zip(o) {
                    *o = self.query(*q, seed);
                    seed = Some(o.primitive);
                }
            });
        Ok(())
    }

    fn primitive_count(&self) -> usize {
        self.prims.len()
    }
}

pub(super) fn segments_2d(
    points: &[DVec2],
    segments: &[[u32; 2]],
) -> KernelResult<Box<dyn ClosestPrimitiveIndex>> {
    check_count(segments.len(), "segments")?;
    check_points_2d(points, MAX_COORDINATE)?;
    check_indices(segments, points.len(), "segment")?;
    let p = |i: u32| points[i as usize];
    let prims = segments.iter().map(|s| Segment(p(s[0]), p(s[1]))).collect();
    Ok(Box::new(Bvh::new(prims, "segments 2D")))
}

pub(super) fn triangles_3d(
    points: &[DVec3],
    triangles: &[[u32; 3]],
) -> KernelResult<Box<dyn ClosestPrimitiveIndex>> {
    check_count(triangles.len(), "triangles")?;
    check_points_3d(points)?;
    check_indices(triangles, points.len(), "triangle")?;
    let p = |i: u32| points[i as usize];
    let prims = triangles
        .iter()
        .map(|t| Triangle(p(t[0]), p(t[1]), p(t[2])))
        .collect();
    Ok(Box::new(Bvh::new(prims, "triangles 3D")))
}

/// The triangle hierarchy of [`triangles_3d`] for segment stabbing: the ray-parity inside
/// test of `distance::signed3` walks the boxes a segment crosses instead of every triangle.
/// Triangles keep their input index.
pub(crate) struct TriangleTree(Bvh<Triangle>);

impl fmt::Debug for TriangleTree {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl TriangleTree {
    /// The tree of `triangles` (vertex coordinates), unchecked: the caller validated them.
    pub(crate) fn new(triangles: &[[DVec3; 3]]) -> Self {
        let prims = triangles
            .iter()
            .map(|t| Triangle(t[0], t[1], t[2]))
            .collect();
        TriangleTree(Bvh::new(prims, "triangles 3D"))
    }

    /// Triangle `i`'s vertices.
    pub(crate) fn triangle(&self, i: u32) -> [DVec3; 3] {
        let t = self.0.prims[i as usize];
        [t.0, t.1, t.2]
    }

    pub(crate) fn len(&self) -> usize {
        self.0.prims.len()
    }

    /// The bounding box of every triangle, `None` when there are none.
    pub(crate) fn bounds(&self) -> Option<(DVec3, DVec3)> {
        self.0.nodes.first().map(|n| (n.lo, n.hi))
    }

    /// Calls `visit(i)` for every triangle `i` whose box, grown by `pad` on every side, the
    /// segment `p`–`q` meets (a superset of the triangles it meets: the padding absorbs the
    /// round-off of the slab test). Stops as soon as `visit` returns false; returns false
    /// then.
    pub(crate) fn stab(
        &self,
        p: DVec3,
        q: DVec3,
        pad: f64,
        mut visit: impl FnMut(u32) -> bool,
    ) -> bool {
        let nodes = &self.0.nodes;
        if nodes.is_empty() {
            return true;
        }
        let d = q - p;
        let inv = DVec3::ONE / d;
        let meets = |n: &Node<DVec3>| -> bool {
            let (lo, hi) = (n.lo - DVec3::splat(pad), n.hi + DVec3::splat(pad));
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            for a in 0..3 {
                if d[a] == 0.0 {
                    if p[a] < lo[a] || p[a] > hi[a] {
                        return false;
                    }
                    continue;
                }
                let (ta, tb) = ((lo[a] - p[a]) * inv[a], (hi[a] - p[a]) * inv[a]);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
                if t0 > t1 {
                    return false;
                }
            }
            true
        };
        let mut stack = [0u32; 64];
        let mut top = 0usize;
        if meets(&nodes[0]) {
            stack[0] = 0;
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let node = nodes[stack[top] as usize];
            if node.count > 0 {
                let s = node.start as usize;
                for &i in &self.0.order[s..s + node.count as usize] {
                    if !visit(i) {
                        return false;
                    }
                }
                continue;
            }
            for c in [node.start, node.start + 1] {
                if meets(&nodes[c as usize]) {
                    stack[top] = c;
                    top += 1;
                }
            }
        }
        true
    }
}

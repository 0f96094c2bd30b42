//! 2D spatial indexes over the edges of one closed polygon, for many queries against it:
//! [`SlabIndex`] (point in polygon by horizontal slabs) and [`PolygonEdgeGrid`] (edges on a
//! uniform grid, for contact tests against small cells).

use glam::DVec2;

use super::plane::{bbox, crosses, segments_touch};
use super::FastMap;

/// [`point_in_polygon`] for many points against one polygon: its edges bucketed by horizontal
/// slabs. An edge toggles the parity only for p.y in [min y, max y) of the edge, so only the
/// edges of p's slab are tested, by the same predicate, and the parity is the same.
#[derive(Debug)]
pub struct SlabIndex<'a> {
    poly: &'a [DVec2],
    lo: f64,
    /// Slab height; 0 for one slab.
    h: f64,
    last: usize,
    /// Edges (index k: poly[k] → poly[k + 1]) of slab s: `edges[start[s]..start[s + 1]]`.
    start: Vec<u32>,
    edges: Vec<u32>,
}

impl<'a> SlabIndex<'a> {
    pub fn new(poly: &'a [DVec2]) -> Self {
        let n = poly.len();
        let (lo, hi) = bbox(poly);
        let finite = poly.iter().all(|q| q.is_finite());
        Self::with_slabs(poly, if finite && hi.y > lo.y { n.max(1) } else { 1 })
    }

    fn with_slabs(poly: &'a [DVec2], slabs: usize) -> Self {
        let n = poly.len();
        let (lo, hi) = bbox(poly);
        let h = if slabs > 1 {
            (hi.y - lo.y) / slabs as f64
        } else {
            0.0
        };
        let mut idx = SlabIndex {
            poly,
            lo: lo.y,
            h,
            last: slabs - 1,
            start: vec![0; slabs + 1],
            edges: Vec::new(),
        };
        let range = |idx: &Self, k: usize| {
            let (a, b) = (poly[k], poly[(k + 1) % n]);
            (idx.slab(a.y.min(b.y)), idx.slab(a.y.max(b.y)))
        };
        for k in 0..n {
            let (s0, s1) = range(&idx, k);
            for s in s0..=s1 {
                idx.start[s + 1] += 1;
            }
        }
        for s in 0..slabs {
            idx.start[s + 1] += idx.start[s];
        }
        // Edges spanning many slabs (a comb of tall teeth) would make the index quadratic:
        // one slab is the plain scan.
        if slabs > 1 && idx.start[slabs] as usize > 16 * n + 64 {
            return Self::with_slabs(poly, 1);
        }
        let mut fill = idx.start.clone();
        idx.edges = vec![0; idx.start[slabs] as usize];
        for k in 0..n {
            let (s0, s1) = range(&idx, k);
            for s in s0..=s1 {
                idx.edges[fill[s] as usize] = k as u32;
                fill[s] += 1;
            }
        }
        idx
    }

    /// Monotone in y, so an edge's slabs [slab(min y), slab(max y)] hold every p.y it can
    /// toggle for.
    fn slab(&self, y: f64) -> usize {
        if self.h > 0.0 {
            (((y - self.lo) / self.h).floor().max(0.0) as usize).min(self.last)
        } else {
            0
        }
    }

    /// Equal to `point_in_polygon(p, poly)`.
    pub fn contains(&self, p: DVec2) -> bool {
        let n = self.poly.len();
        let s = self.slab(p.y);
        let mut inside = false;
        for &k in &self.edges[self.start[s] as usize..self.start[s + 1] as usize] {
            let k = k as usize;
            inside ^= crosses(p, self.poly[k], self.poly[(k + 1) % n]);
        }
        inside
    }
}

/// Uniform grid over the edges of one closed polygon, for touch tests against small cells.
#[derive(Debug)]
pub struct PolygonEdgeGrid<'a> {
    poly: &'a [DVec2],
    lo: DVec2,
    cell: f64,
    nx: i64,
    ny: i64,
    buckets: FastMap<(i64, i64), Vec<u32>>,
}

impl<'a> PolygonEdgeGrid<'a> {
    pub fn new(poly: &'a [DVec2]) -> Self {
        let (lo, hi) = bbox(poly);
        let n = poly.len().max(1);
        let mean = (0..n)
            .map(|k| (poly[(k + 1) % n] - poly[k]).length())
            .sum::<f64>()
            / n as f64;
        let ext = (hi - lo).max_element();
        let cell = mean.max(ext / 1024.0).max(f64::MIN_POSITIVE);
        let nx = ((hi.x - lo.x) / cell).floor() as i64;
        let ny = ((hi.y - lo.y) / cell).floor() as i64;
        let mut g = PolygonEdgeGrid {
            poly,
            lo,
            cell,
            nx,
            ny,
            buckets: FastMap::default(),
        };
        for k in 0..n {
            let (a, b) = (poly[k], poly[(k + 1) % n]);
            let (i0, j0) = g.ij(a.min(b));
            let (i1, j1) = g.ij(a.max(b));
            for i in i0..=i1 {
                for j in j0..=j1 {
                    g.buckets.entry((i, j)).or_default().push(k as u32);
                }
            }
        }
        g
    }

    fn ij(&self, p: DVec2) -> (i64, i64) {
        let q = (p - self.lo) / self.cell;
        (
            (q.x.floor() as i64).clamp(0, self.nx),
            (q.y.floor() as i64).clamp(0, self.ny),
        )
    }

    /// True when an edge of the closed polygon `p` touches an edge of the grid's polygon.
    pub fn touches_polygon(&self, p: &[DVec2]) -> bool {
        let (lo, hi) = bbox(p);
        let (i0, j0) = self.ij(lo);
        let (i1, j1) = self.ij(hi);
        let n = self.poly.len();
        let m = p.len();
        for i in i0..=i1 {
            for j in j0..=j1 {
                let Some(items) = self.buckets.get(&(i, j)) else {
                    continue;
                };
                for &k in items {
                    let (a, b) = (self.poly[k as usize], self.poly[(k as usize + 1) % n]);
                    for s in 0..m {
                        if segments_touch(a, b, p[s], p[(s + 1) % m]) {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::plane::point_in_polygon;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn slab_index_agrees_with_the_plain_crossing_test() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut polys: Vec<Vec<DVec2>> = Vec::new();
        for n in [3usize, 5, 17, 200] {
            // Star-shaped with random radii, some vertices sharing a y (grid-snapped).
            polys.push(
                (0..n)
                    .map(|k| {
                        let a = std::f64::consts::TAU * k as f64 / n as f64;
                        let r = rng.gen_range(0.3..1.0);
                        let p = r * DVec2::new(a.cos(), a.sin());
                        (p * 16.0).round() / 16.0
                    })
                    .collect(),
            );
        }
        // A comb of tall teeth (edges spanning every slab: the one-slab fallback).
        let mut comb = Vec::new();
        for k in 0..60 {
            comb.push(DVec2::new(k as f64, 0.0));
            comb.push(DVec2::new(k as f64 + 0.5, 10.0));
        }
        comb.push(DVec2::new(60.0, -1.0));
        comb.push(DVec2::new(0.0, -1.0));
        polys.push(comb);
        // Degenerate: all on one horizontal line.
        polys.push(vec![DVec2::ZERO, DVec2::X, DVec2::new(2.0, 0.0)]);
        let mut tested = 0;
        let mut inside = 0;
        for poly in &polys {
            let idx = SlabIndex::new(poly);
            let (lo, hi) = bbox(poly);
            let pad = DVec2::splat(0.5);
            for k in 0..4000 {
                let p = if k % 4 == 0 {
                    // Exactly at a vertex's y (the half-open slab bounds).
                    let v = poly[rng.gen_range(0..poly.len())];
                    DVec2::new(rng.gen_range(lo.x - 0.5..hi.x + 0.5), v.y)
                } else {
                    DVec2::new(
                        rng.gen_range(lo.x - pad.x..hi.x + pad.x),
                        rng.gen_range(lo.y - pad.y..hi.y + pad.y),
                    )
                };
                let want = point_in_polygon(p, poly);
                assert_eq!(idx.contains(p), want, "{p:?}");
                tested += 1;
                inside += want as usize;
            }
        }
        // Both answers occur (the test is not all-outside).
        assert!(
            inside > tested / 10 && inside < tested,
            "{inside} of {tested}"
        );
    }
}

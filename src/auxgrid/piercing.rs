//! Wall piercing (thesis §2.1.1.1, fig. 2.3): x- and y-constant lines at spacing h cut the
//! wall edges. The wall vertices may be unevenly spaced (cosine clustering at a leading
//! edge); the pierce points are evenly spaced in x and y, so they guarantee a minimum pixel
//! size along the whole wall, and they carry the wall tangent for the Voronoi filter.

use glam::DVec2;

/// One intersection of a grid line with a wall edge.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PiercePoint {
    pub point: DVec2,
    /// Unit tangent of the wall edge that was hit, in the loop's direction (fluid on the left).
    pub tangent: DVec2,
    /// Index of the loop (wall) in the list given to [`pierce`].
    pub wall: usize,
    /// Index of the edge in that loop (edge k joins vertex k and k + 1).
    pub edge: usize,
}

/// Grid lines `x = origin.x + (i + ½)·h` and `y = origin.y + (j + ½)·h`, for all integers
/// i, j. The half-step offset puts the lines on the centre lines of the quadtree cells of
/// size h whose corners lie on `origin + h·ℤ²`, so each pierce point falls strictly inside
/// one column (row) of such cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PierceGrid {
    pub origin: DVec2,
    pub h: f64,
}

impl PierceGrid {
    /// Line coordinate of index `i` along an axis with origin `o`.
    pub fn line(&self, o: f64, i: i64) -> f64 {
        o + (i as f64 + 0.5) * self.h
    }
}

/// Intersects the grid lines with the edges of the closed polyline `wall` (vertex list, the
/// closing edge implied). An edge a→b meets the line x = c when (a.x < c) ≠ (b.x < c): the
/// half-open rule counts a line through a vertex once, so on a closed loop every line
/// meets the loop an even number of times. Zero-length edges are skipped.
pub fn pierce_loop(wall: &[DVec2], wall_id: usize, grid: &PierceGrid, out: &mut Vec<PiercePoint>) {
    let n = wall.len();
    if n < 2 || grid.h.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return;
    }
    for k in 0..n {
        let (a, b) = (wall[k], wall[(k + 1) % n]);
        let d = b - a;
        let len = d.length();
        if len == 0.0 || !len.is_finite() {
            continue;
        }
        let tangent = d / len;
        for axis in 0..2 {
            let (ac, bc) = if axis == 0 { (a.x, b.x) } else { (a.y, b.y) };
            let o = if axis == 0 {
                grid.origin.x
            } else {
                grid.origin.y
            };
            let (lo, hi) = (ac.min(bc), ac.max(bc));
            // Candidate indices: lines with lo ≤ c ≤ hi, checked by the exact rule below.
            let i0 = ((lo - o) / grid.h - 0.5).floor() as i64 - 1;
            let i1 = ((hi - o) / grid.h - 0.5).ceil() as i64 + 1;
            for i in i0..=i1 {
                let c = grid.line(o, i);
                if (ac < c) == (bc < c) {
                    continue;
                }
                let t = (c - ac) / (bc - ac);
                let mut p = a + d * t;
                // Exactly on the line (round-off would put it a ulp off).
                if axis == 0 {
                    p.x = c;
                } else {
                    p.y = c;
                }
                out.push(PiercePoint {
                    point: p,
                    tangent,
                    wall: wall_id,
                    edge: k,
                });
            }
        }
    }
}

/// Pierces every loop with its own grid (one spacing per wall, set from that wall's edges).
pub fn pierce(loops: &[Vec<DVec2>], grids: &[PierceGrid]) -> Vec<PiercePoint> {
    let mut out = Vec::new();
    for (w, (l, g)) in loops.iter().zip(grids).enumerate() {
        pierce_loop(l, w, g, &mut out);
    }
    out
}

/// How the pierce spacing follows from a loop's edge lengths.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Spacing {
    /// The median edge length of the loop: robust to the few tiny edges of a clustered
    /// leading or trailing edge, which would otherwise set a needlessly fine grid everywhere.
    #[default]
    Median,
    /// The shortest edge length of the loop.
    Min,
    /// A fixed spacing (model units) for every loop.
    Fixed(f64),
}

/// The target spacing of one closed loop under `rule` (None for an empty or degenerate loop).
pub fn loop_spacing(wall: &[DVec2], rule: Spacing) -> Option<f64> {
    if let Spacing::Fixed(h) = rule {
        return (h.is_finite() && h > 0.0).then_some(h);
    }
    let n = wall.len();
    let mut lens: Vec<f64> = (0..n)
        .map(|k| (wall[(k + 1) % n] - wall[k]).length())
        .filter(|l| *l > 0.0 && l.is_finite())
        .collect();
    if lens.is_empty() {
        return None;
    }
    lens.sort_by(f64::total_cmp);
    Some(match rule {
        Spacing::Min => lens[0],
        _ => lens[lens.len() / 2],
    })
}

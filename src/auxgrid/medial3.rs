//! Medial-surface refinement in 3D (thesis §2.2.1.2, figs. 2.24–2.25): the 3D counterpart of
//! [`super::medial`]. An octree cell across the medial surface of a body (its mid-surface, or
//! the surface half-way between two bodies or the two sides of a cove) has corners nearest to
//! different parts of the wall, so the trilinear interpolation of the wall distance inside it
//! is wrong. The Voronoi diagram of the wall's pierce points approximates the medial surface;
//! the facets dual to Delaunay edges that cross from one part of the wall to another are kept
//! and sampled into refinement targets for the octree.
//!
//! **Filter.** In 2D ([`super::medial::separates_wall_parts`]) an edge is kept when, at both
//! ends, the angle α ∈ [0, π] between the edge and the wall tangent lies in
//! [θπ, (1 − θ)π]. Since sin α = |ê·n| (n the wall normal), that is exactly: the angle between
//! the edge and the wall *line*, β = asin |ê·n| ∈ [0, π/2], is at least θπ. In 3D the wall line
//! becomes the plane of the wall facet the point was pierced on, so the 3D filter is the same
//! statement with n the facet's unit normal: the angle between the edge and the facet plane
//! (90° minus its angle to the normal) is at least θπ at both ends ([`separates_wall_parts3`]).
//! It is unsigned, as in 2D, so the medial surfaces inside bodies and outside them (between
//! bodies, in coves, and the bisector planes leaving convex edges, which 2D refines too as
//! rays) are all kept.
//!
//! **Side clip** (beyond the thesis; `side_clip`, on by default). Pierce points sample the
//! faces next to a convex edge but not the edge itself, so the chords between the two faces
//! pass the filter and their Voronoi facets run out of the body along the edge's bisector,
//! although outside a convex edge the distance has no ridge (its nearest point is the edge).
//! Those facets are pure artefacts, tilted by whatever the pierce rows' offsets from the edge
//! happen to be (up to 66° instead of 45° at a cube edge, 0.6 units off the diagonal plane
//! one unit out), and refining along every convex edge of an aircraft up to the octree's
//! faces costs cells for nothing. A true medial facet lies on the side of the wall that its
//! Delaunay edge crosses: a chord that enters the body at both ends (a thin body's
//! mid-surface) has its medial surface inside, one that leaves into the fluid at both ends (a
//! gap between bodies, a cove) outside. So each facet is clipped to the half-spaces behind
//! (or in front of) both ends' facet planes; edges entering at one end and leaving at the
//! other are kept whole.
//!
//! **Target sizes.** 2D refines the cells along its kept Voronoi segments to the finest wall
//! spacing h, all the way to the quadtree's edge. A surface refined to h up to the octree's
//! faces would cost (L/h)² cells per facet strip (a wing's trailing-edge bisector: millions),
//! so 3D grades: a sample p on the facet of edge (a, b) gets the size
//! max(h, `size_scale`·|p − a|), where |p − a| = |p − b| is p's distance to its nearest pierce
//! points, i.e. the local half-thickness of the body or gap (never below |ab|/2). Near the
//! wall this is h, as in 2D; far from it the cells grow with the distance, which bounds the
//! interpolation error across the ridge by about `size_scale`/2 of the distance itself.
//! `size_scale = 0` gives 2D's rule (h everywhere).

use glam::DVec3;

use crate::error::KernelError;
use crate::kernels::{Delaunay3, KernelResult, VoronoiFacet3};

/// Options of the 3D medial-surface targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MedialOptions3 {
    /// The α filter, as 2D's `--alpha`: an edge is kept when at both ends its angle to the
    /// wall facet's plane is at least `threshold`·π. The thesis uses 0.05. In [0, 0.5].
    pub threshold: f64,
    /// Target size = max(h, `size_scale` · distance to the nearest pierce points); 0 refines
    /// the whole kept surface to h, as 2D does. Finite, ≥ 0.
    pub size_scale: f64,
    /// Refuse (with an error naming the fixes) to return more targets than this, rather than
    /// exhausting the octree's memory. Each target refines at least one octree cell.
    pub max_targets: usize,
    /// Keep of each facet only the side of the wall its Delaunay edge lies on (see the module
    /// doc); false keeps whole facets, as the thesis and 2D do.
    pub side_clip: bool,
}

impl Default for MedialOptions3 {
    fn default() -> Self {
        MedialOptions3 {
            threshold: 0.05,
            size_scale: 0.25,
            max_targets: 2_000_000,
            side_clip: true,
        }
    }
}

/// The angle in [0, π/2] between the segment `from`→`to` and the plane with unit normal
/// `normal` through `from` (0 for a segment in the plane, π/2 along the normal; 0 for a
/// zero-length segment).
pub fn facet_angle(from: DVec3, normal: DVec3, to: DVec3) -> f64 {
    let e = (to - from).normalize_or_zero();
    e.dot(normal).abs().clamp(0.0, 1.0).asin()
}

/// Whether the Delaunay edge between pierce points `a` (facet normal `na`) and `b` (`nb`)
/// crosses from one part of the wall to another: its angle to the wall facet's plane is at
/// least `threshold`·π at both ends (see the module doc for why this is 2D's filter).
pub fn separates_wall_parts3(a: DVec3, na: DVec3, b: DVec3, nb: DVec3, threshold: f64) -> bool {
    let lo = threshold * std::f64::consts::PI;
    facet_angle(a, na, b) >= lo && facet_angle(b, nb, a) >= lo
}

/// Refinement targets on the medial surface: points with a target cell size.
///
/// `points` are the wall pierce points, `normals[i]` the unit normal of the wall facet point
/// i was pierced on (outward from the body; only its line matters), `h` the pierce spacing,
/// [`lo`, `hi`] the octree's box (unbounded facets, and bounded ones reaching out of it, are
/// clipped there). Each kept Voronoi facet is clipped, fan-triangulated and its triangles
/// bisected until each is at most ¾ of its smallest target size across, and one target is
/// placed at each final triangle's centroid: every point of a kept facet is within half its
/// local target size of a target, and neighbouring targets are at most one size apart.
/// Targets closer than h/2 (in a grid of that size anchored at `lo`) are merged, keeping the
/// smaller size. The order is deterministic (Delaunay edge order, then subdivision order).
///
/// Errors: mismatched lengths, a non-finite point or normal or a zero normal (by index), a
/// bad `h`, box or option, the kernel's own errors, and more than `opts.max_targets` targets.
pub fn medial_targets(
    points: &[DVec3],
    normals: &[DVec3],
    h: f64,
    lo: DVec3,
    hi: DVec3,
    opts: &MedialOptions3,
    dt: &dyn Delaunay3,
) -> KernelResult<Vec<(DVec3, f64)>> {
    check_inputs(points, normals, h, lo, hi, opts)?;
    if points.len() < 2 {
        return Ok(Vec::new());
    }
    let tri = dt.delaunay3(points)?;
    let mut targets = Targets::new(lo, h, opts.max_targets);
    let diag = (hi - lo).length();
    let centre = 0.5 * (lo + hi);
    for (e, facet) in tri.edges.iter().zip(&tri.voronoi) {
        let (ia, ib) = (e[0] as usize, e[1] as usize);
        let (a, b) = (points[ia], points[ib]);
        let (na, nb) = (normals[ia].normalize(), normals[ib].normalize());
        if !separates_wall_parts3(a, na, b, nb, opts.threshold) {
            continue;
        }
        let mut polygon = clip_to_box(truncated_polygon(facet, diag, centre), lo, hi);
        if opts.side_clip {
            // Which side of the wall the chord a→b leaves from, at each end.
            let (sa, sb) = ((b - a).dot(na), (a - b).dot(nb));
            if sa < 0.0 && sb < 0.0 {
                polygon = clip_half_space(polygon, a, -na);
                polygon = clip_half_space(polygon, b, -nb);
            } else if sa > 0.0 && sb > 0.0 {
                polygon = clip_half_space(polygon, a, na);
                polygon = clip_half_space(polygon, b, nb);
            }
        }
        if polygon.is_empty() {
            continue;
        }
        let size = |p: DVec3| h.max(opts.size_scale * (p - a).length());
        let half = 0.5 * (b - a).length();
        let n = polygon.len();
        let fan: Vec<[DVec3; 3]> = match n {
            1 => vec![[polygon[0]; 3]],
            2 => vec![[polygon[0], polygon[1], polygon[1]]],
            _ => (1..n - 1)
                .map(|k| [polygon[0], polygon[k], polygon[k + 1]])
                .collect(),
        };
        for t in fan {
            sample_triangle(t, a, half, h, opts.size_scale, &size, &mut targets)?;
        }
    }
    Ok(targets.out)
}

fn check_inputs(
    points: &[DVec3],
    normals: &[DVec3],
    h: f64,
    lo: DVec3,
    hi: DVec3,
    opts: &MedialOptions3,
) -> KernelResult<()> {
    let bad = |msg: String| Err(KernelError::InvalidInput(msg));
    if points.len() != normals.len() {
        return bad(format!(
            "medial targets: {} pierce points but {} normals",
            points.len(),
            normals.len()
        ));
    }
    crate::kernels::input::check_points_3d(points, crate::kernels::input::MAX_COORDINATE)?;
    if let Some(i) = normals
        .iter()
        .position(|n| !n.is_finite() || n.length_squared() == 0.0)
    {
        return bad(format!(
            "medial targets: the normal {} of pierce point {i} is not a finite non-zero vector",
            normals[i]
        ));
    }
    if !(h.is_finite() && h > 0.0) {
        return bad(format!(
            "medial targets: pierce spacing h = {h} must be positive"
        ));
    }
    if !(lo.is_finite() && hi.is_finite() && lo.cmplt(hi).all()) {
        return bad(format!(
            "medial targets: the box {lo}..{hi} is not a finite box of positive size"
        ));
    }
    if !(0.0..=0.5).contains(&opts.threshold) {
        return bad(format!(
            "medial targets: threshold = {} must be in [0, 0.5]",
            opts.threshold
        ));
    }
    if !(opts.size_scale.is_finite() && opts.size_scale >= 0.0) {
        return bad(format!(
            "medial targets: size_scale = {} must be finite and not negative",
            opts.size_scale
        ));
    }
    Ok(())
}

/// The facet as a convex polygon: itself when bounded; an unbounded one truncated far enough
/// out (`far` beyond the box) that the truncation lies outside the box, with a third far point
/// between the two rays so the truncating chord stays out even when they diverge.
fn truncated_polygon(facet: &VoronoiFacet3, diag: f64, centre: DVec3) -> Vec<DVec3> {
    let mut poly = facet.polygon.clone();
    let (Some([d0, d1]), Some(&first), Some(&last)) =
        (facet.rays, facet.polygon.first(), facet.polygon.last())
    else {
        return poly;
    };
    let reach = poly
        .iter()
        .map(|p| (*p - centre).length())
        .fold(0.0, f64::max);
    let far = 4.0 * (diag + reach);
    if d1 != DVec3::ZERO {
        poly.push(last + far * d1);
    }
    let mid = (d0 + d1).normalize_or_zero();
    if mid != DVec3::ZERO {
        poly.push(0.5 * (first + last) + far * mid);
    }
    if d0 != DVec3::ZERO {
        poly.push(first + far * d0);
    }
    poly
}

/// The part of a convex polygon where (p − `origin`)·`normal` ≥ 0 (Sutherland–Hodgman).
fn clip_half_space(poly: Vec<DVec3>, origin: DVec3, normal: DVec3) -> Vec<DVec3> {
    let side: Vec<f64> = poly.iter().map(|p| (*p - origin).dot(normal)).collect();
    if side.iter().all(|&s| s >= 0.0) {
        return poly;
    }
    let mut next = Vec::with_capacity(poly.len() + 1);
    for k in 0..poly.len() {
        let j = (k + 1) % poly.len();
        let (p, q, sp, sq) = (poly[k], poly[j], side[k], side[j]);
        if sp >= 0.0 {
            next.push(p);
        }
        if (sp >= 0.0) != (sq >= 0.0) {
            next.push(p + (q - p) * (sp / (sp - sq)));
        }
    }
    next
}

/// Sutherland–Hodgman against the six faces of the box.
fn clip_to_box(mut poly: Vec<DVec3>, lo: DVec3, hi: DVec3) -> Vec<DVec3> {
    for axis in 0..3 {
        for (bound, keep_above) in [(lo[axis], true), (hi[axis], false)] {
            if poly.is_empty() {
                return poly;
            }
            let inside = |p: &DVec3| {
                if keep_above {
                    p[axis] >= bound
                } else {
                    p[axis] <= bound
                }
            };
            let mut next = Vec::with_capacity(poly.len() + 2);
            for k in 0..poly.len() {
                let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
                let (ip, iq) = (inside(&p), inside(&q));
                if ip {
                    next.push(p);
                }
                if ip != iq {
                    let t = (bound - p[axis]) / (q[axis] - p[axis]);
                    let mut x = p + (q - p) * t;
                    x[axis] = bound;
                    next.push(x);
                }
            }
            poly = next;
        }
    }
    poly
}

/// Bisects the triangle's longest edge until every piece is at most ¾ of its smallest target
/// size across, then places a target at each piece's centroid. The size at a point p is
/// `size(p)` = max(h, scale·|p − a|); over a piece it is at least
/// max(h, scale·max(`half`, min over the corners of |v − a| − diameter)), because |p − a| is
/// 1-Lipschitz and at least half the edge on the bisector plane.
fn sample_triangle(
    t: [DVec3; 3],
    a: DVec3,
    half: f64,
    h: f64,
    scale: f64,
    size: &dyn Fn(DVec3) -> f64,
    targets: &mut Targets,
) -> KernelResult<()> {
    // Longest-edge bisection halves the diameter at least every three levels, so 180 levels
    // resolve a piece to 2^-60 of its size: only reached when h is below the round-off of
    // the coordinates, where one more target per piece is all that can be done.
    const MAX_DEPTH: u32 = 180;
    let mut stack = vec![(t, 0u32)];
    while let Some(([p, q, r], depth)) = stack.pop() {
        let lens = [(q - p).length(), (r - q).length(), (p - r).length()];
        let diam = lens[0].max(lens[1]).max(lens[2]);
        let nearest = (p - a).length().min((q - a).length()).min((r - a).length());
        let smallest = h.max(scale * half.max(nearest - diam));
        if diam <= 0.75 * smallest || depth >= MAX_DEPTH {
            let c = (p + q + r) / 3.0;
            targets.push(c, size(c))?;
            continue;
        }
        // Longest edge first, split at its midpoint; children pushed so the first is popped
        // first (a fixed order keeps the output deterministic).
        let (u, v, w) = if lens[0] >= lens[1] && lens[0] >= lens[2] {
            (p, q, r)
        } else if lens[1] >= lens[2] {
            (q, r, p)
        } else {
            (r, p, q)
        };
        let m = 0.5 * (u + v);
        stack.push(([m, v, w], depth + 1));
        stack.push(([u, m, w], depth + 1));
    }
    Ok(())
}

/// Targets merged on a grid of cell h/2, in first-insertion order.
struct Targets {
    lo: DVec3,
    cell: f64,
    max: usize,
    index: std::collections::HashMap<[i64; 3], usize, foldhash::fast::FixedState>,
    out: Vec<(DVec3, f64)>,
}

impl Targets {
    fn new(lo: DVec3, h: f64, max: usize) -> Self {
        Targets {
            lo,
            cell: 0.5 * h,
            max,
            index: Default::default(),
            out: Vec::new(),
        }
    }

    fn push(&mut self, p: DVec3, size: f64) -> KernelResult<()> {
        let g = ((p - self.lo) / self.cell).floor();
        let key = [g.x as i64, g.y as i64, g.z as i64];
        if let Some(&k) = self.index.get(&key) {
            self.out[k].1 = self.out[k].1.min(size);
            return Ok(());
        }
        if self.out.len() >= self.max {
            return Err(KernelError::InvalidInput(format!(
                "the 3D medial-surface refinement would place more than {} octree targets: \
                 use a coarser wall spacing, a larger medial size scale, or --no-medial",
                self.max
            )));
        }
        self.index.insert(key, self.out.len());
        self.out.push((p, size));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn facet_angle_is_the_2d_alpha_filter_in_a_plane() {
        // In the plane z = 0 with the wall along x (normal y), the 3D angle to the facet
        // plane y = 0 passes exactly when 2D's α to the tangent x passes.
        let n = DVec3::Y;
        for k in 0..=36 {
            let t = k as f64 * std::f64::consts::PI / 36.0;
            let to = DVec3::new(t.cos(), t.sin(), 0.0);
            let alpha = t; // 2D: angle to the tangent (1, 0)
            let two_d =
                (0.05 * std::f64::consts::PI..=0.95 * std::f64::consts::PI).contains(&alpha);
            let three_d = facet_angle(DVec3::ZERO, n, to) >= 0.05 * std::f64::consts::PI;
            assert_eq!(two_d, three_d, "angle {t}");
        }
    }

    #[test]
    fn clipping_keeps_the_part_inside_the_box() {
        let square = vec![
            DVec3::new(-1.0, -1.0, 0.5),
            DVec3::new(3.0, -1.0, 0.5),
            DVec3::new(3.0, 3.0, 0.5),
            DVec3::new(-1.0, 3.0, 0.5),
        ];
        let c = clip_to_box(square, DVec3::ZERO, DVec3::ONE);
        let area: f64 = (1..c.len() - 1)
            .map(|k| 0.5 * (c[k] - c[0]).cross(c[k + 1] - c[0]).length())
            .sum();
        assert!((area - 1.0).abs() < 1e-12, "{area}");
        assert!(clip_to_box(vec![DVec3::splat(2.0)], DVec3::ZERO, DVec3::ONE).is_empty());
    }

    #[test]
    fn sampling_covers_a_triangle_at_the_target_spacing() {
        let mut t = Targets::new(DVec3::splat(-1.0), 0.01, 1_000_000);
        let tri = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let size = |_: DVec3| 0.1;
        sample_triangle(tri, DVec3::new(0.0, 0.0, 5.0), 5.0, 0.1, 0.0, &size, &mut t).unwrap();
        // Every point of the triangle is within half a size (0.05) of a target.
        for i in 0..=20 {
            for j in 0..=(20 - i) {
                let p = DVec3::new(i as f64 / 20.0, j as f64 / 20.0, 0.0);
                let d = t
                    .out
                    .iter()
                    .map(|(q, _)| (*q - p).length())
                    .fold(f64::INFINITY, f64::min);
                assert!(d <= 0.05 + 1e-12, "{p}: {d}");
            }
        }
        // ... and not grossly more targets than the area needs (0.5 / (0.075² √3/4) ≈ 205).
        assert!(t.out.len() < 600, "{}", t.out.len());
    }

    #[test]
    fn targets_cap_is_an_error_naming_the_fix() {
        let mut t = Targets::new(DVec3::ZERO, 0.01, 3);
        for k in 0..3 {
            t.push(DVec3::splat(k as f64), 1.0).unwrap();
        }
        t.push(DVec3::splat(0.001), 0.5).unwrap(); // merged with the first
        assert_eq!(t.out[0].1, 0.5);
        let e = t.push(DVec3::splat(9.0), 1.0).unwrap_err().to_string();
        assert!(
            e.contains("more than 3") && e.contains("--no-medial"),
            "{e}"
        );
    }
}

//! Medial-axis refinement (thesis §2.1.2, figs. 2.6–2.7): a big auxiliary cell across the
//! camber line of a thin body has corners nearest to different sides of the wall, so the
//! bilinear interpolation of the wall distance inside it is wrong. The Voronoi diagram of the
//! pierce points approximates the medial axis; the edges that separate different parts of the
//! wall are kept and the cells they cross are refined.

use glam::DVec2;

use super::piercing::PiercePoint;
use super::quadtree::{clip_segment, Square};
use crate::kernels::{Delaunay2, VoronoiEdge};
use crate::Result;

/// The angle α at one end of a Delaunay edge: the unsigned angle in [0, π] between the edge
/// (pointing to the other end) and the wall tangent at that end.
pub fn alpha(from: &PiercePoint, to: &PiercePoint) -> f64 {
    let e = (to.point - from.point).normalize_or_zero();
    e.dot(from.tangent).clamp(-1.0, 1.0).acos()
}

/// Whether the Delaunay edge between `a` and `b` separates two different parts of the wall.
///
/// The thesis (fig. 2.7.b) gives each Delaunay edge two angles, one at each end, between the
/// edge and the wall edge that end was pierced on. Both small (or both near π) means the two
/// points are neighbours on the same stretch of wall; near π/2 means the edge crosses the
/// body (or a gap) from one side to another. The thesis filters out the Voronoi edges
/// "associated to angles α < 0.05π or α > 0.95π"; we read that as: an edge is removed as soon
/// as ONE of its two angles is out of range, so it is kept only when BOTH angles lie in
/// [`threshold`·π, (1 − `threshold`)·π]. This is the stricter reading; it still keeps the
/// medial axis of a blunt corner (both angles ≈ π/4 for the diagonal of a right-angled
/// corner) and drops the edges between close points of one gently curved stretch.
pub fn separates_wall_parts(a: &PiercePoint, b: &PiercePoint, threshold: f64) -> bool {
    let lo = threshold * std::f64::consts::PI;
    let hi = (1.0 - threshold) * std::f64::consts::PI;
    let ok = |x: f64| x >= lo && x <= hi;
    ok(alpha(a, b)) && ok(alpha(b, a))
}

/// The kept Voronoi edges of the pierce points, as segments clipped to `clip` (rays and
/// lines are cut at the box, as the quadtree ends there). `threshold` is the α filter of
/// [`separates_wall_parts`] (the thesis uses 0.05).
///
/// Pierce points of one straight wall edge are collinear up to round-off; the Delaunay
/// kernel must (and the CGAL backend does) give finite circumcentres for the slivers they form.
pub fn medial_segments(
    pierce: &[PiercePoint],
    delaunay: &dyn Delaunay2,
    threshold: f64,
    clip: &Square,
) -> Result<Vec<[DVec2; 2]>> {
    if pierce.len() < 2 {
        return Ok(Vec::new());
    }
    let pts: Vec<DVec2> = pierce.iter().map(|p| p.point).collect();
    let dt = delaunay.delaunay(&pts)?;
    let mut out = Vec::new();
    for (e, v) in dt.edges.iter().zip(&dt.voronoi) {
        let (a, b) = (&pierce[e[0] as usize], &pierce[e[1] as usize]);
        if !separates_wall_parts(a, b, threshold) {
            continue;
        }
        let (p, q) = match *v {
            VoronoiEdge::Segment(p, q) => (p, q),
            VoronoiEdge::Ray { origin, direction } => {
                let far = 2.0 * clip.size + (origin - clip.centre()).length();
                (origin, origin + direction.normalize_or_zero() * far)
            }
            VoronoiEdge::Line { point, direction } => {
                let far = 2.0 * clip.size + (point - clip.centre()).length();
                let d = direction.normalize_or_zero() * far;
                (point - d, point + d)
            }
        };
        if let Some((t0, t1)) = clip_segment(p, q, clip.lo, clip.hi()) {
            out.push([p + (q - p) * t0, p + (q - p) * t1]);
        }
    }
    Ok(out)
}

//! 2D predicates: orientation with Shewchuk's static error bound (`None` where f64 cannot
//! decide), closed-segment contact, point in polygon (open and closed), point–segment and
//! polygon–polygon distances, axis-aligned boxes. The filtered predicates err on the side of
//! contact: an undecidable sign counts as touching, so a caller removing what touches can
//! only remove more, never leave an overlap.

use glam::DVec2;

/// Orientation of (a, b, c) with Shewchuk's static error bound: `Some(sign)` when the sign
/// is certain (0 only for an exact zero with exact differences), `None` when the f64
/// determinant cannot decide.
pub fn orient(a: DVec2, b: DVec2, c: DVec2) -> Option<f64> {
    let l = (a.x - c.x) * (b.y - c.y);
    let r = (a.y - c.y) * (b.x - c.x);
    let det = l - r;
    let bound = (3.0 + 16.0 * f64::EPSILON) * f64::EPSILON * (l.abs() + r.abs());
    if det > bound {
        Some(1.0)
    } else if det < -bound {
        Some(-1.0)
    } else if l == 0.0 && r == 0.0 {
        Some(0.0)
    } else {
        None
    }
}

/// True when closed segments ab and cd share a point, or the predicates cannot tell.
pub fn segments_touch(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    let (Some(o1), Some(o2), Some(o3), Some(o4)) = (o1, o2, o3, o4) else {
        // Nearly collinear: touching if the boxes meet.
        return boxes_overlap(a.min(b), a.max(b), c.min(d), c.max(d));
    };
    if o1 * o2 > 0.0 || o3 * o4 > 0.0 {
        return false;
    }
    if o1 == 0.0 && o2 == 0.0 {
        return boxes_overlap(a.min(b), a.max(b), c.min(d), c.max(d));
    }
    true
}

/// True when `p` lies on the closed segment ab, or the predicate cannot tell.
pub fn point_on_segment(p: DVec2, a: DVec2, b: DVec2) -> bool {
    match orient(a, b, p) {
        Some(o) if o != 0.0 => false,
        _ => boxes_overlap(a.min(b), a.max(b), p, p),
    }
}

/// Crossing-number test (open: boundary points may go either way).
pub fn point_in_polygon(p: DVec2, poly: &[DVec2]) -> bool {
    let n = poly.len();
    let mut inside = false;
    for k in 0..n {
        inside ^= crosses(p, poly[k], poly[(k + 1) % n]);
    }
    inside
}

/// Edge ab of a polygon toggles [`point_in_polygon`] for `p`.
#[inline]
pub fn crosses(p: DVec2, a: DVec2, b: DVec2) -> bool {
    (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x)
}

/// Point in a counter-clockwise cell polygon or on its boundary (undecidable counts as in).
pub fn point_in_closed_polygon(p: DVec2, poly: &[DVec2]) -> bool {
    let n = poly.len();
    // Cells may be non-convex (split polygons are not, but raw inputs may be): use the
    // crossing test plus an on-edge check.
    for k in 0..n {
        if point_on_segment(p, poly[k], poly[(k + 1) % n]) {
            return true;
        }
    }
    point_in_polygon(p, poly)
}

/// Gap between two polygons: 0 when they overlap or touch, else the smallest vertex-edge
/// distance. Stops early (returns a value ≥ `limit`) when the boxes are farther apart.
pub fn polygon_gap(p: &[DVec2], q: &[DVec2], limit: f64) -> f64 {
    let (plo, phi) = bbox(p);
    let (qlo, qhi) = bbox(q);
    let sep = (qlo - phi).max(plo - qhi).max(DVec2::ZERO).length();
    if sep > limit {
        return sep;
    }
    let (np, nq) = (p.len(), q.len());
    for i in 0..np {
        for j in 0..nq {
            if segments_touch(p[i], p[(i + 1) % np], q[j], q[(j + 1) % nq]) {
                return 0.0;
            }
        }
    }
    if point_in_polygon(p[0], q) || point_in_polygon(q[0], p) {
        return 0.0;
    }
    let mut g = f64::INFINITY;
    for i in 0..np {
        for j in 0..nq {
            g = g
                .min(point_segment_distance(p[i], q[j], q[(j + 1) % nq]))
                .min(point_segment_distance(q[j], p[i], p[(i + 1) % np]));
        }
    }
    g
}

/// Distance from `p` to the closed segment ab (to `a` when the segment is a point).
pub fn point_segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + t * ab)).length()
}

/// Axis-aligned bounding box (lo, hi) of the points; (+∞, −∞) for none.
pub fn bbox(p: &[DVec2]) -> (DVec2, DVec2) {
    p.iter().fold(
        (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), q| (lo.min(*q), hi.max(*q)),
    )
}

/// The closed boxes (alo, ahi) and (blo, bhi) share a point.
pub fn boxes_overlap(alo: DVec2, ahi: DVec2, blo: DVec2, bhi: DVec2) -> bool {
    alo.x <= bhi.x && blo.x <= ahi.x && alo.y <= bhi.y && blo.y <= ahi.y
}

//! 3D predicates shared by the stages (the 3D sibling of [`super::plane`]).

use glam::DVec3;

/// The point of segment ab closest to `p` (`b` itself at the far end, so the end points
/// come out exactly).
/// The angle (radians, in [0, 2π)) swept from `u1` to `u2` in the plane both lie in (normal
/// to an edge), turning towards `w1` (in that plane, across `u1`): the gap between two faces
/// around their common edge, measured from the first on the side its normal points to.
pub fn swept_angle(u1: DVec3, u2: DVec3, w1: DVec3) -> f64 {
    let phi = u2
        .dot(w1.normalize_or_zero())
        .atan2(u2.dot(u1.normalize_or_zero()));
    if phi < 0.0 {
        phi + std::f64::consts::TAU
    } else {
        phi
    }
}

pub fn closest_on_segment(p: DVec3, a: DVec3, b: DVec3) -> DVec3 {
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

/// The point of triangle abc closest to `p` (Ericson, Real-Time Collision Detection, 5.1.5); degenerate triangles (collinear or a point)
/// by their edges.
pub fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    if ab.cross(ac).length_squared() == 0.0 {
        return [
            closest_on_segment(p, a, b),
            closest_on_segment(p, b, c),
            closest_on_segment(p, c, a),
        ]
        .into_iter()
        .min_by(|x, y| x.distance_squared(p).total_cmp(&y.distance_squared(p)))
        .unwrap_or(a);
    }
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + d1 / (d1 - d3) * ab;
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + d2 / (d2 - d6) * ac;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

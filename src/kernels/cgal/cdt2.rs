//! Constrained Delaunay triangulation (CGAL `Constrained_Delaunay_triangulation_2`).

use glam::DVec2;

use super::{check_finite_2d, check_indices, decode};
use crate::error::KernelError;
use crate::kernels::{Cdt2Input, Cdt2Output, CrossingPolicy, KernelResult};

#[cxx::bridge(namespace = "overmend::cgal")]
mod ffi {
    struct Cdt2Params {
        /// CrossingPolicy::Split (else Reject).
        split_crossings: bool,
        inside_only: bool,
        refine: bool,
        /// CGAL's B: a triangle is bad when sin²(smallest angle) < B.
        shape_bound: f64,
        /// Longest admissible edge; 0 for none.
        size_bound: f64,
    }

    struct Cdt2Result {
        /// Steiner points only (interleaved xy), numbered after the input points.
        points: Vec<f64>,
        triangles: Vec<u32>,
        /// Reject policy: segments `crossing_a < crossing_b` cross; nothing else is filled.
        crossing: bool,
        crossing_a: u32,
        crossing_b: u32,
    }

    unsafe extern "C++" {
        include!("cgal_cdt2.h");

        fn cdt2_triangulate(
            points: &[f64],
            segments: &[u32],
            params: &Cdt2Params,
        ) -> Result<Cdt2Result>;
    }
}

/// Largest angle bound accepted. CGAL guarantees termination up to about 20.7°; beyond it the
/// refinement usually terminates up to ~33° (Shewchuk), and above that it may run forever.
pub const MAX_MIN_ANGLE_DEG: f64 = 30.0;

/// Refuse size bounds that would make more triangles than this (estimated from the bounding
/// box), rather than exhausting memory.
const MAX_ESTIMATED_TRIANGLES: f64 = 2.0e7;

pub(super) fn triangulate(input: &Cdt2Input<'_>) -> KernelResult<Cdt2Output> {
    let n = input.points.len();
    if n >= u32::MAX as usize {
        return Err(KernelError::InvalidInput(format!(
            "{n} points exceed the 32-bit index range"
        )));
    }
    check_finite_2d(input.points)?;
    check_indices(input.segments, n, "constraint segment")?;
    let (refine, shape_bound, size_bound) = match input.refinement {
        None => (false, 0.0, 0.0),
        Some(r) => {
            let (b, s) = refinement_bounds(r.min_angle_deg, r.max_edge, input.points)?;
            (true, b, s)
        }
    };
    let params = ffi::Cdt2Params {
        split_crossings: input.crossing == CrossingPolicy::Split,
        inside_only: input.inside_only,
        refine,
        shape_bound,
        size_bound,
    };
    let xy: Vec<f64> = input.points.iter().flat_map(|p| [p.x, p.y]).collect();
    let segments: Vec<u32> = input.segments.iter().flatten().copied().collect();
    let res = ffi::cdt2_triangulate(&xy, &segments, &params).map_err(decode("cdt2"))?;
    if res.crossing {
        return Err(KernelError::CrossingConstraints {
            a: res.crossing_a as usize,
            b: res.crossing_b as usize,
        });
    }
    let mut points = input.points.to_vec();
    points.extend(res.points.chunks_exact(2).map(|c| DVec2::new(c[0], c[1])));
    let triangles = res
        .triangles
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    Ok(Cdt2Output { points, triangles })
}

/// CGAL's (B, S) from the user's (angle, edge) bounds, after checking them.
fn refinement_bounds(
    min_angle_deg: f64,
    max_edge: f64,
    points: &[DVec2],
) -> KernelResult<(f64, f64)> {
    if !(0.0..=MAX_MIN_ANGLE_DEG).contains(&min_angle_deg) {
        return Err(KernelError::InvalidInput(format!(
            "refinement min_angle_deg = {min_angle_deg}: must be in [0, {MAX_MIN_ANGLE_DEG}]"
        )));
    }
    if max_edge.is_nan() || max_edge <= 0.0 {
        return Err(KernelError::InvalidInput(format!(
            "refinement max_edge = {max_edge}: must be positive (or infinite for none)"
        )));
    }
    let size = if max_edge.is_finite() { max_edge } else { 0.0 };
    if size > 0.0 {
        let (lo, hi) = points.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let area = (hi - lo).x.max(0.0) * (hi - lo).y.max(0.0);
        let estimate = area / (0.25 * 3f64.sqrt() * size * size);
        if estimate > MAX_ESTIMATED_TRIANGLES {
            return Err(KernelError::InvalidInput(format!(
                "refinement max_edge = {max_edge} would make about {estimate:.3e} triangles \
                 (limit {MAX_ESTIMATED_TRIANGLES:e})"
            )));
        }
    }
    let s = min_angle_deg.to_radians().sin();
    Ok((s * s, size))
}

/// [`triangulate`] without the point checks, no refinement (tests provoke CGAL's own
/// exceptions with it). Indices are still checked: the shim trusts them.
pub(super) fn unchecked(points: &[DVec2], segments: &[[u32; 2]]) -> KernelResult<usize> {
    check_indices(segments, points.len(), "constraint segment")?;
    let params = ffi::Cdt2Params {
        split_crossings: false,
        inside_only: false,
        refine: false,
        shape_bound: 0.0,
        size_bound: 0.0,
    };
    let xy: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y]).collect();
    let flat: Vec<u32> = segments.iter().flatten().copied().collect();
    let res = ffi::cdt2_triangulate(&xy, &flat, &params).map_err(decode("cdt2"))?;
    Ok(res.triangles.len() / 3)
}

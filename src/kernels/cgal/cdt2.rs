//! Constrained Delaunay triangulation (CGAL `Constrained_Delaunay_triangulation_2`).

use glam::DVec2;

use super::{check_finite_2d, check_indices, decode};
use crate::error::KernelError;
pub use crate::kernels::input::MAX_MIN_ANGLE_DEG;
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
    let (min_angle_deg, size) =
        crate::kernels::input::refinement_bounds(min_angle_deg, max_edge, points)?;
    let size = size.unwrap_or(0.0);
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

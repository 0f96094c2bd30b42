//! Input checks shared by every backend, so CGAL and the native kernels refuse the same
//! inputs with the same messages (the parity tests rely on it).

use glam::{DVec2, DVec3};

use super::KernelResult;
use crate::error::KernelError;

/// Largest accepted coordinate magnitude for closest-primitive search: squared distances and
/// the determinants built from them stay finite below this.
pub const MAX_COORDINATE: f64 = 1e150;

/// Largest angle bound of a refinement. CGAL guarantees termination up to about 20.7°; beyond
/// it refinement usually terminates up to ~33° (Shewchuk), and above that it may run forever.
pub const MAX_MIN_ANGLE_DEG: f64 = 30.0;

/// Refuse size bounds that would make more triangles than this (estimated from the bounding
/// box), rather than exhausting memory.
const MAX_ESTIMATED_TRIANGLES: f64 = 2.0e7;

pub(crate) fn check_count(n: usize, what: &str) -> KernelResult<()> {
    if n > u32::MAX as usize {
        return Err(KernelError::InvalidInput(format!(
            "{n} {what} exceed the 32-bit index range"
        )));
    }
    Ok(())
}

/// Every index of every item must be below `n`.
pub(crate) fn check_indices<const N: usize>(
    items: &[[u32; N]],
    n: usize,
    what: &str,
) -> KernelResult<()> {
    for (k, item) in items.iter().enumerate() {
        if let Some(&i) = item.iter().find(|&&i| i as usize >= n) {
            return Err(KernelError::InvalidInput(format!(
                "{what} {k} refers to point {i}, but there are only {n} points"
            )));
        }
    }
    Ok(())
}

fn coordinate_error(i: usize, p: impl std::fmt::Display, max: f64) -> KernelError {
    KernelError::InvalidInput(format!(
        "point {i} = {p} is not finite or exceeds {max:e} in magnitude"
    ))
}

pub(crate) fn check_points_2d(points: &[DVec2], max: f64) -> KernelResult<()> {
    // `max_element` ignores NaN, hence `is_finite` first.
    match points
        .iter()
        .position(|p| !p.is_finite() || p.abs().max_element() > max)
    {
        Some(i) => Err(coordinate_error(i, points[i], max)),
        None => Ok(()),
    }
}

pub(crate) fn check_points_3d(points: &[DVec3], max: f64) -> KernelResult<()> {
    match points
        .iter()
        .position(|p| !p.is_finite() || p.abs().max_element() > max)
    {
        Some(i) => Err(coordinate_error(i, points[i], max)),
        None => Ok(()),
    }
}

/// Checks a refinement's (angle, edge) bounds against the points' bounding box; returns the
/// angle and the edge bound (`None` for an infinite one: no size bound).
pub(crate) fn refinement_bounds(
    min_angle_deg: f64,
    max_edge: f64,
    points: &[DVec2],
) -> KernelResult<(f64, Option<f64>)> {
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
    let size = max_edge.is_finite().then_some(max_edge);
    if let Some(size) = size {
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
    Ok((min_angle_deg, size))
}

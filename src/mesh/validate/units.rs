//! Components in different units: a mesh written in millimetres merged with one in metres
//! overlaps the other but is 1000× larger or smaller than anything around it. The merge would
//! either refuse it with a confusing message (an overset "sticking out" of the far field) or
//! quietly cut a hole a fraction of one background cell wide; this check says what is wrong
//! and how to fix it (`overmend convert --scale F`).

use glam::DVec3;

use crate::error::Error;
use crate::mesh::Mesh;

/// Points' bounding box (non-finite coordinates skipped).
fn bbox(m: &Mesh) -> Option<(DVec3, DVec3)> {
    let mut it = m.points.iter().filter(|p| p.is_finite());
    let first = *it.next()?;
    Some(it.fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))))
}

/// Median length of the cells' edges (consecutive vertices), 0 without cells.
fn median_edge(m: &Mesh) -> f64 {
    let mut len: Vec<f64> = Vec::new();
    for (_, n) in m.cells.iter() {
        for k in 0..n.len() {
            let (a, b) = (n[k] as usize, n[(k + 1) % n.len()] as usize);
            if let (Some(p), Some(q)) = (m.points.get(a), m.points.get(b)) {
                let d = p.distance(*q);
                if d.is_finite() && d > 0.0 {
                    len.push(d);
                }
            }
        }
    }
    if len.is_empty() {
        return 0.0;
    }
    let mid = len.len() / 2;
    *len.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// The longest finite cell edge (0 for no edges); an upper bound of [`median_edge`].
fn longest_edge(m: &Mesh) -> f64 {
    let mut longest = 0.0f64;
    for (_, n) in m.cells.iter() {
        for k in 0..n.len() {
            let (a, b) = (n[k] as usize, n[(k + 1) % n.len()] as usize);
            if let (Some(p), Some(q)) = (m.points.get(a), m.points.get(b)) {
                let d = p.distance(*q);
                if d.is_finite() {
                    longest = longest.max(d);
                }
            }
        }
    }
    longest
}

/// The power of 1000 nearest to `ratio` (1 when the ratio is closer to 1 than to 1000).
fn unit_factor(ratio: f64) -> f64 {
    1000f64.powi((ratio.log10() / 3.0).round() as i32)
}

/// Fails when `overset`, overlapping `background`, is so much smaller (its whole extent under
/// two background cells) or larger (over 20× the background's extent) that the two are most
/// likely in different units. The error names both and suggests the scale factor (the power
/// of 1000 nearest to the ratio of their median cell edges) for `overmend convert --scale`.
pub fn check_units(background: &Mesh, bg: &str, overset: &Mesh, ov: &str) -> Result<(), Error> {
    let (Some((blo, bhi)), Some((olo, ohi))) = (bbox(background), bbox(overset)) else {
        return Ok(());
    };
    // Only components that overlap: the hole cutting reports the others.
    if blo.cmpgt(ohi).any() || olo.cmpgt(bhi).any() {
        return Ok(());
    }
    let (bsize, osize) = ((bhi - blo).length(), (ohi - olo).length());
    // The medians (a sort's worth of work on every step's background) only when the
    // overset could be under two background cells: the longest edge bounds the median.
    if osize <= 20.0 * bsize && osize >= 2.0 * longest_edge(background) {
        return Ok(());
    }
    let (hb, ho) = (median_edge(background), median_edge(overset));
    if !(hb > 0.0 && ho > 0.0 && bsize > 0.0 && osize > 0.0) {
        return Ok(());
    }
    let factor = unit_factor(hb / ho);
    let fix = if factor != 1.0 {
        format!(
            "; if they are in different units (mm and m?), rescale '{ov}' by {factor}: \
             `overmend convert IN OUT --scale {factor}`"
        )
    } else {
        String::new()
    };
    let msg = if osize < 2.0 * hb {
        format!(
            "suspicious size mismatch: '{ov}' ({osize:.3e} across, median cell edge {ho:.3e}) \
             is smaller than two cells of '{bg}' (median cell edge {hb:.3e}){fix}"
        )
    } else if osize > 20.0 * bsize {
        format!(
            "suspicious size mismatch: '{ov}' ({osize:.3e} across) is {:.0}× the size of \
             '{bg}' ({bsize:.3e} across){fix}",
            osize / bsize
        )
    } else {
        return Ok(());
    };
    Err(Error::Components {
        first: bg.to_string(),
        second: ov.to_string(),
        msg,
    })
}

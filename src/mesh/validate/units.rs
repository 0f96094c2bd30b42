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

/// Whether [`median_edge`] is at most `limit`: at least `n / 2 + 1` of the `n` edges it
/// ranks are (so the one of rank `n / 2` is), counted without collecting them.
fn median_at_most(m: &Mesh, limit: f64) -> bool {
    let (mut n, mut within) = (0usize, 0usize);
    for (_, c) in m.cells.iter() {
        for k in 0..c.len() {
            let (a, b) = (c[k] as usize, c[(k + 1) % c.len()] as usize);
            if let (Some(p), Some(q)) = (m.points.get(a), m.points.get(b)) {
                let d = p.distance(*q);
                if d.is_finite() && d > 0.0 {
                    n += 1;
                    within += usize::from(d <= limit);
                }
            }
        }
    }
    n > 0 && within > n / 2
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
    // The medians (a selection over every edge of every step's background) only when the
    // overset could be under two background cells: counting the edges no longer than half
    // the overset's size tells whether the median is.
    if osize <= 20.0 * bsize && median_at_most(background, 0.5 * osize) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::CellKind;

    /// The count agrees with the selected median at and around every edge length.
    #[test]
    fn median_bound_agrees_with_the_median() {
        let mut m = Mesh::new(2);
        for i in 0..40 {
            let (x, s) = (i as f64 * 3.0, 0.1 + ((i * 37) % 11) as f64 * 0.3);
            let b = m.points.len() as u32;
            m.points.push(DVec3::new(x, 0.0, 0.0));
            m.points.push(DVec3::new(x + s, 0.0, 0.0));
            m.points.push(DVec3::new(x, s * 0.7, 0.0));
            m.push_cell(CellKind::Triangle, &[b, b + 1, b + 2], 0);
        }
        let med = median_edge(&m);
        let mut limits = vec![0.0, med, 1e9];
        for (_, c) in m.cells.iter() {
            for k in 0..3 {
                let d = m.points[c[k] as usize].distance(m.points[c[(k + 1) % 3] as usize]);
                limits.extend([d, d * (1.0 - 1e-12), d * (1.0 + 1e-12)]);
            }
        }
        for l in limits {
            assert_eq!(median_at_most(&m, l), med <= l, "limit {l}, median {med}");
        }
    }
}

//! Blanking by the hole-cutting region D, then the clean-up sweeps until nothing changes.
//!
//! Blanking (thesis): a background cell with any vertex in D is removed; an overset cell
//! with any vertex outside D is removed (D is closed: a vertex on its boundary is in D).

use glam::DVec2;

use super::cleanup::{conflicts, forbidden, topology};
use super::{Blanked, CleanupOptions, ComponentCut, Reason, Removal, Topo};
use crate::interface::HoleRegion;
use crate::mesh::Mesh;

/// Blanks and cleans with the default [`CleanupOptions`].
pub fn blank(background: &Mesh, overset: &Mesh, d: &HoleRegion) -> Blanked {
    blank_with(background, overset, d, &CleanupOptions::default())
}

/// Blanking by D, then the clean-up (forbidden regions, overlap and narrow gap, topology).
pub fn blank_with(
    background: &Mesh,
    overset: &Mesh,
    d: &HoleRegion,
    opts: &CleanupOptions,
) -> Blanked {
    let tb = Topo::new(background, true);
    let to = Topo::new(overset, false);
    blank_topo(background, overset, &tb, &to, d, opts)
}

pub(crate) fn blank_topo(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    d: &HoleRegion,
    opts: &CleanupOptions,
) -> Blanked {
    // D's point test, at most once per vertex (the cells sharing it ask again).
    fn in_d(d: &HoleRegion, pts: &[DVec2], known: &mut [u8], n: u32) -> bool {
        let k = &mut known[n as usize];
        if *k == 0 {
            *k = if d.contains(pts[n as usize]) { 1 } else { 2 };
        }
        *k == 1
    }
    let mut known = vec![0u8; tb.pts.len()];
    // D's point test at most once per vertex (the cells sharing it would ask again).
    let keep_b: Vec<bool> = (0..bg.cells.len())
        .map(|i| {
            !bg.cells
                .nodes(i)
                .iter()
                .any(|&n| in_d(d, &tb.pts, &mut known, n))
        })
        .collect();
    let mut known = vec![0u8; to.pts.len()];
    let keep_o: Vec<bool> = (0..ov.cells.len())
        .map(|i| {
            ov.cells
                .nodes(i)
                .iter()
                .all(|&n| in_d(d, &to.pts, &mut known, n))
        })
        .collect();
    let mut cb = ComponentCut {
        cells_in: bg.cells.len(),
        blanked: keep_b.iter().filter(|&&k| !k).count(),
        removed: Vec::new(),
        keep: keep_b,
    };
    let mut co = ComponentCut {
        cells_in: ov.cells.len(),
        blanked: keep_o.iter().filter(|&&k| !k).count(),
        removed: Vec::new(),
        keep: keep_o,
    };

    forbidden(bg, tb, &mut cb, to, true);
    forbidden(ov, to, &mut co, tb, false);

    let mut b = Blanked {
        background: cb,
        overset: co,
        passes: 0,
    };
    sweep(bg, ov, tb, to, &mut b, opts);
    b
}

/// The overlap, narrow-gap and topology clean-up, repeated until nothing changes.
fn sweep(bg: &Mesh, ov: &Mesh, tb: &Topo, to: &Topo, b: &mut Blanked, opts: &CleanupOptions) {
    loop {
        b.passes += 1;
        let (cb, co) = (&mut b.background, &mut b.overset);
        let mut changed = conflicts(bg, ov, tb, to, cb, co, opts);
        changed |= topology(bg, tb, cb, opts);
        changed |= topology(ov, to, co, opts);
        if !changed || b.passes >= opts.max_passes {
            break;
        }
    }
}

/// The clean-up gives way for the fill's quality: the kept cells `cells` (background, overset)
/// go ([`Reason::FillQuality`]) and the clean-up is swept again. Returns the cells removed.
pub(crate) fn give_way_2d(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    b: &mut Blanked,
    cells: &[Vec<usize>; 2],
    opts: &CleanupOptions,
) -> usize {
    let before = b.background.removed.len() + b.overset.removed.len();
    for (cut, cells) in [(&mut b.background, &cells[0]), (&mut b.overset, &cells[1])] {
        for &c in cells {
            if cut.keep[c] {
                cut.keep[c] = false;
                cut.removed.push(Removal {
                    cell: c,
                    reason: Reason::FillQuality,
                });
            }
        }
    }
    sweep(bg, ov, tb, to, b, opts);
    b.background.removed.len() + b.overset.removed.len() - before
}

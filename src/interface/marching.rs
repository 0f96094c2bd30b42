//! Marching squares on a balanced quadtree (thesis §2.1.3, fig. 2.10): the zero level of a
//! node field and the triangulated region where the field is positive.
//!
//! Each leaf is treated as the polygon of its boundary nodes, hanging nodes included. A
//! crossing on a boundary sub-edge is interpolated linearly between that sub-edge's two
//! nodes, in a canonical order (lower node id first), so the fine leaves and their coarse
//! neighbour put the same crossing at bit-identical coordinates: the positive region is then
//! a conformal triangulation without cracks along coarse–fine edges, although the thesis
//! accepts non-contiguous interface segments there. Ambiguous leaves (more than one positive
//! arc along the boundary: the saddle of the classic table, or arcs split by a hanging node)
//! are resolved by the value at the leaf centre, the bilinear mean of the four corners: if
//! positive, the positive arcs are joined into one polygon, otherwise each is its own.
//! All polygons are convex (a convex leaf cut by non-crossing chords) and are triangulated by
//! ear clipping, which never creates a zero-area triangle.

use std::collections::HashMap;

use glam::DVec2;

use crate::auxgrid::quadtree::QuadTree;

/// The positive region of a node field and its zero level.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Contour {
    /// Counter-clockwise triangles covering {φ > 0} (as interpolated).
    pub triangles: Vec<[DVec2; 3]>,
    /// Zero-level segments, oriented with the positive side on the left.
    pub segments: Vec<[DVec2; 2]>,
}

#[derive(Clone, Copy)]
enum Item {
    Node(DVec2),
    /// Entering (−→+) or leaving (+→−) the positive side, walking counter-clockwise.
    Cross(DVec2, bool),
}

/// The marching-squares region {φ > 0} of `phi` (one value per node of `tree`; values must
/// be finite) over all leaves.
pub fn positive_region(tree: &QuadTree, phi: &[f64]) -> Contour {
    let pts = tree.nodes();
    let mut out = Contour::default();
    let mut items: Vec<Item> = Vec::new();
    for l in 0..tree.leaf_count() {
        let cyc = tree.leaf_cycle(l);
        let m = cyc.len();
        let pos = |k: usize| phi[cyc[k % m] as usize] > 0.0;
        if (0..m).all(|k| !pos(k)) {
            continue;
        }
        if (0..m).all(pos) {
            let poly: Vec<DVec2> = cyc.iter().map(|&n| pts[n as usize]).collect();
            ear_clip(&poly, &mut out.triangles);
            continue;
        }
        items.clear();
        for k in 0..m {
            let (a, b) = (cyc[k], cyc[(k + 1) % m]);
            if pos(k) {
                items.push(Item::Node(pts[a as usize]));
            }
            if pos(k) != pos(k + 1) {
                let (u, v) = if a < b { (a, b) } else { (b, a) };
                let (fu, fv) = (phi[u as usize], phi[v as usize]);
                let t = fu / (fu - fv);
                let (pu, pv) = (pts[u as usize], pts[v as usize]);
                let mut p = pu + (pv - pu) * t;
                // Keep the crossing exactly on the axis-aligned sub-edge.
                if pu.x == pv.x {
                    p.x = pu.x;
                }
                if pu.y == pv.y {
                    p.y = pu.y;
                }
                items.push(Item::Cross(p, !pos(k)));
            }
        }
        // Rotate so that the sequence starts at an entering crossing: positive arcs are then
        // contiguous runs [entry, nodes…, exit].
        let start = items
            .iter()
            .position(|it| matches!(it, Item::Cross(_, true)))
            .unwrap_or(0);
        items.rotate_left(start);
        let corners = tree.leaf_corners(l);
        let centre: f64 = corners.iter().map(|&n| phi[n as usize]).sum::<f64>() / 4.0;
        let point = |it: &Item| match *it {
            Item::Node(p) | Item::Cross(p, _) => p,
        };
        let mut arcs: Vec<Vec<DVec2>> = Vec::new();
        for it in &items {
            if let Item::Cross(_, true) = it {
                arcs.push(Vec::new());
            }
            arcs.last_mut().expect("starts at an entry").push(point(it));
        }
        if centre > 0.0 {
            let poly: Vec<DVec2> = arcs.concat();
            for k in 0..arcs.len() {
                let exit = *arcs[k].last().unwrap();
                let entry = arcs[(k + 1) % arcs.len()][0];
                push_segment(&mut out.segments, exit, entry);
            }
            ear_clip(&poly, &mut out.triangles);
        } else {
            for arc in &arcs {
                push_segment(&mut out.segments, *arc.last().unwrap(), arc[0]);
                ear_clip(arc, &mut out.triangles);
            }
        }
    }
    out
}

fn push_segment(out: &mut Vec<[DVec2; 2]>, a: DVec2, b: DVec2) {
    if a != b {
        out.push([a, b]);
    }
}

fn cross(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    (b - a).perp_dot(c - a)
}

/// Ear clipping of a counter-clockwise simple polygon (collinear and repeated vertices
/// allowed); only strictly convex ears are cut, so no triangle has zero area.
pub fn ear_clip(poly: &[DVec2], out: &mut Vec<[DVec2; 3]>) {
    let mut v: Vec<DVec2> = Vec::with_capacity(poly.len());
    for &p in poly {
        if v.last() != Some(&p) {
            v.push(p);
        }
    }
    while v.len() > 1 && v.first() == v.last() {
        v.pop();
    }
    while v.len() > 3 {
        let n = v.len();
        let mut cut = None;
        for i in 0..n {
            let (a, b, c) = (v[(i + n - 1) % n], v[i], v[(i + 1) % n]);
            if cross(a, b, c) <= 0.0 {
                continue;
            }
            let blocked = (0..n).any(|j| {
                if j == i || j == (i + n - 1) % n || j == (i + 1) % n {
                    return false;
                }
                let p = v[j];
                if p == a || p == b || p == c {
                    return false;
                }
                // Inside or on the ear (its diagonal a–c included).
                cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0
            });
            if !blocked {
                cut = Some(i);
                break;
            }
        }
        let Some(i) = cut else {
            // Only collinear vertices are left: nothing of positive area remains.
            return;
        };
        let n = v.len();
        out.push([v[(i + n - 1) % n], v[i], v[(i + 1) % n]]);
        v.remove(i);
    }
    if v.len() == 3 && cross(v[0], v[1], v[2]) > 0.0 {
        out.push([v[0], v[1], v[2]]);
    }
}

/// Chains oriented segments into polylines by shared endpoints (bit-identical). Open chains
/// first (from their start), then closed loops (first point repeated at the end).
pub fn chain(segments: &[[DVec2; 2]]) -> Vec<Vec<DVec2>> {
    let key = |p: DVec2| (p.x.to_bits(), p.y.to_bits());
    let mut from: HashMap<(u64, u64), Vec<usize>> = HashMap::new();
    let mut has_pred = vec![false; segments.len()];
    for (i, s) in segments.iter().enumerate() {
        from.entry(key(s[0])).or_default().push(i);
    }
    for s in segments {
        if let Some(v) = from.get(&key(s[1])) {
            for &j in v {
                has_pred[j] = true;
            }
        }
    }
    let mut used = vec![false; segments.len()];
    let mut out = Vec::new();
    let order: Vec<usize> = (0..segments.len())
        .filter(|&i| !has_pred[i])
        .chain(0..segments.len())
        .collect();
    for start in order {
        if used[start] {
            continue;
        }
        used[start] = true;
        let mut line = vec![segments[start][0], segments[start][1]];
        loop {
            let end = *line.last().unwrap();
            let next = from
                .get(&key(end))
                .and_then(|v| v.iter().copied().find(|&j| !used[j]));
            match next {
                Some(j) => {
                    used[j] = true;
                    line.push(segments[j][1]);
                }
                None => break,
            }
        }
        out.push(line);
    }
    out
}

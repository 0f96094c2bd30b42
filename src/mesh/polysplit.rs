//! Splitting polygonal cells (snappyHexMesh's 5- and 6-gons with hanging nodes) into
//! triangles and quads without breaking conformity.
//!
//! Every vertex of a polygon stays a vertex of its pieces, so an edge shared with a neighbour
//! (which carries the "extra" collinear vertex as a corner of its own) is still shared
//! piece by piece. Ear clipping picks, at every step, the valid ear whose triangle has the
//! largest smallest angle; an ear at a flat (collinear) corner is never valid, since it
//! would make a zero-area triangle. Adjacent pieces are then merged greedily into convex
//! quads whose corners all lie in (10°, 170°).

use glam::DVec2;

use super::{polygon_signed_area, CellKind, Cells, Field, Mesh};
use crate::error::{Error, Result};

/// A corner is convex enough to clip, or to be a quad corner, when sin(angle) exceeds this.
const MIN_SIN_EAR: f64 = 1e-9;
/// Quad corners must turn by more than 10° (sin 10° ≈ 0.1736) and be convex.
const MIN_SIN_QUAD: f64 = 0.173_648;

/// Splits one counter-clockwise simple polygon into triangles and quads over its own vertices
/// (local indices). `None` when it is not counter-clockwise or no conformal split exists
/// (e.g. self-intersecting).
pub fn split_polygon(pts: &[DVec2]) -> Option<Vec<Vec<usize>>> {
    let n = pts.len();
    if n < 3 || polygon_signed_area(pts.iter().copied()) <= 0.0 || self_intersecting(pts) {
        return None;
    }
    let mut ring: Vec<usize> = (0..n).collect();
    let mut tris: Vec<[usize; 3]> = Vec::with_capacity(n - 2);
    while ring.len() > 3 {
        let m = ring.len();
        let mut best: Option<(f64, usize)> = None;
        for k in 0..m {
            let (a, b, c) = (ring[(k + m - 1) % m], ring[k], ring[(k + 1) % m]);
            if !convex(pts[a], pts[b], pts[c], MIN_SIN_EAR) {
                continue;
            }
            let blocked = ring.iter().any(|&v| {
                v != a && v != b && v != c && in_closed_triangle(pts[v], pts[a], pts[b], pts[c])
            });
            if blocked {
                continue;
            }
            let q = min_angle(pts[a], pts[b], pts[c]);
            if best.map_or(true, |(bq, _)| q > bq) {
                best = Some((q, k));
            }
        }
        let (_, k) = best?;
        let m = ring.len();
        tris.push([ring[(k + m - 1) % m], ring[k], ring[(k + 1) % m]]);
        ring.remove(k);
    }
    let last = [ring[0], ring[1], ring[2]];
    if !convex(pts[last[0]], pts[last[1]], pts[last[2]], MIN_SIN_EAR) {
        return None;
    }
    tris.push(last);
    Some(merge_quads(pts, tris))
}

/// Greedy pairing of triangles sharing a diagonal into convex quads, best quad first.
fn merge_quads(pts: &[DVec2], tris: Vec<[usize; 3]>) -> Vec<Vec<usize>> {
    let mut cands: Vec<(f64, usize, usize, [usize; 4])> = Vec::new();
    for i in 0..tris.len() {
        for j in i + 1..tris.len() {
            if let Some(q) = quad_of(&tris[i], &tris[j]) {
                let corners = (0..4).map(|k| {
                    let (a, b, c) = (pts[q[(k + 3) % 4]], pts[q[k]], pts[q[(k + 1) % 4]]);
                    sin_corner(a, b, c)
                });
                let worst = corners.fold(f64::INFINITY, f64::min);
                if worst > MIN_SIN_QUAD {
                    cands.push((worst, i, j, q));
                }
            }
        }
    }
    cands.sort_by(|x, y| y.0.total_cmp(&x.0));
    let mut used = vec![false; tris.len()];
    let mut out = Vec::new();
    for (_, i, j, q) in cands {
        if !used[i] && !used[j] {
            used[i] = true;
            used[j] = true;
            out.push(q.to_vec());
        }
    }
    for (i, t) in tris.iter().enumerate() {
        if !used[i] {
            out.push(t.to_vec());
        }
    }
    out
}

/// The quad (counter-clockwise) formed by two CCW triangles sharing an edge, if they do.
fn quad_of(s: &[usize; 3], t: &[usize; 3]) -> Option<[usize; 4]> {
    for k in 0..3 {
        let (a, b) = (s[k], s[(k + 1) % 3]);
        for l in 0..3 {
            if t[l] == b && t[(l + 1) % 3] == a {
                // s = (a, b, c), t = (b, a, d): quad a, d, b, c.
                let c = s[(k + 2) % 3];
                let d = t[(l + 2) % 3];
                return Some([a, d, b, c]);
            }
        }
    }
    None
}

/// sin of the corner at `b` (signed: negative when reflex), from the cross product.
fn sin_corner(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let (u, v) = (b - a, c - b);
    let l = u.length() * v.length();
    if l == 0.0 {
        return 0.0;
    }
    u.perp_dot(v) / l
}

fn convex(a: DVec2, b: DVec2, c: DVec2, min_sin: f64) -> bool {
    sin_corner(a, b, c) > min_sin
}

/// True when two non-adjacent edges touch or cross, or adjacent ones overlap (O(n²)).
fn self_intersecting(pts: &[DVec2]) -> bool {
    let n = pts.len();
    let orient = |a: DVec2, b: DVec2, c: DVec2| (b - a).perp_dot(c - a);
    let on = |a: DVec2, b: DVec2, p: DVec2| orient(a, b, p) == 0.0 && (p - a).dot(p - b) <= 0.0;
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        for j in i + 1..n {
            let (c, d) = (pts[j], pts[(j + 1) % n]);
            if j == i + 1 || (i == 0 && j == n - 1) {
                // Adjacent edges: only a fold back along the shared line is a defect.
                let (shared, o1, o2) = if j == i + 1 { (b, a, d) } else { (a, b, c) };
                if orient(o1, shared, o2) == 0.0 && (o1 - shared).dot(o2 - shared) > 0.0 {
                    return true;
                }
                continue;
            }
            let (d1, d2) = (orient(a, b, c), orient(a, b, d));
            let (d3, d4) = (orient(c, d, a), orient(c, d, b));
            if (d1 * d2 < 0.0 && d3 * d4 < 0.0)
                || on(a, b, c)
                || on(a, b, d)
                || on(c, d, a)
                || on(c, d, b)
            {
                return true;
            }
        }
    }
    false
}

fn in_closed_triangle(p: DVec2, a: DVec2, b: DVec2, c: DVec2) -> bool {
    (b - a).perp_dot(p - a) >= 0.0
        && (c - b).perp_dot(p - b) >= 0.0
        && (a - c).perp_dot(p - c) >= 0.0
}

/// Smallest angle of a triangle, radians.
pub fn min_angle(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let ang = |p: DVec2, q: DVec2, r: DVec2| {
        let (u, v) = (q - p, r - p);
        u.perp_dot(v).abs().atan2(u.dot(v))
    };
    ang(a, b, c).min(ang(b, c, a)).min(ang(c, a, b))
}

/// Replaces every polygon cell of a 2D mesh by triangles and quads over its vertices;
/// markers and cell fields are copied to the pieces. Returns the new mesh and how many
/// polygons were split. Fails, naming the cell, on a polygon that cannot be split (clockwise
/// or self-intersecting).
pub fn split_polygons(mesh: &Mesh) -> Result<(Mesh, usize)> {
    if mesh.dim != 2 {
        return Err(Error::Unsupported(
            "polygon splitting applies to 2D meshes".into(),
        ));
    }
    let mut out = mesh.clone();
    let mut cells = Cells::with_capacity(mesh.cells.len(), mesh.cells.flat_nodes().len());
    let mut marker = Vec::with_capacity(mesh.cells.len());
    let mut parent: Vec<usize> = Vec::with_capacity(mesh.cells.len());
    let mut split = 0;
    for (i, (kind, nodes)) in mesh.cells.iter().enumerate() {
        if kind != CellKind::Polygon {
            cells.push(kind, nodes);
            marker.push(mesh.cell_marker[i]);
            parent.push(i);
            continue;
        }
        let pts: Vec<DVec2> = nodes
            .iter()
            .map(|&n| mesh.points[n as usize].truncate())
            .collect();
        let pieces = split_polygon(&pts).ok_or_else(|| {
            Error::InvalidMesh(format!(
                "polygon cell {i} ({} vertices) is clockwise or self-intersecting: it cannot be \
                 split into triangles and quads over its own vertices",
                nodes.len()
            ))
        })?;
        split += 1;
        for piece in pieces {
            let global: Vec<u32> = piece.iter().map(|&k| nodes[k]).collect();
            let kind = if global.len() == 3 {
                CellKind::Triangle
            } else {
                CellKind::Quad
            };
            cells.push(kind, &global);
            marker.push(mesh.cell_marker[i]);
            parent.push(i);
        }
    }
    out.cells = cells;
    out.cell_marker = marker;
    out.cell_fields = mesh
        .cell_fields
        .iter()
        .map(|f| Field {
            name: f.name.clone(),
            components: f.components,
            data: parent
                .iter()
                .flat_map(|&p| {
                    f.data[p * f.components..(p + 1) * f.components]
                        .iter()
                        .copied()
                })
                .collect(),
        })
        .collect();
    Ok((out, split))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(pts: &[DVec2], pieces: &[Vec<usize>]) -> f64 {
        pieces
            .iter()
            .map(|p| polygon_signed_area(p.iter().map(|&k| pts[k])))
            .sum()
    }

    #[test]
    fn pentagon_with_a_hanging_node_becomes_a_quad_and_a_triangle() {
        // Unit square with a hanging node at the middle of the bottom edge.
        let pts = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.5, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ];
        let pieces = split_polygon(&pts).unwrap();
        assert_eq!(pieces.len(), 2);
        let sizes: Vec<usize> = pieces.iter().map(|p| p.len()).collect();
        assert!(sizes.contains(&3) && sizes.contains(&4), "{pieces:?}");
        assert!((area(&pts, &pieces) - 1.0).abs() < 1e-15);
        for p in &pieces {
            assert!(polygon_signed_area(p.iter().map(|&k| pts[k])) > 0.1);
        }
        // The hanging node is a corner of some piece (conformity with the neighbour).
        assert!(pieces.iter().any(|p| p.contains(&1)));
    }

    #[test]
    fn non_convex_hexagon_is_split_over_its_own_vertices() {
        // An arrow shape with one reflex corner at (0.5, 0.3) and one flat corner.
        let pts = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.5, 0.3),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 0.5),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ];
        let pieces = split_polygon(&pts).unwrap();
        let a = polygon_signed_area(pts.iter().copied());
        assert!((area(&pts, &pieces) - a).abs() < 1e-14);
        for p in &pieces {
            assert!(
                polygon_signed_area(p.iter().map(|&k| pts[k])) > 1e-3,
                "{pieces:?}"
            );
        }
        let mut used: Vec<usize> = pieces.iter().flatten().copied().collect();
        used.sort();
        used.dedup();
        assert_eq!(used, (0..6).collect::<Vec<_>>());
    }

    #[test]
    fn clockwise_or_self_intersecting_polygons_are_refused() {
        let sq = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.0, 1.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 0.0),
        ];
        assert!(split_polygon(&sq).is_none());
        // Self-intersecting with positive net area (3).
        let bow = [
            DVec2::new(0.0, 0.0),
            DVec2::new(4.0, 0.0),
            DVec2::new(0.0, 2.0),
            DVec2::new(1.0, 2.0),
        ];
        assert!(polygon_signed_area(bow.iter().copied()) > 2.9);
        assert!(self_intersecting(&bow));
        assert!(split_polygon(&bow).is_none());
    }
}

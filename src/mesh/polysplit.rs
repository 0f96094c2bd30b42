//! Splitting polygonal cells (snappyHexMesh's 5- and 6-gons with hanging nodes) into
//! triangles and quads without breaking conformity.
//!
//! Every vertex of a polygon stays a vertex of its pieces, so an edge shared with a neighbour
//! (which carries the "extra" collinear vertex as a corner of its own) is still shared
//! piece by piece. Three splits are built and the one with the largest smallest corner angle
//! wins (ties go to the earlier one; the last adds a point, and wins only by more than 1°):
//!
//! 1. ear clipping that picks, at every step, the valid ear with the largest smallest angle;
//! 2. the triangulation over the polygon's own vertices that maximises the smallest angle
//!    (dynamic programming over diagonals, O(n³)). Greedy clipping is myopic: on a square
//!    whose hanging node bulges out of its edge by a float32 round-off, it clips the good
//!    ears first and is left with the sliver across the hanging node;
//! 3. a fan from one added interior (Steiner) point, placed by a pattern search in the
//!    polygon's kernel that starts at the area centroid, and taken only when every fan
//!    triangle is strictly positive. The added point lies inside the polygon, never on a
//!    shared edge, so conformity is kept.
//!
//! In each, adjacent triangles are then merged greedily into convex quads whose corners all
//! lie in (10°, 170°), so a flat corner (a hanging node) never becomes a quad corner. A
//! candidate whose pieces are not all positive or do not sum to the polygon's area (round-off
//! in the predicates on near-degenerate input) is dropped.

use std::f64::consts::FRAC_1_SQRT_2;

use glam::{DVec2, DVec3};

use super::{polygon_signed_area, CellKind, Cells, Field, Mesh};
use crate::error::{Error, Result};

/// A corner is convex enough to clip, or to be a quad corner, when sin(angle) exceeds this.
const MIN_SIN_EAR: f64 = 1e-9;
/// Quad corners must turn by more than 10° (sin 10° ≈ 0.1736) and be convex.
const MIN_SIN_QUAD: f64 = 0.173_648;
/// Two splits whose smallest corners differ by less than this (radians) are equally good.
const ANGLE_TIE: f64 = 1e-9;
/// A Steiner point (one more vertex and cell or two) must raise the smallest corner by 1°.
const STEINER_MIN_GAIN: f64 = 0.017_453_292_519_943_295;
/// Pattern-search iterations placing the Steiner point.
const FAN_SEARCH_STEPS: usize = 64;

/// How one polygon is split: `pieces` (counter-clockwise) index the polygon's vertices
/// `0..n`, and `n` is the added interior point `steiner` when there is one.
#[derive(Debug, Clone, PartialEq)]
pub struct PolygonSplit {
    pub pieces: Vec<Vec<usize>>,
    pub steiner: Option<DVec2>,
}

/// What [`split_polygons_with_stats`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SplitStats {
    /// Polygon cells replaced by pieces.
    pub polygons: usize,
    /// Interior points added (one per polygon split as a fan), appended to `points`.
    pub steiner_points: usize,
}

/// Splits one counter-clockwise simple polygon into triangles and quads, keeping every vertex
/// and adding at most one interior point (see the module doc). `None` when it is not
/// counter-clockwise or no conformal split exists (e.g. self-intersecting).
pub fn split_polygon(pts: &[DVec2]) -> Option<PolygonSplit> {
    let n = pts.len();
    if n < 3 || polygon_signed_area(pts.iter().copied()) <= 0.0 || self_intersecting(pts) {
        return None;
    }
    let mut best: Option<(f64, PolygonSplit)> = None;
    for tris in [ear_clip(pts), max_min_triangulation(pts)]
        .into_iter()
        .flatten()
    {
        let pieces = merge_quads(pts, tris);
        consider(&mut best, pts, pts, pieces, None);
    }
    if let Some(p) = fan_point(pts) {
        let mut all = pts.to_vec();
        all.push(p);
        let tris = (0..n).map(|i| [i, (i + 1) % n, n]).collect();
        let pieces = merge_quads(&all, tris);
        consider(&mut best, pts, &all, pieces, Some(p));
    }
    best.map(|(_, s)| s)
}

/// Keeps `pieces` if they tile the polygon and beat `best` (on a tie: fewer pieces, and never
/// a Steiner point over none, since own-vertex candidates come first).
fn consider(
    best: &mut Option<(f64, PolygonSplit)>,
    poly: &[DVec2],
    all: &[DVec2],
    pieces: Vec<Vec<usize>>,
    steiner: Option<DVec2>,
) {
    let area = polygon_signed_area(poly.iter().copied());
    let areas: Vec<f64> = pieces
        .iter()
        .map(|p| polygon_signed_area(p.iter().map(|&k| all[k])))
        .collect();
    let sum: f64 = areas.iter().sum();
    if areas.iter().any(|&a| a <= 0.0) || (sum - area).abs() > 1e-9 * area {
        return;
    }
    let q = worst_corner(all, &pieces);
    let better = match best {
        None => true,
        Some((bq, b)) => {
            let margin = if steiner.is_some() && b.steiner.is_none() {
                STEINER_MIN_GAIN
            } else {
                ANGLE_TIE
            };
            q > *bq + margin
                || (q >= *bq - ANGLE_TIE
                    && steiner.is_none() == b.steiner.is_none()
                    && pieces.len() < b.pieces.len())
        }
    };
    if better {
        *best = Some((q, PolygonSplit { pieces, steiner }));
    }
}

/// Smallest interior corner angle (radians) over CCW pieces; a reflex corner counts as
/// negative.
pub fn worst_corner(pts: &[DVec2], pieces: &[Vec<usize>]) -> f64 {
    let mut worst = f64::INFINITY;
    for p in pieces {
        let m = p.len();
        for k in 0..m {
            let (a, b, c) = (pts[p[(k + m - 1) % m]], pts[p[k]], pts[p[(k + 1) % m]]);
            let (u, v) = (c - b, a - b);
            worst = worst.min(u.perp_dot(v).atan2(u.dot(v)));
        }
    }
    worst
}

fn ear_clip(pts: &[DVec2]) -> Option<Vec<[usize; 3]>> {
    let n = pts.len();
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
    Some(tris)
}

/// The triangulation over the polygon's own vertices with the largest smallest angle: the
/// classic O(n³) dynamic programme over sub-polygons `i..=j` cut off by a diagonal.
fn max_min_triangulation(pts: &[DVec2]) -> Option<Vec<[usize; 3]>> {
    let n = pts.len();
    let at = |i: usize, j: usize| i * n + j;
    let mut ok = vec![false; n * n];
    for i in 0..n {
        for j in i + 1..n {
            ok[at(i, j)] = j == i + 1 || (i == 0 && j == n - 1) || diagonal(pts, i, j);
        }
    }
    let mut best = vec![f64::NEG_INFINITY; n * n];
    let mut arg = vec![usize::MAX; n * n];
    for len in 2..n {
        for i in 0..n - len {
            let j = i + len;
            if !ok[at(i, j)] {
                continue;
            }
            for k in i + 1..j {
                if !ok[at(i, k)] || !ok[at(k, j)] {
                    continue;
                }
                let (a, b, c) = (pts[i], pts[k], pts[j]);
                if (b - a).perp_dot(c - a) <= 0.0 {
                    continue;
                }
                let mut q = min_angle(a, b, c);
                if k > i + 1 {
                    q = q.min(best[at(i, k)]);
                }
                if j > k + 1 {
                    q = q.min(best[at(k, j)]);
                }
                if q > best[at(i, j)] {
                    best[at(i, j)] = q;
                    arg[at(i, j)] = k;
                }
            }
        }
    }
    let mut tris = Vec::with_capacity(n - 2);
    let mut todo = vec![(0, n - 1)];
    while let Some((i, j)) = todo.pop() {
        let k = arg[at(i, j)];
        if k == usize::MAX {
            return None;
        }
        tris.push([i, k, j]);
        if k > i + 1 {
            todo.push((i, k));
        }
        if j > k + 1 {
            todo.push((k, j));
        }
    }
    Some(tris)
}

/// True when the segment between non-adjacent vertices `i` and `j` runs inside the polygon,
/// touching its boundary only at its ends.
fn diagonal(pts: &[DVec2], i: usize, j: usize) -> bool {
    let n = pts.len();
    in_cone(pts, i, j)
        && in_cone(pts, j, i)
        && (0..n).all(|e| {
            let f = (e + 1) % n;
            e == i || e == j || f == i || f == j || !segments_touch(pts[i], pts[j], pts[e], pts[f])
        })
}

/// True when the direction from vertex `i` to `j` starts into the polygon's interior.
fn in_cone(pts: &[DVec2], i: usize, j: usize) -> bool {
    let n = pts.len();
    let (a, v, b, p) = (pts[(i + n - 1) % n], pts[i], pts[(i + 1) % n], pts[j]);
    let side = |o: DVec2, d: DVec2, q: DVec2| (d - o).perp_dot(q - o);
    if side(v, b, a) >= 0.0 {
        side(v, p, a) > 0.0 && side(p, v, b) > 0.0
    } else {
        !(side(v, p, b) >= 0.0 && side(p, v, a) >= 0.0)
    }
}

/// True when the closed segments ab and cd share a point.
fn segments_touch(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let orient = |p: DVec2, q: DVec2, r: DVec2| (q - p).perp_dot(r - p);
    let on = |p: DVec2, q: DVec2, r: DVec2| orient(p, q, r) == 0.0 && (r - p).dot(r - q) <= 0.0;
    let (d1, d2) = (orient(a, b, c), orient(a, b, d));
    let (d3, d4) = (orient(c, d, a), orient(c, d, b));
    (d1 * d2 < 0.0 && d3 * d4 < 0.0) || on(a, b, c) || on(a, b, d) || on(c, d, a) || on(c, d, b)
}

/// An interior point from which every fan triangle is strictly positive, placed to make the
/// fan's smallest angle large; `None` when the search finds no point in the kernel.
fn fan_point(pts: &[DVec2]) -> Option<DVec2> {
    let n = pts.len();
    // Smallest fan angle where the fan is valid; below zero (a scaled signed area, so the
    // search can walk into the kernel) where it is not.
    let score = |p: DVec2| {
        let mut worst = f64::INFINITY;
        for i in 0..n {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            let cross = (b - a).perp_dot(p - a);
            let q = if cross > 0.0 {
                min_angle(a, b, p)
            } else {
                cross
                    / ((b - a).length_squared()
                        + (p - a).length_squared()
                        + (p - b).length_squared())
                    - 1.0
            };
            worst = worst.min(q);
        }
        worst
    };
    let area = polygon_signed_area(pts.iter().copied());
    let mut p = area_centroid(pts, area);
    let mut s = score(p);
    let mut step = 0.25 * area.sqrt();
    const DIRS: [(f64, f64); 8] = [
        (1.0, 0.0),
        (-1.0, 0.0),
        (0.0, 1.0),
        (0.0, -1.0),
        (FRAC_1_SQRT_2, FRAC_1_SQRT_2),
        (-FRAC_1_SQRT_2, FRAC_1_SQRT_2),
        (FRAC_1_SQRT_2, -FRAC_1_SQRT_2),
        (-FRAC_1_SQRT_2, -FRAC_1_SQRT_2),
    ];
    for _ in 0..FAN_SEARCH_STEPS {
        let (q, sq) = DIRS
            .iter()
            .map(|&(x, y)| {
                let q = p + step * DVec2::new(x, y);
                (q, score(q))
            })
            .fold((p, s), |b, c| if c.1 > b.1 { c } else { b });
        if sq > s {
            (p, s) = (q, sq);
        } else {
            step *= 0.5;
        }
    }
    (s > 0.0).then_some(p)
}

fn area_centroid(pts: &[DVec2], area: f64) -> DVec2 {
    let o = pts[0];
    let mut c = DVec2::ZERO;
    for k in 1..pts.len() - 1 {
        let (a, b) = (pts[k] - o, pts[k + 1] - o);
        c += a.perp_dot(b) * (a + b);
    }
    o + c / (6.0 * area)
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

/// Replaces every polygon cell of a 2D mesh by triangles and quads (see the module doc);
/// markers and cell fields are copied to the pieces. Returns the new mesh and how many
/// polygons were split; [`split_polygons_with_stats`] also counts the added points. Fails,
/// naming the cell, on a polygon that cannot be split (clockwise or self-intersecting).
pub fn split_polygons(mesh: &Mesh) -> Result<(Mesh, usize)> {
    split_polygons_with_stats(mesh).map(|(m, s)| (m, s.polygons))
}

/// [`split_polygons`], with counts. Added interior points go to the end of `points`, in the
/// order of their polygons; point fields there get the average of the polygon's vertex
/// values.
pub fn split_polygons_with_stats(mesh: &Mesh) -> Result<(Mesh, SplitStats)> {
    if mesh.dim != 2 {
        return Err(Error::Unsupported(
            "polygon splitting applies to 2D meshes".into(),
        ));
    }
    let mut out = mesh.clone();
    let mut cells = Cells::with_capacity(mesh.cells.len(), mesh.cells.flat_nodes().len());
    let mut marker = Vec::with_capacity(mesh.cells.len());
    let mut parent: Vec<usize> = Vec::with_capacity(mesh.cells.len());
    let mut stats = SplitStats::default();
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
        let split = split_polygon(&pts).ok_or_else(|| {
            Error::InvalidMesh(format!(
                "polygon cell {i} ({} vertices) is clockwise or self-intersecting: it cannot be \
                 split into triangles and quads",
                nodes.len()
            ))
        })?;
        stats.polygons += 1;
        let mut global: Vec<u32> = nodes.to_vec();
        if let Some(p) = split.steiner {
            let new = u32::try_from(out.points.len()).map_err(|_| {
                Error::InvalidMesh("too many points to add a polygon's interior point".into())
            })?;
            let z = nodes
                .iter()
                .map(|&n| mesh.points[n as usize].z)
                .sum::<f64>()
                / nodes.len() as f64;
            out.points.push(DVec3::new(p.x, p.y, z));
            for f in &mut out.point_fields {
                let c = f.components;
                for k in 0..c {
                    let sum: f64 = nodes.iter().map(|&n| f.data[n as usize * c + k]).sum();
                    f.data.push(sum / nodes.len() as f64);
                }
            }
            global.push(new);
            stats.steiner_points += 1;
        }
        for piece in split.pieces {
            let piece: Vec<u32> = piece.iter().map(|&k| global[k]).collect();
            let kind = if piece.len() == 3 {
                CellKind::Triangle
            } else {
                CellKind::Quad
            };
            cells.push(kind, &piece);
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
    Ok((out, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::validate;

    /// The polygon's points plus the split's interior point, if any.
    fn with_steiner(pts: &[DVec2], s: &PolygonSplit) -> Vec<DVec2> {
        pts.iter().copied().chain(s.steiner).collect()
    }

    fn area(pts: &[DVec2], pieces: &[Vec<usize>]) -> f64 {
        pieces
            .iter()
            .map(|p| polygon_signed_area(p.iter().map(|&k| pts[k])))
            .sum()
    }

    /// Area sum, positivity, kinds and conformity (every vertex used); returns the smallest
    /// corner angle in degrees.
    fn check_split(pts: &[DVec2], s: &PolygonSplit) -> f64 {
        let all = with_steiner(pts, s);
        let a = polygon_signed_area(pts.iter().copied());
        assert!((area(&all, &s.pieces) - a).abs() <= 1e-13 * a, "{s:?}");
        for p in &s.pieces {
            assert!(p.len() == 3 || p.len() == 4, "{s:?}");
            assert!(
                polygon_signed_area(p.iter().map(|&k| all[k])) > 0.0,
                "{s:?}"
            );
        }
        let mut used: Vec<usize> = s.pieces.iter().flatten().copied().collect();
        used.sort();
        used.dedup();
        let want: Vec<usize> = (0..all.len()).collect();
        assert_eq!(used, want, "{s:?}");
        worst_corner(&all, &s.pieces).to_degrees()
    }

    fn square_with_hanging_node(dy: f64) -> [DVec2; 5] {
        [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.5, dy),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ]
    }

    #[test]
    fn square_with_a_hanging_node_is_fanned_from_its_centre() {
        let pts = square_with_hanging_node(0.0);
        let s = split_polygon(&pts).unwrap();
        // Over its own vertices the best is 26.57° (atan ½); the fan reaches 45°.
        let own = max_min_triangulation(&pts).unwrap();
        let own_deg = worst_corner(&pts, &merge_quads(&pts, own)).to_degrees();
        assert!(
            (own_deg - 0.5f64.atan().to_degrees()).abs() < 1e-9,
            "{own_deg}"
        );
        let p = s.steiner.expect("a fan");
        assert!((p - DVec2::splat(0.5)).length() < 0.05, "{p}");
        let worst = check_split(&pts, &s);
        assert!(worst > 44.0, "{worst} {s:?}");
        // Two quads across the square's corners and one triangle.
        let mut sizes: Vec<usize> = s.pieces.iter().map(|p| p.len()).collect();
        sizes.sort();
        assert_eq!(sizes, [3, 4, 4], "{s:?}");
    }

    #[test]
    fn near_collinear_hanging_node_makes_no_sliver() {
        // The hanging node off its edge by ±1e-7 (bulging out, then in), as float32 leaves it.
        for dy in [-1e-7, 1e-7] {
            let pts = square_with_hanging_node(dy);
            let s = split_polygon(&pts).unwrap();
            let worst = check_split(&pts, &s);
            assert!(worst >= 20.0, "dy {dy}: {worst}° {s:?}");
            // Over its own vertices alone the best split is still sound.
            let own = max_min_triangulation(&pts).unwrap();
            let own_deg = worst_corner(&pts, &merge_quads(&pts, own)).to_degrees();
            assert!(own_deg >= 20.0, "dy {dy}: {own_deg}°");
        }
        // What broke: greedy ear clipping, with the node bulging out, ends on the sliver.
        let pts = square_with_hanging_node(-1e-7);
        let greedy = ear_clip(&pts).unwrap();
        assert!(worst_corner(&pts, &merge_quads(&pts, greedy)).to_degrees() < 1e-3);
    }

    #[test]
    fn two_opposite_hanging_nodes_make_two_quads_without_a_point() {
        let pts = [
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(2.0, 0.0),
            DVec2::new(2.0, 1.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ];
        let s = split_polygon(&pts).unwrap();
        assert_eq!(s.steiner, None);
        assert_eq!(s.pieces.len(), 2, "{s:?}");
        assert!((check_split(&pts, &s) - 90.0).abs() < 1e-9);
    }

    #[test]
    fn non_convex_hexagon_is_split_conformally() {
        // An arrow shape with one reflex corner at (0.5, 0.3) and one flat corner.
        let pts = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.5, 0.3),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 0.5),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
        ];
        let s = split_polygon(&pts).unwrap();
        let worst = check_split(&pts, &s);
        // No piece may be worse than the greedy clipping of before.
        let greedy = ear_clip(&pts).unwrap();
        let greedy_deg = worst_corner(&pts, &merge_quads(&pts, greedy)).to_degrees();
        assert!(
            worst >= greedy_deg - 1e-9 && worst > 10.0,
            "{worst} {greedy_deg}"
        );
    }

    #[test]
    fn a_polygon_without_a_kernel_is_split_over_its_own_vertices() {
        // A U: the inner sides of its arms face away from each other, so no interior point
        // sees the whole boundary.
        let pts = [
            DVec2::new(0.0, 0.0),
            DVec2::new(3.0, 0.0),
            DVec2::new(3.0, 3.0),
            DVec2::new(2.0, 3.0),
            DVec2::new(2.0, 1.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 3.0),
            DVec2::new(0.0, 3.0),
        ];
        assert_eq!(fan_point(&pts), None);
        let s = split_polygon(&pts).unwrap();
        assert_eq!(s.steiner, None);
        assert!(check_split(&pts, &s) > 10.0);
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

    #[test]
    fn added_points_get_averaged_point_fields_and_pieces_copy_cell_fields() {
        // A pentagon (hanging node 1 at the middle of its bottom edge), and below it two quads
        // sharing that node.
        let mut m = Mesh::new(2);
        for (x, y) in [
            (0.0, 0.0),
            (0.5, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.0, -0.5),
            (0.5, -0.5),
            (1.0, -0.5),
        ] {
            m.points.push(DVec3::new(x, y, 0.0));
        }
        m.push_cell(CellKind::Polygon, &[0, 1, 2, 3, 4], crate::mesh::NO_MARKER);
        m.push_cell(CellKind::Quad, &[5, 6, 1, 0], crate::mesh::NO_MARKER);
        m.push_cell(CellKind::Quad, &[6, 7, 2, 1], crate::mesh::NO_MARKER);
        m.point_fields.push(Field {
            name: "xy".into(),
            components: 2,
            data: m.points.iter().flat_map(|p| [p.x, 10.0 * p.y]).collect(),
        });
        m.cell_fields.push(Field {
            name: "id".into(),
            components: 1,
            data: vec![7.0, 8.0, 9.0],
        });
        let (s, stats) = split_polygons_with_stats(&m).unwrap();
        assert_eq!(
            stats,
            SplitStats {
                polygons: 1,
                steiner_points: 1
            }
        );
        assert_eq!(split_polygons(&m).unwrap().1, 1);
        assert_eq!(s.points.len(), 9);
        assert_eq!(s.points[..8], m.points[..]);
        let f = &s.point_fields[0];
        assert_eq!(f.data.len(), 18);
        // The vertex average of x is 0.5 and of 10 y is 4.
        assert!((f.data[16] - 0.5).abs() < 1e-15 && (f.data[17] - 4.0).abs() < 1e-15);
        let pieces = s.cells.len() - 2;
        assert_eq!(pieces, 3);
        let ids = &s.cell_fields[0].data;
        assert_eq!(ids.len(), s.cells.len());
        assert_eq!(ids.iter().filter(|&&v| v == 7.0).count(), pieces);
        let report = validate(&s);
        assert!(report.findings.is_empty(), "{:?}", report.findings);
        assert!((s.total_measure() - m.total_measure()).abs() < 1e-15);
    }

    /// Splits every polygon of a real fixture; returns the split mesh, its stats and the
    /// smallest corner (degrees) over the pieces of split polygons, with and without the
    /// greedy clipping of before.
    fn split_fixture(rel: &str) -> (Mesh, Mesh, SplitStats, f64, f64) {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures")
            .join(rel);
        let m = crate::io::read_mesh(&path).unwrap();
        let (s, stats) = split_polygons_with_stats(&m).unwrap();
        let (mut worst, mut greedy) = (f64::INFINITY, f64::INFINITY);
        for (kind, nodes) in m.cells.iter() {
            if kind != CellKind::Polygon {
                continue;
            }
            let pts: Vec<DVec2> = nodes
                .iter()
                .map(|&n| m.points[n as usize].truncate())
                .collect();
            let split = split_polygon(&pts).unwrap();
            worst = worst.min(check_split(&pts, &split));
            let g = ear_clip(&pts).unwrap();
            greedy = greedy.min(worst_corner(&pts, &merge_quads(&pts, g)).to_degrees());
        }
        (m, s, stats, worst, greedy)
    }

    #[test]
    fn near_collinear_hanging_nodes_make_no_slivers() {
        // aeroFoil's near-body mesh: 346 polygons whose hanging nodes are off their edges by
        // float32 round-off. Greedy clipping left 0.0016° slivers (checkMesh: aspect ratio
        // 8932); the best split over own vertices reaches 17.7°, with fans 20.56°.
        let (m, s, stats, worst, greedy) = split_fixture("openfoam/aeroFoil/aeroFoil_nearbody.vtk");
        assert!(
            greedy < 0.01,
            "the fixture no longer shows the sliver: {greedy}°"
        );
        assert!(worst >= 20.0, "smallest corner {worst}°");
        assert_eq!(stats.polygons, 346);
        assert!(stats.steiner_points > 0 && stats.steiner_points < stats.polygons);
        assert_eq!(s.points.len(), m.points.len() + stats.steiner_points);
        assert_eq!(s.points[..m.points.len()], m.points[..]);
        let report = validate(&s);
        assert!(report.findings.is_empty(), "{:?}", report.findings);
        let (a, b) = (s.total_measure(), m.total_measure());
        assert!((a - b).abs() <= 1e-12 * b, "area {a} vs {b}");
        assert!(s.cells.kinds().iter().all(|k| *k != CellKind::Polygon));
    }

    #[test]
    fn aerofoil_background_pentagons_are_fanned() {
        // Its 72 polygons are squares with one hanging node: 26.6° over own vertices, ~45°
        // fanned (43.2° at worst, the squares being slightly skewed).
        let (m, s, stats, worst, _) = split_fixture("openfoam/aeroFoil/aeroFoil_background.vtk");
        assert!(worst >= 40.0, "smallest corner {worst}°");
        assert_eq!(stats.polygons, 72);
        assert_eq!(stats.steiner_points, 72);
        let report = validate(&s);
        assert!(report.findings.is_empty(), "{:?}", report.findings);
        let (a, b) = (s.total_measure(), m.total_measure());
        assert!((a - b).abs() <= 1e-12 * b, "area {a} vs {b}");
    }
}

//! Blanking and clean-up on O-grids over Cartesian grids, against brute force.

use std::collections::HashMap;

use glam::{DVec2, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::cleanup::cell_pts;
use super::*;
use crate::geometry::plane::point_segment_distance;
use crate::geometry::{key, EdgeKey};
use crate::interface::HoleRegion;
use crate::mesh::{CellKind, Mesh};

fn grid(lo: f64, hi: f64, n: usize) -> Mesh {
    let mut m = Mesh::new(2);
    let s = (hi - lo) / n as f64;
    for j in 0..=n {
        for i in 0..=n {
            m.points
                .push(DVec3::new(lo + i as f64 * s, lo + j as f64 * s, 0.0));
        }
    }
    let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    for j in 0..n {
        for i in 0..n {
            let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            m.push_cell(CellKind::Quad, &q, crate::mesh::NO_MARKER);
        }
    }
    m
}

/// O-grid annulus r0 → r1 around c, nr × nt quads, rotated by `rot`.
fn ogrid(c: DVec2, r0: f64, r1: f64, nr: usize, nt: usize, rot: f64) -> Mesh {
    let mut m = Mesh::new(2);
    for j in 0..=nr {
        let r = r0 * (r1 / r0).powf(j as f64 / nr as f64);
        for i in 0..nt {
            let a = rot + std::f64::consts::TAU * i as f64 / nt as f64;
            m.points
                .push((c + r * DVec2::new(a.cos(), a.sin())).extend(0.0));
        }
    }
    let id = |i: usize, j: usize| (j * nt + i % nt) as u32;
    for j in 0..nr {
        for i in 0..nt {
            let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            m.push_cell(CellKind::Quad, &q, crate::mesh::NO_MARKER);
        }
    }
    m
}

/// Separating-axis test for two convex polygons (closed: touching counts).
fn convex_overlap(p: &[DVec2], q: &[DVec2]) -> bool {
    for poly in [p, q] {
        let n = poly.len();
        for k in 0..n {
            let axis = (poly[(k + 1) % n] - poly[k]).perp();
            let proj = |s: &[DVec2]| {
                s.iter()
                    .map(|v| v.dot(axis))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                        (a.min(x), b.max(x))
                    })
            };
            let (a0, a1) = proj(p);
            let (b0, b1) = proj(q);
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
    }
    true
}

fn fans_at_vertices(m: &Mesh, keep: &[bool]) -> usize {
    // Number of vertices where the kept cells form more than one edge-connected fan.
    let mut around: HashMap<u32, Vec<usize>> = HashMap::new();
    for i in 0..m.cells.len() {
        if keep[i] {
            for &v in m.cells.nodes(i) {
                around.entry(v).or_default().push(i);
            }
        }
    }
    let mut pinched = 0;
    for (v, cells) in around {
        let edges = |c: usize| -> Vec<EdgeKey> {
            let n = m.cells.nodes(c);
            let k = n.iter().position(|&x| x == v).unwrap();
            vec![key(v, n[(k + 1) % 4]), key(v, n[(k + 3) % 4])]
        };
        // Flood over cells sharing an edge at v.
        let mut seen = vec![false; cells.len()];
        let mut stack = vec![0];
        seen[0] = true;
        while let Some(a) = stack.pop() {
            for b in 0..cells.len() {
                if !seen[b] && edges(cells[a]).iter().any(|e| edges(cells[b]).contains(e)) {
                    seen[b] = true;
                    stack.push(b);
                }
            }
        }
        pinched += seen.iter().any(|s| !s) as usize;
    }
    pinched
}

/// Topo's per-edge arrays against the rule written out: the users of each edge in cell
/// order, the other cell being the last user for the first and the first for the rest.
#[test]
fn topo_edge_arrays_follow_the_first_and_last_user_rule() {
    let mut meshes = vec![grid(0.0, 1.0, 5), ogrid(DVec2::ZERO, 0.3, 1.0, 3, 12, 0.2)];
    // Three triangles on edge 0-1 (non-manifold: the general rule), and a fourth cell.
    let mut m = Mesh::new(2);
    for p in [(0.0, 0.0), (1.0, 0.0), (0.5, 1.0), (0.5, -1.0), (1.5, 0.5)] {
        m.points.push(DVec3::new(p.0, p.1, 0.0));
    }
    for t in [[0u32, 1, 2], [1, 0, 3], [0, 1, 4], [1, 4, 2]] {
        m.push_cell(CellKind::Triangle, &t, crate::mesh::NO_MARKER);
    }
    meshes.push(m);
    for m in &meshes {
        for background in [true, false] {
            let t = Topo::new(m, background);
            let mut users: HashMap<EdgeKey, Vec<usize>> = HashMap::new();
            for (i, (_, nodes)) in m.cells.iter().enumerate() {
                for k in 0..nodes.len() {
                    let e = key(nodes[k], nodes[(k + 1) % nodes.len()]);
                    users.entry(e).or_default().push(i);
                }
            }
            for (i, (_, nodes)) in m.cells.iter().enumerate() {
                let n = nodes.len();
                for k in 0..n {
                    let e = key(nodes[k], nodes[(k + 1) % n]);
                    let u = &users[&e];
                    let (first, last) = (u[0], *u.last().unwrap());
                    let last = if u.len() > 1 { last } else { usize::MAX };
                    let o = if first == i { last } else { first };
                    let want = (o != i && o != usize::MAX).then_some(o);
                    assert_eq!(t.across_edge(i, k), want, "cell {i} edge {k}");
                    let stays = t.roles.get(&e).is_some_and(|r| r.stays());
                    assert_eq!(t.stays[t.off[i] + k], stays);
                    // Edges of one cell are boundary edges and have a role.
                    assert!(u.len() > 1 || t.roles.contains_key(&e));
                }
                let prot = (0..n).any(|k| t.stays[t.off[i] + k]);
                assert_eq!(t.protected[i], prot);
            }
        }
    }
}

#[test]
fn clean_up_leaves_no_overlap_no_narrow_gap_and_no_pinch() {
    let mut rng = ChaCha8Rng::seed_from_u64(20240613);
    let opts = CleanupOptions::default();
    for _ in 0..6 {
        let bg = grid(-2.0, 2.0, rng.gen_range(28..44));
        let c = DVec2::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
        let ov = ogrid(
            c,
            0.3,
            1.3,
            12,
            rng.gen_range(48..80),
            rng.gen_range(0.0..1.0),
        );
        let r = rng.gen_range(0.8..1.1);
        let n = 64;
        let tris = (0..n)
            .map(|k| {
                let a = |k: usize| std::f64::consts::TAU * k as f64 / n as f64;
                let p = |k: usize| c + r * DVec2::new(a(k).cos(), a(k).sin());
                [c, p(k), p(k + 1)]
            })
            .collect();
        let d = HoleRegion::from_triangles(tris);
        let b = blank_with(&bg, &ov, &d, &opts);
        let tb = Topo::new(&bg, true);
        let to = Topo::new(&ov, false);
        assert!(b.overset.kept() > 0 && b.background.kept() > 0);
        // Wall cells of the overset survive.
        for i in 0..ov.cells.len() {
            if to.protected[i] {
                assert!(b.overset.keep[i]);
            }
        }
        // Brute force over all kept pairs.
        for i in (0..bg.cells.len()).filter(|&i| b.background.keep[i]) {
            let p = cell_pts(&bg, &tb, i);
            for j in (0..ov.cells.len()).filter(|&j| b.overset.keep[j]) {
                let q = cell_pts(&ov, &to, j);
                assert!(!convex_overlap(&p, &q), "cells {i} and {j} overlap");
                let mut g = f64::INFINITY;
                for &x in &p {
                    for k in 0..4 {
                        g = g.min(point_segment_distance(x, q[k], q[(k + 1) % 4]));
                    }
                }
                for &x in &q {
                    for k in 0..4 {
                        g = g.min(point_segment_distance(x, p[k], p[(k + 1) % 4]));
                    }
                }
                let limit = opts.gap_factor * tb.h[i].max(to.h[j]);
                assert!(g >= limit, "gap {g} < {limit} between {i} and {j}");
            }
            // No kept background cell meets the body (disc r = 0.3, inscribed polygon).
            assert!(p.iter().all(|x| (*x - c).length() > 0.29));
        }
        assert_eq!(fans_at_vertices(&bg, &b.background.keep), 0);
        assert_eq!(fans_at_vertices(&ov, &b.overset.keep), 0);
        // Every removal is of a cell the D rule had kept.
        assert_eq!(
            b.background.kept() + b.background.removed.len() + b.background.blanked,
            bg.cells.len()
        );
    }
}

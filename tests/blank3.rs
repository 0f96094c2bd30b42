//! 3D blanking and clean-up (`holecut::blank3`): structured hex backgrounds with finer
//! oversets (a rotated hex block; a shell around a cube body with a prism boundary layer),
//! checked against independent brute-force oracles: the D rule, no overlap (vertex-inside by
//! ray parity, cell edges against the other hull), closed 2-manifold hulls, the gap bound.

mod common;

use std::collections::HashMap;

use common::hex_grid::hex_grid;
use glam::{DQuat, DVec3};
use overmend::holecut::blank3::{blank3, Cleanup3Options};
use overmend::holecut::{Blanked, Reason};
use overmend::mesh::{validate, CellKind, Mesh, NO_MARKER};

// ---------------------------------------------------------------------------------------------
// Meshes

/// n³ hexes on [lo, hi]³, rotated by `rot` about the origin.
fn hex_block(n: usize, lo: f64, hi: f64, rot: DQuat) -> Mesh {
    let s = |a: usize| lo + (hi - lo) * a as f64 / n as f64;
    hex_grid(
        [n; 3],
        |i, j, k| rot * DVec3::new(s(i), s(j), s(k)),
        |_, _, _| true,
    )
}

/// `hex_block` with every hex split into the six Kuhn tetrahedra of its 0–6 diagonal
/// (conforming between neighbours), positively oriented.
fn tet_block(n: usize, lo: f64, hi: f64, rot: DQuat) -> Mesh {
    let hexes = hex_block(n, lo, hi, rot);
    let mut m = Mesh::new(3);
    m.points = hexes.points.clone();
    // Hex corners by (x, y, z) bits: 0 (000), 1 (100), 2 (110), 3 (010), 4 (001), ...
    let corner = |bits: usize| [0, 1, 3, 2, 4, 5, 7, 6][bits];
    for c in 0..hexes.cells.len() {
        let h = hexes.cells.nodes(c);
        for perm in [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ] {
            let (b1, b2) = (1 << perm[0], (1 << perm[0]) | (1 << perm[1]));
            let mut t = [h[corner(0)], h[corner(b1)], h[corner(b2)], h[corner(7)]];
            let p = |v: u32| m.points[v as usize];
            let vol = (p(t[1]) - p(t[0]))
                .cross(p(t[2]) - p(t[0]))
                .dot(p(t[3]) - p(t[0]));
            if vol < 0.0 {
                t.swap(1, 2);
            }
            m.push_cell(CellKind::Tetra, &t, NO_MARKER);
        }
    }
    m
}

/// A shell between the cube [-a, a]³ (the body, a wall) and the sphere of radius r: m × m
/// quads per cube face, each split in two triangles, extruded radially as prisms through
/// the layer parameters `s` (0 on the cube, 1 on the sphere). Cells go layer by layer;
/// returns the mesh and the number of cells in the first `nbl` layers (the boundary layer).
fn cube_sphere_shell(a: f64, r: f64, m: usize, s: &[f64], nbl: usize) -> (Mesh, usize) {
    let mut mesh = Mesh::new(3);
    // Cube surface lattice points (i, j, k in 0..=m with one of them at 0 or m).
    let mut lattice: HashMap<[usize; 3], u32> = HashMap::new();
    let mut base: Vec<DVec3> = Vec::new();
    let mut quads: Vec<[u32; 4]> = Vec::new();
    let mut lid = |p: [usize; 3], base: &mut Vec<DVec3>| -> u32 {
        *lattice.entry(p).or_insert_with(|| {
            let c = |i: usize| -a + 2.0 * a * i as f64 / m as f64;
            base.push(DVec3::new(c(p[0]), c(p[1]), c(p[2])));
            (base.len() - 1) as u32
        })
    };
    for axis in 0..3 {
        let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [0usize, m] {
            for u in 0..m {
                for v in 0..m {
                    let mut q = [0u32; 4];
                    for (t, (du, dv)) in [(0, 0), (1, 0), (1, 1), (0, 1)].iter().enumerate() {
                        let mut p = [0usize; 3];
                        p[axis] = side;
                        p[b] = u + du;
                        p[c] = v + dv;
                        q[t] = lid(p, &mut base);
                    }
                    if side == 0 {
                        q.reverse();
                    }
                    quads.push(q);
                }
            }
        }
    }
    let nb = base.len() as u32;
    for &t in s {
        for &p in &base {
            mesh.points.push(p.lerp(r * p.normalize(), t));
        }
    }
    let at = |v: u32, layer: usize| v + nb * layer as u32;
    let mut prisms = 0;
    for layer in 0..s.len() - 1 {
        for q in &quads {
            if layer < s.len() {
                if layer < nbl {
                    prisms += 2;
                }
                for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                    let c: Vec<u32> = tri
                        .iter()
                        .map(|&v| at(v, layer))
                        .chain(tri.iter().map(|&v| at(v, layer + 1)))
                        .collect();
                    mesh.push_cell(CellKind::Prism, &c, NO_MARKER);
                }
            } else {
                let c: Vec<u32> = q
                    .iter()
                    .map(|&v| at(v, layer))
                    .chain(q.iter().map(|&v| at(v, layer + 1)))
                    .collect();
                mesh.push_cell(CellKind::Hexahedron, &c, NO_MARKER);
            }
        }
    }
    (mesh, prisms)
}

/// Layer parameters: `nbl` layers growing from `t0` by `g`, then uniform layers to 1.
fn layers(t0: f64, g: f64, nbl: usize, n_out: usize) -> Vec<f64> {
    let mut s = vec![0.0];
    let mut t = t0;
    for _ in 0..nbl {
        s.push(s.last().unwrap() + t);
        t *= g;
    }
    let start = *s.last().unwrap();
    for k in 1..=n_out {
        s.push(start + (1.0 - start) * k as f64 / n_out as f64);
    }
    s
}

fn skew_rotation() -> DQuat {
    DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 20f64.to_radians())
}

// ---------------------------------------------------------------------------------------------
// Independent oracles

/// Face key → (cell, local face) users, over all cells.
fn face_users(m: &Mesh) -> HashMap<Vec<u32>, Vec<(usize, usize)>> {
    let mut map: HashMap<Vec<u32>, Vec<(usize, usize)>> = HashMap::new();
    for c in 0..m.cells.len() {
        let nodes = m.cells.nodes(c);
        for (k, f) in m.cells.kind(c).faces().iter().enumerate() {
            let mut key: Vec<u32> = f.iter().map(|&l| nodes[l]).collect();
            key.sort_unstable();
            map.entry(key).or_default().push((c, k));
        }
    }
    map
}

/// Hull faces (vertex lists) of a kept set: faces with the region on one side only. The
/// region is the kept cells, plus the far side of boundary faces where `boundary_in(face)`.
fn hull(m: &Mesh, keep: &[bool], boundary_in: &dyn Fn(&[DVec3]) -> bool) -> Vec<Vec<u32>> {
    let mut out = Vec::new();
    for users in face_users(m).values() {
        let (c, k) = users[0];
        let face: Vec<u32> = m.cells.kind(c).faces()[k]
            .iter()
            .map(|&l| m.cells.nodes(c)[l])
            .collect();
        let side0 = keep[c];
        let side1 = if users.len() == 2 {
            keep[users[1].0]
        } else {
            let p: Vec<DVec3> = face.iter().map(|&v| m.points[v as usize]).collect();
            boundary_in(&p)
        };
        if side0 != side1 {
            out.push(face);
        }
    }
    out.sort();
    out
}

fn tris(m: &Mesh, faces: &[Vec<u32>]) -> Vec<[DVec3; 3]> {
    let p = |v: u32| m.points[v as usize];
    let mut t = Vec::new();
    for f in faces {
        t.push([p(f[0]), p(f[1]), p(f[2])]);
        if f.len() == 4 {
            t.push([p(f[0]), p(f[2]), p(f[3])]);
        }
    }
    t
}

/// Every hull edge in exactly two hull faces, and around every hull vertex the hull faces
/// form one cycle (link graph connected, every link vertex of degree 2: Euler
/// characteristic of the link 0 and one component, so the neighbourhood is a disk).
fn assert_closed_manifold(faces: &[Vec<u32>], what: &str) {
    let mut edges: HashMap<(u32, u32), usize> = HashMap::new();
    let mut link: HashMap<u32, Vec<(u32, u32)>> = HashMap::new();
    for f in faces {
        let n = f.len();
        for k in 0..n {
            let (a, b) = (f[k], f[(k + 1) % n]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            link.entry(f[k]).or_default().push((f[(k + n - 1) % n], b));
        }
    }
    for (e, c) in &edges {
        assert_eq!(*c, 2, "{what}: hull edge {e:?} in {c} hull faces");
    }
    for (v, l) in &link {
        let mut deg: HashMap<u32, usize> = HashMap::new();
        for &(a, b) in l {
            *deg.entry(a).or_default() += 1;
            *deg.entry(b).or_default() += 1;
        }
        assert!(
            deg.values().all(|&d| d == 2),
            "{what}: link of hull vertex {v} not 2-regular"
        );
        assert_eq!(deg.len(), l.len(), "{what}: link of {v}: V != E");
        // Connected: walk the cycle.
        let mut adj: HashMap<u32, Vec<u32>> = HashMap::new();
        for &(a, b) in l {
            adj.entry(a).or_default().push(b);
            adj.entry(b).or_default().push(a);
        }
        let start = l[0].0;
        let mut seen = vec![start];
        let mut stack = vec![start];
        while let Some(x) = stack.pop() {
            for &y in &adj[&x] {
                if !seen.contains(&y) {
                    seen.push(y);
                    stack.push(y);
                }
            }
        }
        assert_eq!(
            seen.len(),
            deg.len(),
            "{what}: hull vertex {v} pinched: its link has several cycles"
        );
    }
}

/// Ray parity of p against a closed triangle surface (a fixed skew direction).
fn inside(p: DVec3, tris: &[[DVec3; 3]]) -> bool {
    let d = DVec3::new(0.5773, 0.3141, 0.7536).normalize();
    let far = p + d * 1e3;
    tris.iter().filter(|t| seg_hits(p, far, t)).count() % 2 == 1
}

/// Segment pq crosses triangle t (Möller–Trumbore, plain floats).
fn seg_hits(p: DVec3, q: DVec3, t: &[DVec3; 3]) -> bool {
    let dir = q - p;
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let h = dir.cross(e2);
    let a = e1.dot(h);
    if a.abs() < 1e-300 {
        return false;
    }
    let f = 1.0 / a;
    let s = p - t[0];
    let u = f * s.dot(h);
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let qv = s.cross(e1);
    let v = f * dir.dot(qv);
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    let tt = f * e2.dot(qv);
    (0.0..=1.0).contains(&tt)
}

fn point_segment(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (a + ab * t - p).length()
}

fn point_triangle(p: DVec3, t: &[DVec3; 3]) -> f64 {
    // Projection inside by barycentric coordinates, else the nearest edge.
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let n = e1.cross(e2);
    let w = p - t[0];
    let nn = n.length_squared();
    let b1 = w.cross(e2).dot(n) / nn;
    let b2 = e1.cross(w).dot(n) / nn;
    if b1 >= 0.0 && b2 >= 0.0 && b1 + b2 <= 1.0 {
        return w.dot(n).abs() / nn.sqrt();
    }
    (0..3)
        .map(|k| point_segment(p, t[k], t[(k + 1) % 3]))
        .fold(f64::INFINITY, f64::min)
}

/// Segment–segment distance by ternary search on the convex distance along the first.
fn segment_segment(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    let f = |s: f64| point_segment(a.lerp(b, s), c, d);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..100 {
        let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if f(m1) < f(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    f(lo).min(f(0.0)).min(f(1.0))
}

fn triangle_distance(a: &[DVec3; 3], b: &[DVec3; 3]) -> f64 {
    let mut d = f64::INFINITY;
    for k in 0..3 {
        if seg_hits(a[k], a[(k + 1) % 3], b) || seg_hits(b[k], b[(k + 1) % 3], a) {
            return 0.0;
        }
        d = d.min(point_triangle(a[k], b)).min(point_triangle(b[k], a));
        for l in 0..3 {
            d = d.min(segment_segment(a[k], a[(k + 1) % 3], b[l], b[(l + 1) % 3]));
        }
    }
    d
}

fn mean_edge(m: &Mesh, c: usize) -> f64 {
    let nodes = m.cells.nodes(c);
    let (mut s, mut n) = (0.0, 0);
    for f in m.cells.kind(c).faces() {
        for k in 0..f.len() {
            s += (m.points[nodes[f[k]] as usize] - m.points[nodes[f[(k + 1) % f.len()]] as usize])
                .length();
            n += 1;
        }
    }
    s / n as f64
}

fn face_mean_edge(m: &Mesh, f: &[u32]) -> f64 {
    (0..f.len())
        .map(|k| (m.points[f[k] as usize] - m.points[f[(k + 1) % f.len()] as usize]).length())
        .sum::<f64>()
        / f.len() as f64
}

fn bbox(t: &[DVec3]) -> (DVec3, DVec3) {
    t.iter()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        })
}

/// Every check of the brief on one result. `bg_out` / `ov_in`: does the far side of a
/// boundary face of that mesh belong to its region (background: the exterior; overset: a
/// body). Returns the measured minimum gap ratio (distance / promised bound).
fn check_all(
    bg: &Mesh,
    ov: &Mesh,
    in_d: &dyn Fn(DVec3) -> bool,
    r: &Blanked,
    gap_factor: f64,
    ov_body: &dyn Fn(&[DVec3]) -> bool,
) -> f64 {
    let (kb, ko) = (&r.background.keep, &r.overset.keep);
    // D rule.
    for c in 0..bg.cells.len() {
        if kb[c] {
            assert!(bg
                .cells
                .nodes(c)
                .iter()
                .all(|&v| !in_d(bg.points[v as usize])));
        }
    }
    for c in 0..ov.cells.len() {
        if ko[c] {
            assert!(ov
                .cells
                .nodes(c)
                .iter()
                .all(|&v| in_d(ov.points[v as usize])));
        }
    }
    assert!(r.overset.kept() > 0 && r.background.kept() > 0);
    // Removals recorded once each and consistent with the flags.
    for cut in [&r.background, &r.overset] {
        let mut seen = vec![false; cut.cells_in];
        for rm in &cut.removed {
            assert!(!seen[rm.cell] && !cut.keep[rm.cell]);
            seen[rm.cell] = true;
        }
        assert_eq!(cut.kept() + cut.blanked + cut.removed.len(), cut.cells_in);
    }
    let hb = hull(bg, kb, &|_| true);
    let ho = hull(ov, ko, ov_body);
    assert_closed_manifold(&hb, "background");
    assert_closed_manifold(&ho, "overset");
    let tb = tris(bg, &hb);
    let to = tris(ov, &ho);
    let (olo, ohi) = bbox(&to.iter().flatten().copied().collect::<Vec<_>>());
    // No kept background vertex inside the overset's region (hull incl. bodies), no kept
    // overset vertex inside the background's region (outside its hull = removed part).
    for c in 0..bg.cells.len() {
        if kb[c] {
            for &v in bg.cells.nodes(c) {
                let p = bg.points[v as usize];
                assert!(
                    p.cmplt(olo).any() || p.cmpgt(ohi).any() || !inside(p, &to),
                    "background vertex {v} at {p} inside the overset hull"
                );
            }
        }
    }
    for c in 0..ov.cells.len() {
        if ko[c] {
            for &v in ov.cells.nodes(c) {
                let p = ov.points[v as usize];
                assert!(
                    inside(p, &tb),
                    "overset vertex {v} at {p} in the kept background"
                );
            }
        }
    }
    // Cell edges against the other hull.
    let edges = |m: &Mesh, keep: &[bool]| {
        let mut e = Vec::new();
        for c in 0..m.cells.len() {
            if !keep[c] {
                continue;
            }
            let nodes = m.cells.nodes(c);
            for f in m.cells.kind(c).faces() {
                for k in 0..f.len() {
                    let (a, b) = (nodes[f[k]], nodes[f[(k + 1) % f.len()]]);
                    if a < b {
                        e.push((m.points[a as usize], m.points[b as usize]));
                    }
                }
            }
        }
        e
    };
    let boxes = |t: &[[DVec3; 3]]| t.iter().map(|t| bbox(t)).collect::<Vec<_>>();
    let (bxo, bxb) = (boxes(&to), boxes(&tb));
    for (p, q) in edges(bg, kb) {
        let (lo, hi) = (p.min(q), p.max(q));
        for (t, (tlo, thi)) in to.iter().zip(&bxo) {
            if lo.cmple(*thi).all() && hi.cmpge(*tlo).all() {
                assert!(
                    !seg_hits(p, q, t),
                    "background edge {p}-{q} crosses the overset hull"
                );
            }
        }
    }
    for (p, q) in edges(ov, ko) {
        let (lo, hi) = (p.min(q), p.max(q));
        for (t, (tlo, thi)) in tb.iter().zip(&bxb) {
            if lo.cmple(*thi).all() && hi.cmpge(*tlo).all() {
                assert!(
                    !seg_hits(p, q, t),
                    "overset edge {p}-{q} crosses the background hull"
                );
            }
        }
    }
    // Gap: every hull face of a kept background cell against every overset hull face.
    let owner: HashMap<Vec<u32>, usize> = face_users(bg)
        .into_iter()
        .filter_map(|(k, u)| u.iter().find(|x| kb[x.0]).map(|x| (k, x.0)))
        .collect();
    let mut worst = f64::INFINITY;
    let ov_faces: Vec<([DVec3; 3], f64)> = ho
        .iter()
        .flat_map(|f| {
            let h = face_mean_edge(ov, f);
            tris(ov, std::slice::from_ref(f))
                .into_iter()
                .map(move |t| (t, h))
        })
        .collect();
    let hmax_o = ov_faces.iter().map(|x| x.1).fold(0.0, f64::max);
    for f in &hb {
        let mut key = f.clone();
        key.sort_unstable();
        let Some(&c) = owner.get(&key) else { continue };
        let hc = mean_edge(bg, c);
        for t in tris(bg, std::slice::from_ref(f)) {
            let (lo, hi) = bbox(&t);
            let reach = DVec3::splat(gap_factor * hc.max(hmax_o) * 1.01);
            for (u, hf) in &ov_faces {
                let (ulo, uhi) = bbox(u);
                if (lo - reach).cmpgt(uhi).any() || (hi + reach).cmplt(ulo).any() {
                    continue;
                }
                let bound = gap_factor * hc.max(*hf);
                let d = triangle_distance(&t, u);
                worst = worst.min(d / bound);
                assert!(
                    d >= bound * (1.0 - 1e-9),
                    "gap {d} below the bound {bound} between background cell {c} and an \
                     overset hull face"
                );
            }
        }
    }
    worst
}

fn run(
    bg: &Mesh,
    ov: &Mesh,
    in_d: &(dyn Fn(DVec3) -> bool + Sync),
    opts: &Cleanup3Options,
) -> Blanked {
    blank3(bg, ov, in_d, opts).unwrap_or_else(|e| panic!("blank3 failed: {e}"))
}

fn summary(r: &Blanked) -> String {
    let by = |c: &overmend::holecut::ComponentCut| {
        [
            Reason::Overlap,
            Reason::NarrowGap,
            Reason::Pinch,
            Reason::Isolated,
        ]
        .iter()
        .map(|&x| format!("{x:?} {}", c.removed_by(x)))
        .collect::<Vec<_>>()
        .join(", ")
    };
    format!(
        "passes {}; background in {} blanked {} kept {} ({}); overset in {} blanked {} kept {} ({})",
        r.passes,
        r.background.cells_in,
        r.background.blanked,
        r.background.kept(),
        by(&r.background),
        r.overset.cells_in,
        r.overset.blanked,
        r.overset.kept(),
        by(&r.overset)
    )
}

// ---------------------------------------------------------------------------------------------
// Tests

#[test]
fn rotated_hex_block_over_hex_box() {
    let bg = hex_block(24, -1.0, 1.0, DQuat::IDENTITY);
    let rot = skew_rotation();
    let ov = hex_block(20, -0.5, 0.5, rot);
    assert!(validate(&bg).is_valid() && validate(&ov).is_valid());
    let inv = rot.inverse();
    let in_d = move |p: DVec3| (inv * p).abs().max_element() <= 0.4;
    let opts = Cleanup3Options::default();
    let r = run(&bg, &ov, &in_d, &opts);
    println!("{}", summary(&r));
    let worst = check_all(&bg, &ov, &in_d, &r, opts.gap_factor, &|_| false);
    println!("smallest gap / bound: {worst:.3}");
    // The overset's kept part is D's box less at most a layer: 16³ cells fit in it.
    assert!(r.overset.kept() >= 14 * 14 * 14, "{}", summary(&r));
    // Deterministic, whatever the thread count.
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let again = pool.install(|| run(&bg, &ov, &in_d, &opts));
        assert_eq!(again, r, "{threads} threads");
    }
}

#[test]
fn rotated_tet_block_over_hex_box() {
    let bg = hex_block(24, -1.0, 1.0, DQuat::IDENTITY);
    let rot = skew_rotation();
    let ov = tet_block(12, -0.5, 0.5, rot);
    let rep = validate(&ov);
    assert!(
        rep.is_valid(),
        "{:?}",
        &rep.findings[..rep.findings.len().min(3)]
    );
    let inv = rot.inverse();
    // A ball: D's boundary cuts the tets irregularly.
    let in_d = move |p: DVec3| (inv * p - DVec3::new(0.03, -0.02, 0.01)).length() <= 0.41;
    let opts = Cleanup3Options::default();
    let r = run(&bg, &ov, &in_d, &opts);
    println!("{}", summary(&r));
    let worst = check_all(&bg, &ov, &in_d, &r, opts.gap_factor, &|_| false);
    println!("smallest gap / bound: {worst:.3}");
}

#[test]
fn shell_with_prism_boundary_layer_keeps_it() {
    let bg = hex_block(24, -1.0, 1.0, DQuat::IDENTITY);
    let s = layers(0.01, 1.3, 6, 9);
    let (ov, prisms) = cube_sphere_shell(0.2, 0.7, 8, &s, 6);
    let rep = validate(&ov);
    assert!(
        rep.is_valid(),
        "{:?}",
        &rep.findings[..rep.findings.len().min(3)]
    );
    let in_d = |p: DVec3| p.length() <= 0.55;
    let opts = Cleanup3Options::default();
    let r = run(&bg, &ov, &in_d, &opts);
    println!("{}", summary(&r));
    let body = |p: &[DVec3]| p.iter().all(|q| q.abs().max_element() < 0.2 + 1e-9);
    let worst = check_all(&bg, &ov, &in_d, &r, opts.gap_factor, &body);
    println!("smallest gap / bound: {worst:.3}");
    // Boundary-layer cells (the first layers) inside D: at least 95 % kept.
    let bl_in_d: Vec<usize> = (0..prisms)
        .filter(|&c| {
            ov.cells
                .nodes(c)
                .iter()
                .all(|&v| in_d(ov.points[v as usize]))
        })
        .collect();
    assert_eq!(bl_in_d.len(), prisms);
    let kept = bl_in_d.iter().filter(|&&c| r.overset.keep[c]).count();
    println!("boundary layer: {kept} of {} prisms kept", bl_in_d.len());
    assert!(kept as f64 >= 0.95 * bl_in_d.len() as f64);
    // No background cell inside the body survives (they are inside D here, and inside R_o).
    for c in 0..bg.cells.len() {
        if r.background.keep[c] {
            let p = bg.points[bg.cells.nodes(c)[0] as usize];
            assert!(p.abs().max_element() > 0.2);
        }
    }
}

#[test]
fn d_pinching_at_an_edge_and_reaching_the_fringe_is_cleaned() {
    let bg = hex_block(24, -1.0, 1.0, DQuat::IDENTITY);
    let rot = skew_rotation();
    let ov = hex_block(20, -0.5, 0.5, rot);
    let inv = rot.inverse();
    // Two boxes meeting along the line x = y = 0 (a non-manifold edge of the kept overset
    // cells), the second reaching out through the overset's boundary at x = 0.5.
    let in_d = move |p: DVec3| {
        let q = inv * p;
        let a = q.x >= -0.4 && q.x <= 0.0 && q.y >= -0.4 && q.y <= 0.0;
        let b = q.x >= 0.0 && q.x <= 0.6 && q.y >= 0.0 && q.y <= 0.4;
        q.z.abs() <= 0.4 && (a || b)
    };
    let opts = Cleanup3Options::default();
    let r = run(&bg, &ov, &in_d, &opts);
    println!("{}", summary(&r));
    assert!(r.overset.removed_by(Reason::Pinch) > 0, "{}", summary(&r));
    let worst = check_all(&bg, &ov, &in_d, &r, opts.gap_factor, &|_| false);
    println!("smallest gap / bound: {worst:.3}");
}

#[test]
fn d_touching_at_a_corner_is_cleaned() {
    let bg = hex_block(24, -1.0, 1.0, DQuat::IDENTITY);
    let rot = skew_rotation();
    let ov = hex_block(20, -0.5, 0.5, rot);
    let inv = rot.inverse();
    // Two cubes sharing only the vertex at the origin.
    let in_d = move |p: DVec3| {
        let q = inv * p;
        q.max_element() <= 0.0 && q.min_element() >= -0.4
            || q.min_element() >= 0.0 && q.max_element() <= 0.4
    };
    let opts = Cleanup3Options::default();
    let r = run(&bg, &ov, &in_d, &opts);
    println!("{}", summary(&r));
    assert!(r.overset.removed_by(Reason::Pinch) > 0, "{}", summary(&r));
    check_all(&bg, &ov, &in_d, &r, opts.gap_factor, &|_| false);
}

/// Timing on a million background cells (run by hand: `cargo test --release --test blank3
/// -- --ignored --nocapture`).
#[test]
#[ignore]
fn million_cells_timing() {
    let bg = hex_block(100, -1.0, 1.0, DQuat::IDENTITY);
    let rot = skew_rotation();
    let ov = hex_block(50, -0.5, 0.5, rot);
    let inv = rot.inverse();
    let in_d = move |p: DVec3| (inv * p).abs().max_element() <= 0.4;
    let t = std::time::Instant::now();
    let r = run(&bg, &ov, &in_d, &Cleanup3Options::default());
    println!(
        "{} + {} cells: {:.2} s; {}",
        bg.cells.len(),
        ov.cells.len(),
        t.elapsed().as_secs_f64(),
        summary(&r)
    );
}

/// A background with a body (a cubical hole, its wall cells protected) and an overset whose
/// D comes up to the wall cells without containing their vertices: the overset gives way
/// there, not the background's wall layer.
#[test]
fn background_wall_cells_make_the_overset_give_way() {
    let full = hex_block(24, -1.0, 1.0, DQuat::IDENTITY);
    let mut bg = Mesh::new(3);
    bg.points = full.points.clone();
    for c in 0..full.cells.len() {
        let nodes = full.cells.nodes(c);
        let centre = nodes
            .iter()
            .map(|&v| full.points[v as usize])
            .sum::<DVec3>()
            / 8.0;
        if centre.abs().max_element() > 0.25 {
            bg.push_cell(CellKind::Hexahedron, nodes, NO_MARKER);
        }
    }
    let rot = skew_rotation();
    let shift = DVec3::new(0.5, 0.0, 0.0);
    let mut ov = hex_block(14, -0.35, 0.35, rot);
    for p in &mut ov.points {
        *p += shift;
    }
    let inv = rot.inverse();
    // Clear of the wall cells' vertices (x ≤ 1/3 next to the body's +x face).
    let in_d = move |p: DVec3| (inv * (p - shift)).abs().max_element() <= 0.27 && p.x >= 0.34;
    let opts = Cleanup3Options::default();
    let r = run(&bg, &ov, &in_d, &opts);
    println!("{}", summary(&r));
    let ov_gave_way =
        r.overset.removed_by(Reason::Overlap) + r.overset.removed_by(Reason::NarrowGap);
    assert!(ov_gave_way > 0, "{}", summary(&r));
    // Every background cell with a face on the body is still there.
    for c in 0..bg.cells.len() {
        let on_body = bg
            .cells
            .nodes(c)
            .iter()
            .filter(|&&v| bg.points[v as usize].abs().max_element() <= 0.25 + 1e-12)
            .count();
        if on_body >= 4 {
            assert!(r.background.keep[c], "background wall cell {c} removed");
        }
    }
    check_all(&bg, &ov, &in_d, &r, opts.gap_factor, &|_| false);
}

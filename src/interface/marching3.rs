//! The zero level of a node field on a balanced octree, watertight across level changes
//! (thesis §2.2.1.2 and §5.3, whose fig. 5.6 shows the holes naive marching cubes leaves at
//! hanging nodes).
//!
//! The field is made piecewise linear on a conforming tetrahedral decomposition of the
//! leaves, and its zero level is extracted by marching tetrahedra:
//!
//! - each leaf face is fanned into triangles from the face centre through every octree node on
//!   the face's boundary (its corners and the hanging midpoints of its edges); a face whose
//!   neighbour is finer (its centre is a node) is first split into its 4 sub-faces, each
//!   fanned the same way; every face triangle is joined to the leaf centre;
//! - the value at a face centre is the mean of that (sub-)face's 4 corner values, summed in
//!   lattice-key order so both leaves sharing the face compute the same bits; the value at
//!   a leaf centre is the mean of its 8 corners.
//!
//! Both leaves on either side of a face see the same nodes on it (2:1 balance across faces,
//! edges and corners guarantees that the sub-faces of a split face carry no further hanging
//! nodes), so they triangulate it identically and the decomposition is conforming: the zero
//! level, piecewise linear on each tet face, is shared exactly. Surface vertices are keyed by
//! the lattice keys of their edge's endpoints and interpolated with the endpoints in key
//! order. Where {φ > 0} reaches the root's boundary, the surface is closed by the positive
//! part of the boundary faces, so it always bounds {φ > 0} ∩ root.
//!
//! φ = 0 at a node is treated as "not > 0" everywhere by replacing every value ≤ 0 (and any
//! NaN) by at most −τ, τ = 10⁻¹² · max|φ|; derived centre values get the same treatment. No
//! vertex of the decomposition is then exactly zero and the surface is closed.

use std::collections::HashMap;

use glam::DVec3;

use crate::auxgrid::octree::{pack, unpack, Octree, FACE_AXIS, FACE_EDGES, HEX_FACES, LATTICE};

/// A closed triangulated surface: the boundary of {φ > 0}, normals pointing out of it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Surface3 {
    pub points: Vec<DVec3>,
    /// Counter-clockwise seen from outside {φ > 0}; vertices shared between triangles.
    pub triangles: Vec<[u32; 3]>,
}

impl Surface3 {
    /// The volume enclosed (divergence theorem), positive for outward normals.
    pub fn enclosed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.points[i as usize]);
                a.dot(b.cross(c))
            })
            .sum::<f64>()
            / 6.0
    }

    /// Total area.
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.points[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }
}

/// A vertex of the tetrahedral decomposition.
#[derive(Debug, Clone, Copy)]
struct V {
    key: u64,
    p: DVec3,
    f: f64,
}

/// The node values with zeros pushed below zero ([module docs](self)).
#[derive(Debug, Clone, PartialEq)]
struct Field {
    phi: Vec<f64>,
    tau: f64,
}

impl Field {
    fn new(phi: &[f64]) -> Field {
        let big = phi
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let tau = if big > 0.0 { big * 1e-12 } else { 1e-300 };
        let mut f = Field {
            phi: Vec::new(),
            tau,
        };
        f.phi = phi.iter().map(|&v| f.nudge(v)).collect();
        f
    }

    fn nudge(&self, v: f64) -> f64 {
        if v > 0.0 {
            v
        } else {
            v.min(-self.tau)
        }
    }

    /// Mean of four vertices' values, summed in key order.
    fn mean4(&self, mut q: [V; 4]) -> f64 {
        q.sort_unstable_by_key(|v| v.key);
        self.nudge((q[0].f + q[1].f + q[2].f + q[3].f) * 0.25)
    }
}

/// Where a tet lies: whether its face triangle (F, u, v) is on the root's boundary.
#[derive(Debug, Clone, Copy)]
struct TetInfo {
    on_root: bool,
}

/// Face of a leaf a point at offset `d` from the leaf centre lies in the pyramid of.
fn face_of_offset(d: DVec3) -> usize {
    let a = d.abs();
    if a.x >= a.y && a.x >= a.z {
        if d.x >= 0.0 {
            3
        } else {
            5
        }
    } else if a.y >= a.z {
        if d.y >= 0.0 {
            4
        } else {
            2
        }
    } else if d.z >= 0.0 {
        1
    } else {
        0
    }
}

/// Calls `emit` with every tet `[C, F, u, v]` of leaf `l` (positively oriented: (F, u, v)
/// is a face triangle counter-clockwise seen from outside the leaf), only those of face
/// `only_face` when given.
fn for_each_tet(
    tree: &Octree,
    field: &Field,
    l: usize,
    only_face: Option<usize>,
    mut emit: impl FnMut(TetInfo, [V; 4]),
) {
    let keys = tree.leaf_corner_keys(l);
    let leaf = tree.leaf(l);
    let (mask, ids) = tree.leaf_hanging(l);
    let nodes = tree.nodes();
    let node = |id: u32| V {
        key: tree.node_key(id as usize),
        p: nodes[id as usize],
        f: field.phi[id as usize],
    };
    let mut hang = [None::<V>; 18];
    let mut k = 0;
    for (b, h) in hang.iter_mut().enumerate() {
        if mask >> b & 1 == 1 {
            *h = Some(node(ids[k]));
            k += 1;
        }
    }
    let cv = leaf.corners.map(node);
    let (lo, w) = tree.leaf_lattice(l);
    let ck = [lo[0] + w / 2, lo[1] + w / 2, lo[2] + w / 2];
    let centre = V {
        key: pack(ck),
        p: tree.lattice_point(ck),
        f: field.nudge(cv.iter().map(|v| v.f).sum::<f64>() * 0.125),
    };
    let lattice_mid = |a: &V, b: &V| -> [u32; 3] {
        let (ka, kb) = (unpack(a.key), unpack(b.key));
        [0, 1, 2].map(|i| (ka[i] + kb[i]) / 2)
    };
    let mut fan = |quad: [V; 4], mids: [Option<V>; 4], on_root: bool| {
        let fk = lattice_mid(&quad[0], &quad[2]);
        let fc = V {
            key: pack(fk),
            p: tree.lattice_point(fk),
            f: field.mean4(quad),
        };
        let mut cyc = [quad[0]; 8];
        let mut n = 0;
        for i in 0..4 {
            cyc[n] = quad[i];
            n += 1;
            if let Some(m) = mids[i] {
                cyc[n] = m;
                n += 1;
            }
        }
        for i in 0..n {
            emit(TetInfo { on_root }, [centre, fc, cyc[i], cyc[(i + 1) % n]]);
        }
    };
    for (f, q) in HEX_FACES.iter().enumerate() {
        if only_face.is_some_and(|o| o != f) {
            continue;
        }
        let quad = q.map(|c| cv[c]);
        let mids: [Option<V>; 4] = FACE_EDGES[f].map(|e| hang[e]);
        let plane = keys[q[0]][FACE_AXIS[f]];
        let on_root = plane == 0 || plane == LATTICE;
        match (hang[12 + f], mids) {
            (Some(m), [Some(m0), Some(m1), Some(m2), Some(m3)]) => {
                let [c0, c1, c2, c3] = quad;
                for sub in [
                    [c0, m0, m, m3],
                    [m0, c1, m1, m],
                    [m, m1, c2, m2],
                    [m3, m, m2, c3],
                ] {
                    fan(sub, [None; 4], on_root);
                }
            }
            _ => {
                debug_assert!(hang[12 + f].is_none(), "split face without its midpoints");
                fan(quad, mids, on_root);
            }
        }
    }
}

/// Even permutations of a tet's vertices putting vertex `i` first.
const EVEN_FIRST: [[usize; 4]; 4] = [[0, 1, 2, 3], [1, 0, 3, 2], [2, 0, 1, 3], [3, 0, 2, 1]];

/// Even permutation `(i, j, k, l)` for a pair `{i, j}` (indexed by the pair's bit mask).
fn pair_perm(mask: u32) -> [usize; 4] {
    match mask {
        0b0011 => [0, 1, 2, 3],
        0b0101 => [0, 2, 3, 1],
        0b1001 => [0, 3, 1, 2],
        0b0110 => [1, 2, 0, 3],
        0b1010 => [1, 3, 2, 0],
        _ => [2, 3, 0, 1],
    }
}

#[derive(Default)]
struct Builder {
    ids: HashMap<(u64, u64), u32, foldhash::fast::FixedState>,
    surface: Surface3,
}

impl Builder {
    /// The surface vertex on edge a–b (values of opposite signs), computed once per edge from
    /// the endpoints in key order.
    fn cross(&mut self, a: V, b: V) -> u32 {
        let (u, v) = if a.key < b.key { (a, b) } else { (b, a) };
        let pts = &mut self.surface.points;
        *self.ids.entry((u.key, v.key)).or_insert_with(|| {
            let t = u.f / (u.f - v.f);
            let mut p = u.p + (v.p - u.p) * t;
            // Keep crossings on axis-aligned edges exactly on them.
            for i in 0..3 {
                if u.p[i] == v.p[i] {
                    p[i] = u.p[i];
                }
            }
            pts.push(p);
            (pts.len() - 1) as u32
        })
    }

    /// A vertex of the decomposition itself (cap corners on the root's boundary).
    fn vertex(&mut self, a: V) -> u32 {
        let pts = &mut self.surface.points;
        *self.ids.entry((a.key, a.key)).or_insert_with(|| {
            pts.push(a.p);
            (pts.len() - 1) as u32
        })
    }

    fn tri(&mut self, t: [u32; 3]) {
        self.surface.triangles.push(t);
    }

    /// Marching tetrahedra on a positively oriented tet.
    fn march(&mut self, t: &[V; 4]) {
        let mask = (0..4).fold(0u32, |m, i| m | ((t[i].f > 0.0) as u32) << i);
        match mask.count_ones() {
            1 | 3 => {
                // The lone vertex, positive (normal away from it) or negative (towards it).
                let lone = if mask.count_ones() == 1 {
                    mask.trailing_zeros()
                } else {
                    (!mask & 0xf).trailing_zeros()
                } as usize;
                let [i, j, k, l] = EVEN_FIRST[lone];
                let (a, b, c) = (
                    self.cross(t[i], t[j]),
                    self.cross(t[i], t[k]),
                    self.cross(t[i], t[l]),
                );
                if mask.count_ones() == 1 {
                    self.tri([a, b, c]);
                } else {
                    self.tri([a, c, b]);
                }
            }
            2 => {
                let [i, j, k, l] = pair_perm(mask);
                let ik = self.cross(t[i], t[k]);
                let il = self.cross(t[i], t[l]);
                let jl = self.cross(t[j], t[l]);
                let jk = self.cross(t[j], t[k]);
                self.tri([ik, il, jl]);
                self.tri([ik, jl, jk]);
            }
            _ => {}
        }
    }

    /// The positive part of a boundary triangle (counter-clockwise seen from outside the
    /// root), as cap triangles.
    fn cap(&mut self, t: [V; 3]) {
        let mut poly = [0u32; 4];
        let mut n = 0;
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a.f > 0.0 {
                poly[n] = self.vertex(a);
                n += 1;
            }
            if (a.f > 0.0) != (b.f > 0.0) {
                poly[n] = self.cross(a, b);
                n += 1;
            }
        }
        for k in 1..n.saturating_sub(1) {
            self.tri([poly[0], poly[k], poly[k + 1]]);
        }
    }
}

/// Whether every node on leaf `l`'s closure has the same sign: Some(positive) or None.
fn uniform_sign(tree: &Octree, field: &Field, l: usize) -> Option<bool> {
    let corners = tree.leaf(l).corners;
    let s = field.phi[corners[0] as usize] > 0.0;
    let (_, ids) = tree.leaf_hanging(l);
    corners
        .iter()
        .chain(ids)
        .all(|&n| (field.phi[n as usize] > 0.0) == s)
        .then_some(s)
}

fn touches_root_boundary(tree: &Octree, l: usize) -> bool {
    let (lo, w) = tree.leaf_lattice(l);
    lo.iter().any(|&v| v == 0 || v + w == LATTICE)
}

/// The closed boundary of {φ > 0} (φ: one value per node of `tree`), oriented with normals
/// pointing out of it; where the region reaches the root's boundary it is closed by the
/// root's faces.
pub fn zero_level(tree: &Octree, phi: &[f64]) -> Surface3 {
    assert_eq!(phi.len(), tree.node_count(), "one value per octree node");
    let field = Field::new(phi);
    let mut b = Builder::default();
    for l in 0..tree.leaf_count() {
        let uniform = uniform_sign(tree, &field, l);
        let cap = touches_root_boundary(tree, l);
        match uniform {
            Some(false) => continue,
            Some(true) if !cap => continue,
            _ => {}
        }
        for_each_tet(tree, &field, l, None, |info, t| {
            if uniform.is_none() {
                b.march(&t);
            }
            if info.on_root {
                b.cap([t[1], t[2], t[3]]);
            }
        });
    }
    b.surface
}

/// The region {φ > 0} under the piecewise-linear interpolation of [`zero_level`]: its
/// boundary is exactly that surface.
#[derive(Debug, Clone, PartialEq)]
pub struct Region3 {
    tree: Octree,
    field: Field,
}

impl Region3 {
    /// The region of `phi` (one value per node of `tree`); clones both.
    pub fn new(tree: &Octree, phi: &[f64]) -> Region3 {
        assert_eq!(phi.len(), tree.node_count(), "one value per octree node");
        Region3 {
            tree: tree.clone(),
            field: Field::new(phi),
        }
    }

    /// The octree the region lives on.
    pub fn tree(&self) -> &Octree {
        &self.tree
    }

    /// The piecewise-linear interpolant at `p` (node zeros pushed to −τ), None outside the
    /// root.
    pub fn value(&self, p: DVec3) -> Option<f64> {
        let l = self.tree.locate(p)?;
        Some(self.value_in_leaf(l, p))
    }

    /// [`Region3::value`] at `p` in leaf `l` (the leaf holding it).
    fn value_in_leaf(&self, l: usize, p: DVec3) -> f64 {
        let leaf = self.tree.leaf(l);
        let c = leaf.lo + DVec3::splat(0.5 * leaf.size);
        let face = face_of_offset(p - c);
        let mut best = (f64::NEG_INFINITY, 0.0);
        for_each_tet(&self.tree, &self.field, l, Some(face), |_, t| {
            let lam = barycentric(&t, p);
            let m = lam.iter().copied().fold(f64::INFINITY, f64::min);
            if m > best.0 {
                best = (m, (0..4).map(|i| lam[i] * t[i].f).sum());
            }
        });
        best.1
    }

    /// True when the interpolant is positive at `p`; false outside the root.
    pub fn contains(&self, p: DVec3) -> bool {
        let Some(l) = self.tree.locate(p) else {
            return false;
        };
        // Every node of the leaf on one side: so is the interpolant, which the leaf's tets
        // build from those values and their means (most queries are far from D's boundary).
        match uniform_sign(&self.tree, &self.field, l) {
            Some(s) => s,
            None => self.value_in_leaf(l, p) > 0.0,
        }
    }

    /// Volume of {φ > 0}, exact for the piecewise-linear field (summed per tet).
    pub fn volume(&self) -> f64 {
        let mut total = 0.0;
        for l in 0..self.tree.leaf_count() {
            match uniform_sign(&self.tree, &self.field, l) {
                Some(false) => {}
                Some(true) => total += self.tree.leaf(l).size.powi(3),
                None => {
                    let mut v = 0.0;
                    for_each_tet(&self.tree, &self.field, l, None, |_, t| {
                        v += positive_volume(&t)
                    });
                    total += v;
                }
            }
        }
        total
    }

    /// True when φ is positive nowhere (no node value > 0; then no interpolated value is).
    pub fn is_empty(&self) -> bool {
        !self.field.phi.iter().any(|&v| v > 0.0)
    }
}

fn barycentric(t: &[V; 4], p: DVec3) -> [f64; 4] {
    let a = t[0].p;
    let (b, c, d, q) = (t[1].p - a, t[2].p - a, t[3].p - a, p - a);
    let vol = b.dot(c.cross(d));
    let lb = q.dot(c.cross(d)) / vol;
    let lc = b.dot(q.cross(d)) / vol;
    let ld = b.dot(c.cross(q)) / vol;
    [1.0 - lb - lc - ld, lb, lc, ld]
}

fn tet_volume(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    ((b - a).dot((c - a).cross(d - a)) / 6.0).abs()
}

/// Volume of the part of a tet where its linear field is positive (no value is zero).
fn positive_volume(t: &[V; 4]) -> f64 {
    let pos: Vec<usize> = (0..4).filter(|&i| t[i].f > 0.0).collect();
    let all = tet_volume(t[0].p, t[1].p, t[2].p, t[3].p);
    let at = |i: usize, j: usize| {
        let s = t[i].f / (t[i].f - t[j].f);
        t[i].p + (t[j].p - t[i].p) * s
    };
    // The corner tet cut off at vertex i: its fraction is the product of the edge fractions.
    let corner = |i: usize| {
        (0..4)
            .filter(|&j| j != i)
            .map(|j| t[i].f / (t[i].f - t[j].f))
            .product::<f64>()
            * all
    };
    match pos.len() {
        0 => 0.0,
        4 => all,
        1 => corner(pos[0]),
        3 => {
            let neg = (0..4).find(|&i| t[i].f <= 0.0).expect("one negative");
            all - corner(neg)
        }
        _ => {
            // A prism between the triangles at the two positive vertices (planar faces: on
            // two tet faces and the zero plane), split into three tets.
            let (i, j) = (pos[0], pos[1]);
            let neg: Vec<usize> = (0..4).filter(|&k| t[k].f <= 0.0).collect();
            let (k, l) = (neg[0], neg[1]);
            let (p0, p1, p2) = (t[i].p, at(i, k), at(i, l));
            let (q0, q1, q2) = (t[j].p, at(j, k), at(j, l));
            tet_volume(p0, p1, p2, q2) + tet_volume(p0, p1, q1, q2) + tet_volume(p0, q0, q1, q2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::collections::HashMap as Map;

    /// An octree over [-1, 1]³ refined to `fine` on the half x > 0 of a sphere of radius `r`
    /// and to `coarse` elsewhere near it, so the surface crosses level changes.
    fn one_sided_tree(r: f64, fine: f64, coarse: f64) -> Octree {
        let targets = sphere_targets(DVec3::ZERO, r, fine, coarse);
        Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, 2_000_000).unwrap()
    }

    /// Target points on a sphere: size `fine` where x > c.x, `coarse` elsewhere.
    fn sphere_targets(c: DVec3, r: f64, fine: f64, coarse: f64) -> Vec<(DVec3, f64)> {
        let mut targets = Vec::new();
        let n = (std::f64::consts::TAU * r / (0.5 * fine.min(coarse))).ceil() as usize;
        for i in 0..n {
            let th = std::f64::consts::PI * (i as f64 + 0.5) / n as f64;
            let m = ((2 * n) as f64 * th.sin()).ceil().max(1.0) as usize;
            for j in 0..m {
                let ph = std::f64::consts::TAU * j as f64 / m as f64;
                let d = r * DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
                targets.push((c + d, if d.x > 0.0 { fine } else { coarse }));
            }
        }
        targets
    }

    /// The uniform-leaf shortcut of `contains` says what the interpolant says: seeded
    /// points over a graded tree, a sphere's φ crossing level changes.
    #[test]
    fn contains_agrees_with_the_interpolant() {
        let tree = one_sided_tree(0.6, 0.05, 0.2);
        let phi: Vec<f64> = tree.nodes().iter().map(|p| 0.6 - p.length()).collect();
        let region = Region3::new(&tree, &phi);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut inside = 0;
        for _ in 0..50_000 {
            let p = DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 2.2 - DVec3::splat(1.1);
            let want = region.value(p).is_some_and(|v| v > 0.0);
            assert_eq!(region.contains(p), want, "{p}");
            inside += usize::from(want);
        }
        assert!(inside > 1000);
    }

    /// Watertight and consistently oriented: each directed edge exactly once and its
    /// reverse exactly once. Returns the number of undirected edges.
    fn check_closed(s: &Surface3) -> usize {
        let mut directed: Map<(u32, u32), u32> = Map::new();
        for t in &s.triangles {
            assert!(
                t[0] != t[1] && t[1] != t[2] && t[0] != t[2],
                "degenerate {t:?}"
            );
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(a, b), &n) in &directed {
            assert_eq!(n, 1, "directed edge {a}->{b} used {n} times");
            assert_eq!(
                directed.get(&(b, a)),
                Some(&1),
                "edge {a}-{b} has one side only"
            );
        }
        directed.len() / 2
    }

    /// Ray parity against the surface (Möller–Trumbore), along a fixed generic direction.
    fn ray_inside(s: &Surface3, p: DVec3) -> bool {
        let d = DVec3::new(0.5731, 0.3119, 0.7577).normalize();
        let mut n = 0;
        for t in &s.triangles {
            let [a, b, c] = t.map(|i| s.points[i as usize]);
            let (e1, e2) = (b - a, c - a);
            let h = d.cross(e2);
            let det = e1.dot(h);
            if det.abs() < 1e-300 {
                continue;
            }
            let f = 1.0 / det;
            let sv = p - a;
            let u = f * sv.dot(h);
            if !(0.0..=1.0).contains(&u) {
                continue;
            }
            let q = sv.cross(e1);
            let v = f * d.dot(q);
            if v < 0.0 || u + v > 1.0 {
                continue;
            }
            if f * e2.dot(q) > 0.0 {
                n += 1;
            }
        }
        n % 2 == 1
    }

    fn sphere_phi(tree: &Octree, c: DVec3, r: f64) -> Vec<f64> {
        tree.nodes().iter().map(|&p| r - (p - c).length()).collect()
    }

    fn has_level_change_on_surface(tree: &Octree, phi: &[f64]) -> bool {
        (0..tree.leaf_count()).any(|l| {
            let leaf = tree.leaf(l);
            let (mask, _) = tree.leaf_hanging(l);
            let pos = leaf
                .corners
                .iter()
                .filter(|&&n| phi[n as usize] > 0.0)
                .count();
            mask != 0 && pos > 0 && pos < 8
        })
    }

    #[test]
    fn sphere_across_level_changes_is_closed_oriented_and_converges() {
        let r = 0.6;
        let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let mut errors = Vec::new();
        for (fine, coarse) in [(0.1, 0.2), (0.05, 0.1), (0.025, 0.05)] {
            let tree = one_sided_tree(r, fine, coarse);
            let phi = sphere_phi(&tree, DVec3::new(0.013, -0.021, 0.007), r);
            assert!(has_level_change_on_surface(&tree, &phi));
            let s = zero_level(&tree, &phi);
            let edges = check_closed(&s);
            // A closed surface of genus 0: V − E + F = 2.
            assert_eq!(
                s.points.len() as i64 - edges as i64 + s.triangles.len() as i64,
                2
            );
            let region = Region3::new(&tree, &phi);
            let (vs, vr) = (s.enclosed_volume(), region.volume());
            assert!(
                (vs - vr).abs() <= 1e-9 * vr,
                "surface {vs} vs region {vr} at h = {fine}"
            );
            errors.push((vr - exact).abs() / exact);
        }
        assert!(errors[2] < 0.01, "{errors:?}");
        assert!(errors[1] < errors[0] && errors[2] < errors[1], "{errors:?}");
    }

    #[test]
    fn contains_agrees_with_ray_parity_and_value_is_continuous() {
        let r = 0.55;
        let tree = one_sided_tree(r, 0.06, 0.12);
        let c = DVec3::new(0.02, 0.01, -0.03);
        let phi = sphere_phi(&tree, c, r);
        let s = zero_level(&tree, &phi);
        let region = Region3::new(&tree, &phi);
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let mut inside = 0;
        for _ in 0..2000 {
            let p = DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 1.6 - DVec3::splat(0.8);
            let a = region.contains(p);
            assert_eq!(a, ray_inside(&s, p), "at {p}");
            inside += a as usize;
            // Near the surface the interpolant is close to the SDF.
            let v = region.value(p).unwrap();
            let sdf = r - (p - c).length();
            if sdf.abs() < 0.05 {
                assert!((v - sdf).abs() < 0.03, "{p}: {v} vs {sdf}");
            }
        }
        assert!(inside > 300 && inside < 1700, "{inside}");
        for n in (0..tree.node_count()).step_by(97) {
            let v = region.value(tree.nodes()[n]).unwrap();
            assert!((v - region.field.phi[n]).abs() < 1e-12);
        }
        assert!(!region.contains(DVec3::splat(5.0)));
        assert_eq!(region.value(DVec3::splat(5.0)), None);
    }

    #[test]
    fn two_blobs_make_two_closed_components() {
        let (c1, c2) = (DVec3::new(-0.4, 0.0, 0.0), DVec3::new(0.4, 0.05, 0.0));
        let mut targets = sphere_targets(c1, 0.3, 0.03, 0.06);
        targets.extend(sphere_targets(c2, 0.25, 0.03, 0.06));
        let tree = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, 2_000_000).unwrap();
        assert!(has_level_change_on_surface(
            &tree,
            &tree
                .nodes()
                .iter()
                .map(|&p| 0.3 - (p - c1).length())
                .collect::<Vec<_>>()
        ));
        let phi: Vec<f64> = tree
            .nodes()
            .iter()
            .map(|&p| (0.3 - (p - c1).length()).max(0.25 - (p - c2).length()))
            .collect();
        let s = zero_level(&tree, &phi);
        let edges = check_closed(&s);
        let chi = s.points.len() as i64 - edges as i64 + s.triangles.len() as i64;
        assert_eq!(chi, 4, "two spheres");
        // Connected components by shared vertices.
        let mut parent: Vec<u32> = (0..s.points.len() as u32).collect();
        fn find(p: &mut [u32], mut x: u32) -> u32 {
            while p[x as usize] != x {
                p[x as usize] = p[p[x as usize] as usize];
                x = p[x as usize];
            }
            x
        }
        for t in &s.triangles {
            for k in 1..3 {
                let (a, b) = (find(&mut parent, t[0]), find(&mut parent, t[k]));
                parent[a as usize] = b;
            }
        }
        let mut roots: Vec<u32> = (0..s.points.len() as u32)
            .map(|x| find(&mut parent, x))
            .collect();
        roots.sort_unstable();
        roots.dedup();
        assert_eq!(roots.len(), 2);
        let region = Region3::new(&tree, &phi);
        let exact = 4.0 / 3.0 * std::f64::consts::PI * (0.3f64.powi(3) + 0.25f64.powi(3));
        assert!((s.enclosed_volume() - region.volume()).abs() <= 1e-9 * exact);
        let err = (region.volume() - exact).abs() / exact;
        assert!(err < 0.02, "relative volume error {err}");
    }

    #[test]
    fn exact_zeros_at_nodes_stay_closed_and_consistent() {
        let tree = one_sided_tree(0.5, 0.1, 0.2);
        // A node plane z = z0 near 0.1: φ is exactly zero at every node on it.
        let z0 = tree
            .nodes()
            .iter()
            .map(|p| p.z)
            .min_by(|a, b| (a - 0.1).abs().total_cmp(&(b - 0.1).abs()))
            .unwrap();
        // A sphere cut by that plane (closed, with zeros on the flat face) and the half-space
        // above it (reaching the root's boundary).
        let phi: Vec<f64> = tree
            .nodes()
            .iter()
            .map(|p| (p.z - z0).min(0.6 - p.length()))
            .collect();
        let zeros = phi.iter().filter(|&&v| v == 0.0).count();
        let phi2: Vec<f64> = tree.nodes().iter().map(|p| p.z - z0).collect();
        let zeros2 = phi2.iter().filter(|&&v| v == 0.0).count();
        assert!(zeros > 10 && zeros2 > zeros, "{zeros} {zeros2}");
        for (phi, z) in [(phi, zeros), (phi2, zeros2)] {
            let s = zero_level(&tree, &phi);
            check_closed(&s);
            let region = Region3::new(&tree, &phi);
            let (vs, vr) = (s.enclosed_volume(), region.volume());
            assert!(
                (vs - vr).abs() <= 1e-9 * vr.max(1e-300),
                "{vs} vs {vr} ({z} zeros)"
            );
            // A node with φ = 0 is not inside.
            for n in (0..tree.node_count()).filter(|&n| phi[n] == 0.0).take(50) {
                assert!(!region.contains(tree.nodes()[n]));
            }
        }
        // The half-space z > z0 meets the root's top: the cap closes it; its volume is known.
        let phi2: Vec<f64> = tree.nodes().iter().map(|p| p.z - z0).collect();
        let region = Region3::new(&tree, &phi2);
        let top = tree.root_lo().z + tree.root_size();
        let want = tree.root_size().powi(2) * (top - z0);
        assert!((region.volume() - want).abs() < 1e-9 * want);
        assert!(Region3::new(&tree, &vec![0.0; tree.node_count()]).is_empty());
        assert!(zero_level(&tree, &vec![-1.0; tree.node_count()])
            .triangles
            .is_empty());
    }

    #[test]
    fn region_is_send_and_sync() {
        fn check<T: Send + Sync + Clone + std::fmt::Debug>() {}
        check::<Region3>();
        check::<Octree>();
    }

    #[test]
    fn whole_root_positive_gives_the_root_boundary() {
        let tree = one_sided_tree(0.5, 0.2, 0.4);
        let phi = vec![1.0; tree.node_count()];
        let s = zero_level(&tree, &phi);
        check_closed(&s);
        let v = tree.root_size().powi(3);
        assert!((s.enclosed_volume() - v).abs() < 1e-9 * v);
        assert!((Region3::new(&tree, &phi).volume() - v).abs() < 1e-9 * v);
    }

    /// Naive per-leaf marching tetrahedra on each leaf's own 8 corners (6 Kuhn tets, hanging
    /// nodes ignored) is NOT closed at level changes: the reason for the conforming split.
    #[test]
    fn naive_per_leaf_extraction_leaves_holes_here() {
        let tree = one_sided_tree(0.6, 0.1, 0.2);
        let phi = sphere_phi(&tree, DVec3::new(0.013, -0.021, 0.007), 0.6);
        let field = Field::new(&phi);
        let mut b = Builder::default();
        let kuhn = [
            [0, 1, 2, 6],
            [0, 2, 3, 6],
            [0, 3, 7, 6],
            [0, 7, 4, 6],
            [0, 4, 5, 6],
            [0, 5, 1, 6],
        ];
        for l in 0..tree.leaf_count() {
            let leaf = tree.leaf(l);
            let v = leaf.corners.map(|n| V {
                key: tree.node_key(n as usize),
                p: tree.nodes()[n as usize],
                f: field.phi[n as usize],
            });
            for k in kuhn {
                let mut t = k.map(|i| v[i]);
                if tet_volume(t[0].p, t[1].p, t[2].p, t[3].p) > 0.0
                    && (t[1].p - t[0].p).dot((t[2].p - t[0].p).cross(t[3].p - t[0].p)) < 0.0
                {
                    t.swap(2, 3);
                }
                b.march(&t);
            }
        }
        let mut count: Map<(u32, u32), u32> = Map::new();
        for t in &b.surface.triangles {
            for k in 0..3 {
                let (a, c) = (t[k], t[(k + 1) % 3]);
                *count.entry((a.min(c), a.max(c))).or_default() += 1;
            }
        }
        let open = count.values().filter(|&&n| n != 2).count();
        assert!(open > 0, "expected cracks at hanging nodes");
    }
}

//! Signed distance to closed triangle surfaces in 3D (thesis §2.2: the wall distance at the
//! octree nodes): the magnitude from the closest-primitive kernel (CGAL's AABB tree or the
//! native BVH), the sign from an exact inside test.
//!
//! The sign is not taken from the closest face's normal, which is wrong near edges and
//! corners (the closest point is on an edge or vertex shared by faces facing different
//! ways). [`InsideTest`] counts the crossings of a ray with the triangles instead, with
//! Shewchuk's exact `orient3d`: a crossing is decided exactly, and a ray that passes through
//! an edge or a vertex (an exact zero) is cast again along another fixed direction.

use glam::DVec3;
use rayon::prelude::*;

use super::Inside;
use crate::auxgrid::octree::Octree;
use crate::error::KernelError;
use crate::kernels::native::bvh::TriangleTree;
use crate::kernels::{Closest, ClosestPrimitiveBuilder, KernelResult};

/// Queries per closest-primitive call and per rayon task (fixed, so the split does not
/// depend on the thread count).
const BATCH: usize = 4096;

/// Ray directions, tried in order until one misses every edge and vertex. Not parallel to
/// an axis, a coordinate plane or a cube diagonal, so structured (axis-aligned) meshes
/// almost never make the first one degenerate.
const DIRECTIONS: [[f64; 3]; 8] = [
    [0.541_196_1, 0.306_349_7, 0.783_114_3],
    [-0.372_048_9, 0.812_907_3, 0.447_213_6],
    [0.693_172_5, -0.584_309_1, 0.422_071_9],
    [-0.259_101_7, -0.410_386_2, 0.874_328_5],
    [0.865_012_3, 0.137_228_9, -0.482_418_6],
    [-0.618_034_1, 0.522_911_4, -0.586_601_3],
    [0.117_846_2, -0.931_276_5, -0.344_901_8],
    [-0.794_654_5, -0.289_543_2, -0.533_471_9],
];

/// Even–odd point-in-solid test for closed triangle surfaces: a point is inside when a ray
/// from it crosses the surfaces an odd number of times, i.e. inside the union of the
/// surfaces' interiors when they do not overlap (a wall shell's body, or the outer shell's
/// domain). Orientation of the triangles does not matter. Exact for points off the surface
/// (exact predicates); a point exactly on a triangle is inside. `Send + Sync`: query from
/// any number of threads.
#[derive(Debug)]
pub struct InsideTest {
    tree: TriangleTree,
    lo: DVec3,
    hi: DVec3,
    /// Slab-test padding of the tree's boxes.
    pad: f64,
}

fn coord(p: DVec3) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

fn orient3d(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    robust::orient3d(coord(a), coord(b), coord(c), coord(d))
}

/// Exactly collinear (or coincident) vertices: a zero-area triangle, which no ray crosses
/// through its interior.
fn degenerate(t: &[DVec3; 3]) -> bool {
    let o2 = |a: DVec3, b: DVec3, c: DVec3, i: usize, j: usize| {
        robust::orient2d(
            robust::Coord { x: a[i], y: a[j] },
            robust::Coord { x: b[i], y: b[j] },
            robust::Coord { x: c[i], y: c[j] },
        )
    };
    let [a, b, c] = *t;
    o2(a, b, c, 0, 1) == 0.0 && o2(a, b, c, 1, 2) == 0.0 && o2(a, b, c, 2, 0) == 0.0
}

/// What one ray says.
enum Cast {
    Parity(bool),
    OnSurface,
    /// The ray meets an edge or a vertex, or lies in a triangle's plane: try another.
    Degenerate,
}

impl InsideTest {
    /// The test for the triangles `triangles` (indices into `points`). Errors name a
    /// triangle with an index out of range or a non-finite vertex. Zero-area triangles are
    /// left out: they bound nothing.
    pub fn new(points: &[DVec3], triangles: &[[u32; 3]]) -> Result<Self, String> {
        let mut tris = Vec::with_capacity(triangles.len());
        for (i, t) in triangles.iter().enumerate() {
            let mut v = [DVec3::ZERO; 3];
            for k in 0..3 {
                let p = points.get(t[k] as usize).ok_or_else(|| {
                    format!(
                        "inside test: triangle {i} references point {}, but there are {} points",
                        t[k],
                        points.len()
                    )
                })?;
                if !p.is_finite() {
                    return Err(format!(
                        "inside test: triangle {i} has a non-finite vertex {} = {p}",
                        t[k]
                    ));
                }
                v[k] = *p;
            }
            if !degenerate(&v) {
                tris.push(v);
            }
        }
        let tree = TriangleTree::new(&tris);
        let (lo, hi) = tree.bounds().unwrap_or((DVec3::ZERO, DVec3::ZERO));
        let diag = (hi - lo).length();
        let scale = lo.abs().max(hi.abs()).max_element().max(diag);
        Ok(InsideTest {
            tree,
            lo,
            hi,
            pad: 1e-9 * scale,
        })
    }

    /// True when `p` is inside (odd crossing count) or on the surface. Non-finite points
    /// are outside.
    pub fn contains(&self, p: DVec3) -> bool {
        if self.tree.len() == 0
            || !p.is_finite()
            || p.cmplt(self.lo).any()
            || p.cmpgt(self.hi).any()
        {
            return false;
        }
        self.contains_along(p, &DIRECTIONS)
    }

    /// [`InsideTest::contains`] with the ray directions `dirs` (tests force degeneracies
    /// with axis directions).
    fn contains_along(&self, p: DVec3, dirs: &[[f64; 3]]) -> bool {
        for &d in dirs {
            match self.cast(p, DVec3::from(d)) {
                Cast::Parity(odd) => return odd,
                Cast::OnSurface => return true,
                Cast::Degenerate => {}
            }
        }
        // Eight degenerate directions: p is on (or within round-off of every direction's
        // edge lines near) the surface; the winding number decides.
        self.winding_number(p).abs() > 0.5
    }

    /// [`InsideTest::contains`] for many points, split over the thread pool in fixed chunks.
    pub fn contains_many(&self, points: &[DVec3]) -> Vec<bool> {
        let mut out = vec![false; points.len()];
        points
            .par_chunks(BATCH)
            .zip(out.par_chunks_mut(BATCH))
            .for_each(|(p, o)| {
                for (p, o) in p.iter().zip(o) {
                    *o = self.contains(*p);
                }
            });
        out
    }

    fn cast(&self, p: DVec3, dir: DVec3) -> Cast {
        // The ray ends just past where it leaves the box (p is in it), far beyond round-off:
        // no triangle is out there, so its end is never on one.
        let mut exit = f64::INFINITY;
        for a in 0..3 {
            if dir[a] > 0.0 {
                exit = exit.min((self.hi[a] - p[a]) / dir[a]);
            } else if dir[a] < 0.0 {
                exit = exit.min((self.lo[a] - p[a]) / dir[a]);
            }
        }
        let q = p + dir * (exit.max(0.0) + 4.0 * self.pad / dir.length());
        let mut odd = false;
        let mut result = None;
        self.tree.stab(p, q, self.pad, |i| {
            let [a, b, c] = self.tree.triangle(i);
            let sp = orient3d(a, b, c, p);
            let sq = orient3d(a, b, c, q);
            if sp == 0.0 {
                if sq == 0.0 {
                    result = Some(Cast::Degenerate);
                    return false;
                }
                // p in the triangle's plane: on the surface when inside the closed triangle.
                let e = [
                    orient3d(p, q, a, b),
                    orient3d(p, q, b, c),
                    orient3d(p, q, c, a),
                ];
                if e.iter().all(|&x| x >= 0.0) || e.iter().all(|&x| x <= 0.0) {
                    result = Some(Cast::OnSurface);
                    return false;
                }
                return true;
            }
            if sq == 0.0 || (sp > 0.0) == (sq > 0.0) {
                return true;
            }
            let e = [
                orient3d(p, q, a, b),
                orient3d(p, q, b, c),
                orient3d(p, q, c, a),
            ];
            if e.iter().all(|&x| x > 0.0) || e.iter().all(|&x| x < 0.0) {
                odd = !odd;
            } else if e.iter().all(|&x| x >= 0.0) || e.iter().all(|&x| x <= 0.0) {
                // Through an edge or a vertex of this triangle.
                result = Some(Cast::Degenerate);
                return false;
            }
            true
        });
        result.unwrap_or(Cast::Parity(odd))
    }

    /// Generalized winding number (sum of solid angles / 4π, Van Oosterom–Strackee) over
    /// every triangle: the fallback for a point on which every ray is degenerate.
    fn winding_number(&self, p: DVec3) -> f64 {
        let mut w = 0.0;
        for i in 0..self.tree.len() as u32 {
            w += solid_angle(self.tree.triangle(i), p);
        }
        w / (4.0 * std::f64::consts::PI)
    }
}

/// Signed solid angle of triangle `t` seen from `p` (positive when `t` turns
/// counter-clockwise seen from `p`).
pub fn solid_angle(t: [DVec3; 3], p: DVec3) -> f64 {
    let (a, b, c) = (t[0] - p, t[1] - p, t[2] - p);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * num.atan2(den)
}

/// Signed distance from `queries` to the closed triangle surfaces (`points`, `triangles`):
/// |d| from the closest-primitive kernel `cp` (CGAL AABB tree or native BVH), the sign from
/// [`InsideTest`]. [`Inside::Negative`]: negative inside (walls: inside is the body);
/// [`Inside::Positive`]: positive inside (the outer shell: inside is the domain). A query on
/// the surface gets 0. Without triangles every distance is `+∞` (no walls). Batched in
/// fixed chunks over the thread pool: the result does not depend on the thread count.
pub fn signed_distance_3d(
    points: &[DVec3],
    triangles: &[[u32; 3]],
    queries: &[DVec3],
    inside: Inside,
    cp: &dyn ClosestPrimitiveBuilder,
) -> KernelResult<Vec<f64>> {
    if triangles.is_empty() {
        return Ok(vec![f64::INFINITY; queries.len()]);
    }
    let mut d = unsigned_distances(points, triangles, queries, cp)?;
    let test = InsideTest::new(points, triangles).map_err(KernelError::InvalidInput)?;
    queries
        .par_chunks(BATCH)
        .zip(d.par_chunks_mut(BATCH))
        .for_each(|(q, d)| {
            for (&p, d) in q.iter().zip(d) {
                if *d != 0.0 && test.contains(p) == (inside == Inside::Negative) {
                    *d = -*d;
                }
            }
        });
    Ok(d)
}

/// The distances from `queries` to the triangles by the closest-primitive kernel, in fixed
/// batches over the thread pool.
fn unsigned_distances(
    points: &[DVec3],
    triangles: &[[u32; 3]],
    queries: &[DVec3],
    cp: &dyn ClosestPrimitiveBuilder,
) -> KernelResult<Vec<f64>> {
    let index = cp.triangles_3d(points, triangles)?;
    let chunks: Vec<Vec<f64>> = queries
        .par_chunks(BATCH)
        .map(|q| -> KernelResult<Vec<f64>> {
            let mut out = vec![
                Closest {
                    point: DVec3::ZERO,
                    primitive: 0,
                    distance: 0.0,
                };
                q.len()
            ];
            index.closest(q, &mut out)?;
            Ok(out.iter().map(|c| c.distance).collect())
        })
        .collect::<KernelResult<_>>()?;
    Ok(chunks.concat())
}

/// [`signed_distance_3d`] at the nodes of `tree`, with the same result, and fewer inside
/// tests: a surface point x on the segment between nodes p and q would make
/// d(p) + d(q) ≤ |p − x| + |x − q| = |p − q|, so two corners of a leaf whose distances add
/// up to more than their separation have no surface between them and lie on one side.
/// Classes of such pairs get one ray each; every node is some leaf's corner.
pub fn signed_distance_on_octree(
    points: &[DVec3],
    triangles: &[[u32; 3]],
    tree: &Octree,
    inside: Inside,
    cp: &dyn ClosestPrimitiveBuilder,
) -> KernelResult<Vec<f64>> {
    let queries = tree.nodes();
    if triangles.is_empty() {
        return Ok(vec![f64::INFINITY; queries.len()]);
    }
    let mut d = unsigned_distances(points, triangles, queries, cp)?;
    let test = InsideTest::new(points, triangles).map_err(KernelError::InvalidInput)?;
    // Nodes on one side for sure, joined: two corners of a leaf whose distances add up to
    // more than the length between them (by a margin far beyond the closest-point
    // round-off). One ray per class, from its smallest node.
    let mut parent: Vec<u32> = (0..d.len() as u32).collect();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    // Linking the larger root under the smaller keeps every class's root its smallest
    // node, whatever order the pairs are joined in.
    fn join(parent: &mut [u32], a: u32, b: u32) {
        let (ra, rb) = (root(parent, a), root(parent, b));
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
    let reach =
        |p: u32, q: u32| (queries[p as usize] - queries[q as usize]).length() * (1.0 + 1e-9);
    for l in 0..tree.leaf_count() {
        let c = tree.leaf_corners(l);
        // Most leaves are far from the surface: when twice the smallest corner distance
        // beats the longest pair (a body diagonal; edges and face diagonals are shorter by
        // far more than round-off), every one of the 28 pairs passes, so the corners are
        // one class, joined with 7 links instead of 28 tests.
        let min = c
            .iter()
            .map(|&n| d[n as usize])
            .fold(f64::INFINITY, f64::min);
        let diagonal = [(0, 6), (1, 7), (2, 4), (3, 5)]
            .iter()
            .map(|&(a, b)| reach(c[a], c[b]))
            .fold(0.0, f64::max);
        if min + min > diagonal {
            for &n in &c[1..] {
                join(&mut parent, c[0], n);
            }
            continue;
        }
        for a in 0..8 {
            for b in a + 1..8 {
                let (p, q) = (c[a] as usize, c[b] as usize);
                if d[p] + d[q] > reach(c[a], c[b]) {
                    join(&mut parent, c[a], c[b]);
                }
            }
        }
    }
    let roots: Vec<u32> = (0..d.len() as u32).map(|n| root(&mut parent, n)).collect();
    // A node on the surface (distance 0) stays 0 whatever its side, and is in no class.
    let cast: Vec<u32> = (0..d.len() as u32)
        .filter(|&n| roots[n as usize] == n && d[n as usize] != 0.0)
        .collect();
    let pts: Vec<DVec3> = cast.iter().map(|&n| queries[n as usize]).collect();
    let mut inner = vec![false; d.len()];
    for (&n, got) in cast.iter().zip(test.contains_many(&pts)) {
        inner[n as usize] = got;
    }
    for n in 0..d.len() {
        inner[n] = inner[roots[n] as usize];
    }
    for (v, &i) in d.iter_mut().zip(&inner) {
        if *v != 0.0 && i == (inside == Inside::Negative) {
            *v = -*v;
        }
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unit cube's surface, each face two triangles, outward.
    fn cube() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let p: Vec<DVec3> = (0..8)
            .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, (i >> 2) as f64))
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut t = Vec::new();
        for q in quads {
            t.push([q[0], q[1], q[2]]);
            t.push([q[0], q[2], q[3]]);
        }
        (p, t)
    }

    #[test]
    fn cube_inside_at_faces_edges_and_corners() {
        let (p, t) = cube();
        let test = InsideTest::new(&p, &t).unwrap();
        let e = 1e-12;
        for (q, want) in [
            (DVec3::splat(0.5), true),
            (DVec3::new(e, e, e), true),
            (DVec3::new(-e, e, e), false),
            (DVec3::new(1.0 - e, 1.0 - e, 0.5), true),
            (DVec3::new(1.0 + e, 1.0 - e, 0.5), false),
            (DVec3::new(0.5, 0.5, 1.0 + e), false),
            (DVec3::new(0.5, 0.5, 1.0 - e), true),
            // On the surface: inside (closed).
            (DVec3::new(0.5, 0.5, 1.0), true),
            (DVec3::new(1.0, 1.0, 1.0), true),
            (DVec3::new(2.0, 0.5, 0.5), false),
        ] {
            assert_eq!(test.contains(q), want, "{q}");
        }
        // The fallback agrees away from the surface.
        assert!((test.winding_number(DVec3::splat(0.5)).abs() - 1.0).abs() < 1e-12);
        assert!(test.winding_number(DVec3::splat(1.5)).abs() < 1e-12);
    }

    #[test]
    fn rays_through_edges_and_vertices_are_cast_again() {
        let (p, t) = cube();
        let test = InsideTest::new(&p, &t).unwrap();
        // Along +x from the centre: through the diagonal of the face x = 1.
        assert!(matches!(
            test.cast(DVec3::splat(0.5), DVec3::X),
            Cast::Degenerate
        ));
        // Along the cube's diagonal from below the corner 0: through two vertices.
        assert!(matches!(
            test.cast(DVec3::splat(-0.5), DVec3::ONE),
            Cast::Degenerate
        ));
        assert!(matches!(
            test.cast(DVec3::splat(0.5), DVec3::from(DIRECTIONS[0])),
            Cast::Parity(true)
        ));
        // A grid of points on the faces' edge and diagonal lines, x first: every one
        // degenerate along x, decided by the next direction.
        let dirs = [[1.0, 0.0, 0.0], DIRECTIONS[0]];
        for i in -2..=8 {
            for j in -2..=8 {
                for k in -2..=8 {
                    let q = DVec3::new(i as f64, j as f64, k as f64) / 6.0;
                    let on = q.min_element() >= 0.0 && q.max_element() <= 1.0;
                    // On the surface: inside (closed); off it: exact.
                    assert_eq!(test.contains_along(q, &dirs), on, "{q}");
                }
            }
        }
    }

    #[test]
    fn bad_index_is_named() {
        let e = InsideTest::new(&[DVec3::ZERO], &[[0, 0, 3]]).unwrap_err();
        assert!(e.contains("triangle 0 references point 3"), "{e}");
    }
}

//! Wall piercing in 3D (thesis §2.2.1.2, fig. 2.22): rays parallel to x, y and z on a
//! lattice of spacing h cut the wall triangles. As in 2D, the pierce points are evenly spaced
//! whatever the wall's triangles, so they guarantee a minimum octree cell size along the
//! whole wall, and each carries the hit facet and its normal for the medial-surface filter.
//!
//! A ray parallel to axis `a` is a point q of the plane orthogonal to `a`; it hits a triangle
//! when q lies in the triangle's projection. That 2D test is exact (Shewchuk's `orient2d`)
//! with a symbolic perturbation for ties: q is taken as q + (ε, ε²) in the plane's (u, v)
//! coordinates, so a ray through an edge or a vertex falls on exactly one side of every
//! edge, the same for both triangles sharing it. On a closed surface every ray therefore has
//! an even number of hits, and a ray through an edge is counted once, not twice or never; a
//! ray in a triangle's plane never hits it (its projection has no interior).

use glam::DVec3;
use rayon::prelude::*;

/// One intersection of a lattice ray with a triangle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PiercePoint3 {
    pub point: DVec3,
    /// Index of the triangle in the list given to [`pierce3`].
    pub facet: u32,
    /// Unit normal of that triangle as given ((b − a) × (c − a), normalized): outward from
    /// the fluid side when the caller oriented the triangles so.
    pub normal: DVec3,
}

/// The ray lattice: rays parallel to each axis through the points `origin + h·(i, j, k)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice3 {
    pub origin: DVec3,
    pub h: f64,
}

/// Most rays a lattice may have (all three directions together).
pub const MAX_RAYS: f64 = 1e8;

/// Triangles per rayon task (fixed: the split does not depend on the thread count).
const CHUNK: usize = 1024;

/// The pierce points of the lattice of spacing `h` anchored at the triangles' bounding-box
/// minimum (so rays run along the box's faces, edges and through its corners), covering the
/// box. See [`pierce3_lattice`].
pub fn pierce3(
    points: &[DVec3],
    triangles: &[[u32; 3]],
    h: f64,
) -> Result<Vec<PiercePoint3>, String> {
    let (lo, _) = bounds(points, triangles)?;
    pierce3_lattice(points, triangles, &Lattice3 { origin: lo, h })
}

/// Every intersection of the rays of `lattice` that cross the triangles' bounding box with
/// every triangle, sorted by ray (x-rays first, then y, then z; within a direction by the
/// lattice index of its first then second transverse coordinate) and then along the ray
/// (ties by facet). A ray through an edge or vertex counts once (see the module doc).
/// Cost O(triangles + hits) for h about the triangles' size: each triangle tests only the
/// rays through its own bounding box. Refused: h not finite and positive, a lattice of more
/// than [`MAX_RAYS`] rays, bad indices or coordinates.
pub fn pierce3_lattice(
    points: &[DVec3],
    triangles: &[[u32; 3]],
    lattice: &Lattice3,
) -> Result<Vec<PiercePoint3>, String> {
    Ok(pierce3_with_rays(points, triangles, lattice)?
        .into_iter()
        .map(|(_, p)| p)
        .collect())
}

/// A ray of a [`Lattice3`]: parallel to `axis` (0 = x, 1 = y, 2 = z), through
/// `origin + h·(j e_u + k e_v)` with (u, v) = (axis + 1, axis + 2) mod 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Ray3 {
    pub axis: u8,
    pub j: i64,
    pub k: i64,
}

/// [`pierce3_lattice`] with the ray of each pierce point (same order).
pub fn pierce3_with_rays(
    points: &[DVec3],
    triangles: &[[u32; 3]],
    lattice: &Lattice3,
) -> Result<Vec<(Ray3, PiercePoint3)>, String> {
    let h = lattice.h;
    if !(h.is_finite() && h > 0.0) {
        return Err(format!(
            "pierce3: the ray spacing h = {h} must be finite and positive"
        ));
    }
    if !lattice.origin.is_finite() {
        return Err(format!(
            "pierce3: the lattice origin {} is not finite",
            lattice.origin
        ));
    }
    if triangles.is_empty() {
        return Ok(Vec::new());
    }
    let (lo, hi) = bounds(points, triangles)?;
    let o = lattice.origin;
    // Lattice index range per axis covering [lo, hi].
    let first = ((lo - o) / h).ceil();
    let last = ((hi - o) / h).floor();
    let count = (last - first + DVec3::ONE).max(DVec3::ZERO);
    let rays = count.y * count.z + count.x * count.z + count.x * count.y;
    if rays.is_nan() || rays > MAX_RAYS {
        return Err(format!(
            "pierce3: spacing h = {h} gives about {rays:.3e} rays over the walls' box {lo} – \
             {hi} (limit {MAX_RAYS:e}); use a larger spacing (at least {:.3e})",
            h * (rays / MAX_RAYS).sqrt()
        ));
    }
    let (first, last) = (first.as_i64vec3(), last.as_i64vec3());
    let chunks: Vec<Vec<Hit>> = triangles
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut out = Vec::new();
            for (k, t) in chunk.iter().enumerate() {
                let facet = (c * CHUNK + k) as u32;
                let v = t.map(|i| points[i as usize]);
                for axis in 0..3 {
                    pierce_triangle(v, facet, axis, o, h, first, last, &mut out);
                }
            }
            out
        })
        .collect();
    let mut hits = chunks.concat();
    hits.par_sort_unstable_by(|a, b| {
        (a.axis, a.j, a.k)
            .cmp(&(b.axis, b.j, b.k))
            .then(a.t.total_cmp(&b.t))
            .then(a.facet.cmp(&b.facet))
    });
    Ok(hits
        .into_iter()
        .map(|x| {
            let t = triangles[x.facet as usize].map(|i| points[i as usize]);
            let n = (t[1] - t[0]).cross(t[2] - t[0]);
            let (u, v) = transverse(x.axis as usize);
            let mut p = DVec3::ZERO;
            p[x.axis as usize] = x.t;
            p[u] = o[u] + x.j as f64 * h;
            p[v] = o[v] + x.k as f64 * h;
            (
                Ray3 {
                    axis: x.axis,
                    j: x.j,
                    k: x.k,
                },
                PiercePoint3 {
                    point: p,
                    facet: x.facet,
                    normal: n.normalize_or_zero(),
                },
            )
        })
        .collect())
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    axis: u8,
    j: i64,
    k: i64,
    t: f64,
    facet: u32,
}

/// The plane coordinates (u, v) orthogonal to `axis`, cyclic.
fn transverse(axis: usize) -> (usize, usize) {
    ((axis + 1) % 3, (axis + 2) % 3)
}

fn bounds(points: &[DVec3], triangles: &[[u32; 3]]) -> Result<(DVec3, DVec3), String> {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for (i, t) in triangles.iter().enumerate() {
        for &v in t {
            let p = points.get(v as usize).ok_or_else(|| {
                format!(
                    "pierce3: triangle {i} references point {v}, but there are {} points",
                    points.len()
                )
            })?;
            if !p.is_finite() {
                return Err(format!(
                    "pierce3: triangle {i} has a non-finite vertex {v} = {p}"
                ));
            }
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    if triangles.is_empty() {
        return Err("pierce3: no triangles".into());
    }
    Ok((lo, hi))
}

/// Side of q (perturbed by (ε, ε²)) of the directed edge a→b in the plane: +1 left, −1
/// right, 0 only for a degenerate edge (a = b). Antisymmetric in a, b.
fn side(a: [f64; 2], b: [f64; 2], q: [f64; 2]) -> i8 {
    let c = |p: [f64; 2]| robust::Coord { x: p[0], y: p[1] };
    let d = robust::orient2d(c(a), c(b), c(q));
    if d != 0.0 {
        return if d > 0.0 { 1 } else { -1 };
    }
    // orient2d(a, b, q) = d + ε (a.y − b.y) + ε² (b.x − a.x) for q + (ε, ε²).
    if a[1] != b[1] {
        return if a[1] > b[1] { 1 } else { -1 };
    }
    if a[0] != b[0] {
        return if b[0] > a[0] { 1 } else { -1 };
    }
    0
}

/// The hits of the rays parallel to `axis` in the bounding box of triangle `v`.
fn pierce_triangle(
    v: [DVec3; 3],
    facet: u32,
    axis: usize,
    o: DVec3,
    h: f64,
    first: glam::I64Vec3,
    last: glam::I64Vec3,
    out: &mut Vec<Hit>,
) {
    let (u, w) = transverse(axis);
    let p2 = v.map(|p| [p[u], p[w]]);
    let (umin, umax) = (
        v[0][u].min(v[1][u]).min(v[2][u]),
        v[0][u].max(v[1][u]).max(v[2][u]),
    );
    let (wmin, wmax) = (
        v[0][w].min(v[1][w]).min(v[2][w]),
        v[0][w].max(v[1][w]).max(v[2][w]),
    );
    // One index of margin on each side: the exact test decides, the range only has to hold
    // every candidate despite the rounding of the divisions.
    let j0 = (((umin - o[u]) / h).floor() as i64 - 1).max(first[u]);
    let j1 = (((umax - o[u]) / h).ceil() as i64 + 1).min(last[u]);
    let k0 = (((wmin - o[w]) / h).floor() as i64 - 1).max(first[w]);
    let k1 = (((wmax - o[w]) / h).ceil() as i64 + 1).min(last[w]);
    for j in j0..=j1 {
        let qu = o[u] + j as f64 * h;
        if qu < umin - h || qu > umax + h {
            continue;
        }
        for k in k0..=k1 {
            let q = [qu, o[w] + k as f64 * h];
            let s0 = side(p2[0], p2[1], q);
            if s0 == 0 || side(p2[1], p2[2], q) != s0 || side(p2[2], p2[0], q) != s0 {
                continue;
            }
            // Barycentric weights (same sign, some possibly zero for a ray on an edge).
            let c = |p: [f64; 2]| robust::Coord { x: p[0], y: p[1] };
            let wq = c(q);
            let wa = robust::orient2d(c(p2[1]), c(p2[2]), wq);
            let wb = robust::orient2d(c(p2[2]), c(p2[0]), wq);
            let wc = robust::orient2d(c(p2[0]), c(p2[1]), wq);
            let sum = wa + wb + wc;
            let (lo, hi) = (
                v[0][axis].min(v[1][axis]).min(v[2][axis]),
                v[0][axis].max(v[1][axis]).max(v[2][axis]),
            );
            let t = if sum != 0.0 {
                ((wa * v[0][axis] + wb * v[1][axis] + wc * v[2][axis]) / sum).clamp(lo, hi)
            } else {
                v[0][axis]
            };
            out.push(Hit {
                axis: axis as u8,
                j,
                k,
                t,
                facet,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_ties_are_antisymmetric_and_never_zero() {
        let a = [0.0, 0.0];
        let b = [1.0, 1.0];
        for q in [[0.5, 0.5], [0.0, 0.0], [2.0, 2.0], [0.5, 0.0]] {
            assert_eq!(side(a, b, q), -side(b, a, q));
            assert_ne!(side(a, b, q), 0);
        }
        // Horizontal and vertical edges through q.
        assert_eq!(side([0.0, 0.0], [1.0, 0.0], [0.5, 0.0]), 1);
        assert_eq!(side([0.0, 0.0], [0.0, 1.0], [0.0, 0.5]), -1);
    }

    #[test]
    fn bad_spacing_and_huge_lattices_are_refused() {
        let p = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let t = [[0, 1, 2]];
        for h in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(pierce3(&p, &t, h)
                .unwrap_err()
                .contains("finite and positive"));
        }
        let e = pierce3(&p, &t, 1e-5).unwrap_err();
        assert!(e.contains("larger spacing"), "{e}");
        assert!(pierce3(&p, &[[0, 1, 7]], 0.1)
            .unwrap_err()
            .contains("point 7"));
    }

    #[test]
    fn one_triangle_hit_once_per_covered_ray() {
        // The triangle x + y + z = 1 in the positive octant. The z-rays at (i, j)·0.25 with
        // i + j <= 4 meet its closed projection; the perturbation q + (ε, ε²) keeps those on
        // the axes (i = 0 or j = 0) and drops those on the hypotenuse (i + j = 4): 10 rays,
        // and as many along x and y by symmetry.
        let p = [DVec3::X, DVec3::Y, DVec3::Z];
        let hits = pierce3(&p, &[[0, 1, 2]], 0.25).unwrap();
        assert_eq!(hits.len(), 30);
        for x in &hits {
            assert!(
                (x.point.x + x.point.y + x.point.z - 1.0).abs() < 1e-15,
                "{x:?}"
            );
            assert!((x.normal - DVec3::ONE / 3f64.sqrt()).length() < 1e-15);
            assert_eq!(x.facet, 0);
        }
        // Every hit on a lattice point of two coordinates, inside the closed triangle.
        for x in &hits {
            let c = x.point * 4.0;
            let on = [c.x, c.y, c.z].iter().filter(|v| v.fract() == 0.0).count();
            assert!(on >= 2 && x.point.min_element() >= 0.0, "{x:?}");
        }
    }
}

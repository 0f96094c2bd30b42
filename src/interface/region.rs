//! The hole-cutting region D: where the overset component wins. Background cells with a vertex
//! in D are blanked; overset cells with a vertex outside D are blanked.

use glam::DVec2;

/// A planar region given as a triangle soup (the auxiliary cells inside the interface, those
/// cut by it triangulated), with a uniform-grid index for point-in-region queries.
#[derive(Debug, Clone, PartialEq)]
pub struct HoleRegion {
    triangles: Vec<[DVec2; 3]>,
    lo: DVec2,
    cell: f64,
    nx: usize,
    ny: usize,
    /// CSR: `bucket_start[k]..bucket_start[k + 1]` indexes `bucket_items`.
    bucket_start: Vec<u32>,
    bucket_items: Vec<u32>,
}

impl HoleRegion {
    /// Builds the region from triangles in any orientation (degenerate ones are dropped).
    pub fn from_triangles(triangles: Vec<[DVec2; 3]>) -> Self {
        let triangles: Vec<[DVec2; 3]> = triangles
            .into_iter()
            .filter(|t| {
                let a = (t[1] - t[0]).perp_dot(t[2] - t[0]);
                a.is_finite() && a != 0.0
            })
            .map(|t| {
                if (t[1] - t[0]).perp_dot(t[2] - t[0]) < 0.0 {
                    [t[0], t[2], t[1]]
                } else {
                    t
                }
            })
            .collect();
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        for t in &triangles {
            for p in t {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        if triangles.is_empty() {
            lo = DVec2::ZERO;
            hi = DVec2::ZERO;
        }
        // About two triangles per bucket on average.
        let ext = (hi - lo).max(DVec2::splat(f64::MIN_POSITIVE));
        let n = (triangles.len() as f64 / 2.0).max(1.0);
        let cell = (ext.x * ext.y / n).sqrt().max(ext.x.max(ext.y) / 4096.0);
        let nx = ((ext.x / cell).ceil() as usize).clamp(1, 4096);
        let ny = ((ext.y / cell).ceil() as usize).clamp(1, 4096);
        let mut counts = vec![0u32; nx * ny + 1];
        let range = |t: &[DVec2; 3]| {
            let a = t[0].min(t[1]).min(t[2]);
            let b = t[0].max(t[1]).max(t[2]);
            let ix = |x: f64| (((x - lo.x) / cell) as usize).min(nx - 1);
            let iy = |y: f64| (((y - lo.y) / cell) as usize).min(ny - 1);
            (ix(a.x), ix(b.x), iy(a.y), iy(b.y))
        };
        for t in &triangles {
            let (x0, x1, y0, y1) = range(t);
            for j in y0..=y1 {
                for i in x0..=x1 {
                    counts[j * nx + i + 1] += 1;
                }
            }
        }
        for k in 1..counts.len() {
            counts[k] += counts[k - 1];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; *counts.last().unwrap() as usize];
        for (ti, t) in triangles.iter().enumerate() {
            let (x0, x1, y0, y1) = range(t);
            for j in y0..=y1 {
                for i in x0..=x1 {
                    let k = j * nx + i;
                    items[fill[k] as usize] = ti as u32;
                    fill[k] += 1;
                }
            }
        }
        HoleRegion {
            triangles,
            lo,
            cell,
            nx,
            ny,
            bucket_start: counts,
            bucket_items: items,
        }
    }

    /// True when `p` lies in the closed region (boundary included).
    pub fn contains(&self, p: DVec2) -> bool {
        if self.triangles.is_empty() || !p.is_finite() {
            return false;
        }
        let q = (p - self.lo) / self.cell;
        if q.x < 0.0 || q.y < 0.0 || q.x > self.nx as f64 || q.y > self.ny as f64 {
            return false;
        }
        let k = (q.y as usize).min(self.ny - 1) * self.nx + (q.x as usize).min(self.nx - 1);
        let items =
            &self.bucket_items[self.bucket_start[k] as usize..self.bucket_start[k + 1] as usize];
        items.iter().any(|&t| {
            let [a, b, c] = self.triangles[t as usize];
            (b - a).perp_dot(p - a) >= 0.0
                && (c - b).perp_dot(p - b) >= 0.0
                && (a - c).perp_dot(p - c) >= 0.0
        })
    }

    /// The triangles, counter-clockwise.
    pub fn triangles(&self) -> &[[DVec2; 3]] {
        &self.triangles
    }

    /// Area of the region (triangles are assumed not to overlap).
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| 0.5 * (t[1] - t[0]).perp_dot(t[2] - t[0]))
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contains_agrees_with_brute_force_on_a_triangulated_annulus() {
        // An annulus of 64 sectors, each split into two triangles.
        let n = 64;
        let mut tris = Vec::new();
        let pt = |r: f64, k: usize| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            DVec2::new(r * a.cos(), r * a.sin())
        };
        for k in 0..n {
            let (a, b, c, d) = (pt(1.0, k), pt(1.0, k + 1), pt(2.0, k + 1), pt(2.0, k));
            tris.push([a, b, c]);
            tris.push([a, d, c]); // clockwise on purpose: the constructor orients it
        }
        let r = HoleRegion::from_triangles(tris.clone());
        let outer = 0.5 * n as f64 * 4.0 * (std::f64::consts::TAU / n as f64).sin();
        let inner = 0.5 * n as f64 * (std::f64::consts::TAU / n as f64).sin();
        assert!((r.area() - (outer - inner)).abs() < 1e-12);
        let mut s = 12345u64;
        for _ in 0..5000 {
            // xorshift: deterministic points in [-2.5, 2.5]^2
            let mut next = || {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64 * 5.0 - 2.5
            };
            let p = DVec2::new(next(), next());
            let brute = r.triangles().iter().any(|&[a, b, c]| {
                (b - a).perp_dot(p - a) >= 0.0
                    && (c - b).perp_dot(p - b) >= 0.0
                    && (a - c).perp_dot(p - c) >= 0.0
            });
            assert_eq!(r.contains(p), brute, "{p}");
        }
        assert!(!r.contains(DVec2::ZERO));
        assert!(r.contains(DVec2::new(1.5, 0.0)));
        assert!(!HoleRegion::from_triangles(vec![]).contains(DVec2::ZERO));
    }
}

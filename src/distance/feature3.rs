//! Feature-driven 3D patches (thesis §3.2 in 3D): a wall-less 3D patch whose octree and
//! distance come from a flow feature instead of walls. A 3D feature is made of polylines
//! (text files of `x y z` points, the format of [`super::feature`]: a vortex core, a wake
//! centreline) and surfaces (STL files, [`crate::io::stl`]: a shock or wake sheet), in any
//! mix: `d_ov` is the unsigned distance to the nearest of them.

use std::path::Path;

use glam::DVec3;
use rayon::prelude::*;

use super::feature::check_feature_input;
use crate::distance::Inside;
use crate::kernels::Backend;
use crate::{Error, Result};

/// A 3D feature: polylines and surface triangles, both in the patch's own frame (they move
/// with it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Feature3 {
    pub lines: Vec<Vec<DVec3>>,
    /// A triangle soup: no connectivity is needed for a distance.
    pub triangles: Vec<[DVec3; 3]>,
}

/// Whether a feature file is a surface (by extension; every other file is polyline text).
pub fn is_surface_file(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("stl"))
}

impl Feature3 {
    /// Reads a 3D feature file: an `.stl` surface, else `x y z` polyline text. A 2D (`x y`)
    /// file is refused naming the file.
    pub fn read(path: &Path) -> Result<Feature3> {
        if is_surface_file(path) {
            return Ok(Feature3 {
                lines: Vec::new(),
                triangles: crate::io::stl::read_stl(path)?,
            });
        }
        match super::feature::read_feature_any(path)? {
            super::feature::FeatureFile::Space(f) => Ok(f),
            super::feature::FeatureFile::Plane(_) => Err(Error::parse(
                path,
                None,
                "2D points 'x y', but a 3D feature needs 'x y z' points (or an .stl surface)",
            )),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.lines.is_empty() && self.triangles.is_empty()
    }

    /// Adds another file's polylines and triangles.
    pub fn extend(&mut self, other: Feature3) {
        self.lines.extend(other.lines);
        self.triangles.extend(other.triangles);
    }

    /// Points at most `h` apart on every segment and over every triangle (the octree's
    /// refinement targets along the feature), with the segments and the flattened triangle
    /// soup for the distance.
    fn samples(&self, h: f64) -> Vec<DVec3> {
        let mut out = Vec::new();
        for l in &self.lines {
            for w in l.windows(2) {
                let n = ((w[1] - w[0]).length() / h).ceil().max(1.0) as usize;
                out.extend((0..=n).map(|k| w[0].lerp(w[1], k as f64 / n as f64)));
            }
        }
        for &[a, b, c] in &self.triangles {
            let longest = (b - a).length().max((c - b).length()).max((a - c).length());
            let n = (longest / h).ceil().max(1.0) as usize;
            // The barycentric lattice of step 1/n: neighbours are at most `longest / n` apart.
            for i in 0..=n {
                for j in 0..=n - i {
                    let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                    out.push(a + (b - a) * u + (c - a) * v);
                }
            }
        }
        out
    }
}

impl crate::component3::Component3 {
    /// The 3D sibling of [`crate::component::Component::use_feature_distance`]: this
    /// wall-less component's octree is rebuilt with points of the feature (sampled at the
    /// outer shell's cell size along each segment and over each triangle) as refinement
    /// targets at that size, and its distance at every octree node becomes the unsigned
    /// distance to the feature: exact to segments (point to segment, over all: feature lines
    /// are short) and to triangles by the closest-primitive kernel (CGAL's AABB tree or the
    /// native BVH). Errors as in 2D: walls, a polyline of fewer than two points, a non-finite
    /// point, an empty feature, no feature point inside the component's outer shell.
    pub fn use_feature(
        &mut self,
        feature: &Feature3,
        opts: &crate::auxgrid::GridOptions,
        backend: Backend,
    ) -> Result<()> {
        let bad = |msg: String| Error::Component {
            component: self.name.clone(),
            msg,
        };
        check_feature_input(
            self.walls.len(),
            "wall shell(s)",
            feature
                .lines
                .iter()
                .map(|l| (l.len(), l.iter().all(|p| p.is_finite())))
                .chain(
                    feature
                        .triangles
                        .iter()
                        .map(|t| (3, t.iter().all(|p| p.is_finite()))),
                ),
        )
        .map_err(bad)?;
        if feature.is_empty() {
            return Err(bad("the feature has no polyline and no triangle".into()));
        }
        let points = &self.mesh.points;
        // A wall-less component's spacing is its outer shell's cell size (prepare's rule).
        let h = self.spacing;
        let (lo, hi, mut targets) =
            crate::component3::outer_box_and_targets(points, &self.outer, h);
        let shell_targets = targets.len();
        // Targets outside the octree's box refine nothing; leave them out.
        targets.extend(
            feature
                .samples(h)
                .into_iter()
                .filter(|p| p.cmpge(lo).all() && p.cmple(hi).all())
                .map(|p| (p, h)),
        );
        // Samples along the feature, not only its vertices: a sheet may cross the patch.
        if !targets[shell_targets..]
            .iter()
            .any(|&(p, _)| self.in_outer(p))
        {
            return Err(bad(
                "no point of the feature lies inside the component's domain".into(),
            ));
        }
        let tree = crate::auxgrid::octree::Octree::build(lo, hi, &targets, opts.max_leaves)
            .map_err(|e| bad(format!("auxiliary octree along the feature: {e}")))?;
        let cp = backend.closest_primitive()?;
        let outer_distance = crate::distance::signed3::signed_distance_on_octree(
            points,
            &self.outer.triangles,
            &tree,
            Inside::Positive,
            &*cp,
        )
        .map_err(|e| Error::from(e).in_stage(&self.name, "outer-shell distance"))?;
        let segs: Vec<[DVec3; 2]> = feature
            .lines
            .iter()
            .flat_map(|l| l.windows(2).map(|w| [w[0], w[1]]))
            .collect();
        let mut distance: Vec<f64> = tree
            .nodes()
            .par_iter()
            .map(|&p| {
                segs.iter()
                    .map(|s| {
                        (crate::geometry::space::closest_on_segment(p, s[0], s[1]) - p).length()
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        if !feature.triangles.is_empty() {
            let soup: Vec<DVec3> = feature.triangles.iter().flatten().copied().collect();
            let tris: Vec<[u32; 3]> = (0..feature.triangles.len() as u32)
                .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
                .collect();
            let index = cp
                .triangles_3d(&soup, &tris)
                .map_err(|e| Error::from(e).in_stage(&self.name, "feature surface index"))?;
            let mut closest = vec![
                crate::kernels::Closest {
                    point: DVec3::ZERO,
                    primitive: 0,
                    distance: 0.0,
                };
                tree.nodes().len()
            ];
            // Fixed batches, so the split does not depend on the thread count.
            tree.nodes()
                .par_chunks(4096)
                .zip(closest.par_chunks_mut(4096))
                .try_for_each(|(q, out)| index.closest(q, out))
                .map_err(|e| Error::from(e).in_stage(&self.name, "feature surface distance"))?;
            for (d, c) in distance.iter_mut().zip(&closest) {
                *d = d.min(c.distance);
            }
        }
        self.tree = tree;
        self.outer_distance = outer_distance;
        self.distance = distance;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_cover_a_triangle_at_the_spacing() {
        let f = Feature3 {
            lines: vec![],
            triangles: vec![[DVec3::ZERO, DVec3::X, DVec3::Y]],
        };
        let s = f.samples(0.25);
        // n = ceil(sqrt 2 / 0.25) = 6: (n + 1)(n + 2) / 2 lattice points.
        assert_eq!(s.len(), 28);
        // Every point of the triangle is within the lattice step of a sample.
        for (u, v) in [(0.1, 0.1), (0.33, 0.6), (0.9, 0.05)] {
            let p = DVec3::new(u, v, 0.0);
            let near = s.iter().map(|q| (*q - p).length()).fold(f64::MAX, f64::min);
            assert!(near <= 0.25, "{p}: {near}");
        }
    }
}

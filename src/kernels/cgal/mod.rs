//! CGAL 5.5 backend: constrained Delaunay and Delaunay/Voronoi in 2D, Delaunay/Voronoi in
//! 3D, AABB closest-primitive search. Each area has one private `cxx` bridge (flat slices
//! across, no CGAL type in Rust) and one C++ shim in `cpp/`. Indices and coordinates are validated here, before the call;
//! what CGAL itself throws comes back as [`KernelError::Cgal`].

mod aabb;
mod cdt2;
mod delaunay2;
mod delaunay3;

use glam::{DVec2, DVec3};

pub use cdt2::MAX_MIN_ANGLE_DEG;

use super::ffi_support::{decode_exception, Library};
use super::{
    Cdt2Input, Cdt2Output, ClosestPrimitiveBuilder, ClosestPrimitiveIndex,
    ConstrainedTriangulator2, Delaunay2, Delaunay2Output, Delaunay3, Delaunay3Output, KernelResult,
};
use crate::error::KernelError;

/// The CGAL kernels. Stateless; every call builds its own CGAL structures.
#[derive(Debug, Clone, Copy, Default)]
pub struct Cgal;

impl ConstrainedTriangulator2 for Cgal {
    /// `Constrained_Delaunay_triangulation_2` (Epick). Duplicate points share the vertex of
    /// their first occurrence, zero-length segments are ignored. With
    /// [`CrossingPolicy::Reject`](super::CrossingPolicy::Reject) only crossings that would need
    /// a new point are errors: T-junctions and collinear overlaps are accepted. Refinement uses
    /// `Delaunay_mesh_size_criteria_2` (B = sin²(min angle), S = max edge) over the kept region
    /// (or the whole convex hull, whose edges then become constraints); `min_angle_deg` must be
    /// in [0, [`MAX_MIN_ANGLE_DEG`]].
    fn triangulate(&self, input: &Cdt2Input<'_>) -> KernelResult<Cdt2Output> {
        cdt2::triangulate(input)
    }
}

impl Delaunay2 for Cgal {
    /// `Delaunay_triangulation_2` (Epick); Voronoi edges from `dual(Edge)`. Fewer than three
    /// non-collinear points give no triangles (edges and Voronoi lines still, if collinear).
    fn delaunay(&self, points: &[DVec2]) -> KernelResult<Delaunay2Output> {
        delaunay2::delaunay(points)
    }
}

impl Delaunay3 for Cgal {
    /// `Delaunay_triangulation_3` (Epick, spatially sorted hinted insertion); circumcentres in
    /// doubles with an exact-rational fallback for slivers, so every Voronoi vertex is finite
    /// and equidistant from its cell's vertices. Points that do not span space give edges but
    /// no cells and empty Voronoi polygons.
    fn delaunay3(&self, points: &[DVec3]) -> KernelResult<Delaunay3Output> {
        delaunay3::delaunay(points)
    }
}

impl ClosestPrimitiveBuilder for Cgal {
    fn segments_2d(
        &self,
        points: &[DVec2],
        segments: &[[u32; 2]],
    ) -> KernelResult<Box<dyn ClosestPrimitiveIndex>> {
        aabb::segments_2d(points, segments)
    }

    fn triangles_3d(
        &self,
        points: &[DVec3],
        triangles: &[[u32; 3]],
    ) -> KernelResult<Box<dyn ClosestPrimitiveIndex>> {
        aabb::triangles_3d(points, triangles)
    }
}

/// `map_err` adaptor naming the kernel call.
fn decode(op: &'static str) -> impl Fn(cxx::Exception) -> KernelError {
    move |e| decode_exception(Library::Cgal, op, &e)
}

pub use super::input::MAX_COORDINATE;

fn check_finite_2d(points: &[DVec2]) -> KernelResult<()> {
    super::input::check_points_2d(points, MAX_COORDINATE)
}

fn check_finite_3d(points: &[DVec3]) -> KernelResult<()> {
    super::input::check_points_3d(points, MAX_COORDINATE)
}

use super::input::check_indices;

/// The shims without the Rust-side checks, so that tests can provoke what CGAL itself throws
/// (the checked entry points refuse such input before the call: through the public API these
/// exceptions cannot happen). Not for use outside tests.
#[doc(hidden)]
pub mod unchecked {
    use glam::{DVec2, DVec3};

    use super::{aabb, cdt2, delaunay2};
    use crate::kernels::{Closest, KernelResult};

    /// Delaunay of unvalidated points (NaN, huge): the triangle count.
    pub fn delaunay2(points: &[DVec2]) -> KernelResult<usize> {
        delaunay2::unchecked(points)
    }

    /// Constrained Delaunay of unvalidated points, no refinement: the triangle count.
    pub fn cdt2(points: &[DVec2], segments: &[[u32; 2]]) -> KernelResult<usize> {
        cdt2::unchecked(points, segments)
    }

    /// A closest-point query on a segment tree of `segments` (possibly none), with output
    /// slices sized for `outputs` answers.
    pub fn closest_segment(
        points: &[DVec2],
        segments: &[[u32; 2]],
        query: DVec2,
        outputs: usize,
    ) -> KernelResult<()> {
        aabb::unchecked_closest(points, segments, query, outputs)
    }

    /// The closest triangles by CGAL's plain traversal, all `queries` in one hint chain (the
    /// checked tree answers chains of up to 1024 queries with a pruned traversal that must
    /// give the same answers).
    pub fn closest_triangles_plain(
        points: &[DVec3],
        triangles: &[[u32; 3]],
        queries: &[DVec3],
    ) -> KernelResult<Vec<Closest>> {
        aabb::plain_closest_triangles(points, triangles, queries)
    }
}

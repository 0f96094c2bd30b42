//! Pure-Rust kernels, compiled into every build: constrained Delaunay with refinement and
//! Delaunay/Voronoi in 2D on [spade](https://docs.rs/spade) (exact predicates, well kept),
//! closest-primitive search on a compact BVH of our own. They follow the CGAL backend's
//! contracts (input points first, duplicates mapped to their first occurrence, CCW triangles,
//! odd nesting level for `inside_only`, the same refinement bounds and errors), so either
//! backend can drive the merge. There is no native PLC tetrahedralizer:
//! [`Backend::plc_tetrahedralizer`](super::Backend::plc_tetrahedralizer) uses TetGen when it is
//! compiled in, whichever backend is chosen, and says it is unavailable otherwise.

pub(crate) mod bvh;
mod cdt2;
mod delaunay2;
mod exact;

use glam::{DVec2, DVec3};

pub use cdt2::MAX_MIN_ANGLE_DEG;

use super::{
    Cdt2Input, Cdt2Output, ClosestPrimitiveBuilder, ClosestPrimitiveIndex,
    ConstrainedTriangulator2, Delaunay2, Delaunay2Output, KernelResult,
};
use crate::error::KernelError;

/// The native kernels. Stateless; every call builds its own structures.
#[derive(Debug, Clone, Copy, Default)]
pub struct Native;

pub fn constrained_triangulator() -> KernelResult<Box<dyn ConstrainedTriangulator2>> {
    Ok(Box::new(Native))
}

pub fn delaunay2() -> KernelResult<Box<dyn Delaunay2>> {
    Ok(Box::new(Native))
}

pub fn closest_primitive() -> KernelResult<Box<dyn ClosestPrimitiveBuilder>> {
    Ok(Box::new(Native))
}

/// What the native backend says when asked for a 3D Delaunay triangulation.
pub const NO_DELAUNAY3: &str =
    "the 3D medial-surface refinement needs CGAL's Delaunay_triangulation_3 (no well-kept \
     pure-Rust 3D Delaunay with Voronoi duals was found); use the CGAL kernels (`--kernel \
     cgal`, in a build with the default features) or turn the refinement off with `--no-medial`";

/// There is no native 3D Delaunay triangulation. Crates looked at (2026-12): `delaunay`
/// 0.8 (d-dimensional, no Voronoi dual, needs rustc 1.99), `meshless_voronoi` 0.7 (Voronoi
/// cells clipped to a box, no Delaunay cells or unbounded facets), `tritet` (Triangle and
/// TetGen in C, not Rust).
pub fn delaunay3() -> KernelResult<Box<dyn super::Delaunay3>> {
    Err(KernelError::NotInBackend {
        what: "Delaunay/Voronoi 3D",
        backend: "native",
        fix: NO_DELAUNAY3,
    })
}

impl ConstrainedTriangulator2 for Native {
    /// spade's `ConstrainedDelaunayTriangulation`. Duplicate points share the vertex of their
    /// first occurrence, zero-length segments are ignored. With
    /// [`CrossingPolicy::Reject`](super::CrossingPolicy::Reject) only crossings that would need
    /// a new point are errors (T-junctions and collinear overlaps are accepted), naming the
    /// first segment that crosses an earlier one and the earliest segment it crosses.
    /// Refinement is spade's Ruppert/Chew refinement with the angle bound, followed by
    /// splitting every edge longer than `max_edge` in the kept region (spade bounds areas, not
    /// edges) until none is left; `min_angle_deg` must be in [0, [`MAX_MIN_ANGLE_DEG`]].
    fn triangulate(&self, input: &Cdt2Input<'_>) -> KernelResult<Cdt2Output> {
        guard("cdt2", || cdt2::triangulate(input))
    }
}

impl Delaunay2 for Native {
    /// spade's `DelaunayTriangulation`; circumcentres with an exact fallback for slivers, so
    /// nearly collinear input still gives finite, equidistant Voronoi vertices.
    fn delaunay(&self, points: &[DVec2]) -> KernelResult<Delaunay2Output> {
        guard("delaunay2", || delaunay2::delaunay(points))
    }
}

impl ClosestPrimitiveBuilder for Native {
    fn segments_2d(
        &self,
        points: &[DVec2],
        segments: &[[u32; 2]],
    ) -> KernelResult<Box<dyn ClosestPrimitiveIndex>> {
        bvh::segments_2d(points, segments)
    }

    fn triangles_3d(
        &self,
        points: &[DVec3],
        triangles: &[[u32; 3]],
    ) -> KernelResult<Box<dyn ClosestPrimitiveIndex>> {
        bvh::triangles_3d(points, triangles)
    }
}

pub use super::input::MAX_COORDINATE;
use super::input::{check_indices, check_points_2d};

/// Largest coordinate magnitude spade's exact predicates accept (2^201, rounded down).
pub const MAX_TRIANGULATION_COORDINATE: f64 = 3.2e60;

/// Points for spade: finite, below its range, and without the tiny non-zero coordinates
/// (below 2^-142) its predicates would underflow on.
fn check_triangulation_points(points: &[DVec2]) -> KernelResult<()> {
    if points.len() >= u32::MAX as usize {
        return Err(KernelError::InvalidInput(format!(
            "{} points exceed the 32-bit index range",
            points.len()
        )));
    }
    check_points_2d(points, MAX_TRIANGULATION_COORDINATE)?;
    let tiny = |v: f64| v != 0.0 && v.abs() < spade::MIN_ALLOWED_VALUE;
    match points.iter().position(|p| tiny(p.x) || tiny(p.y)) {
        Some(i) => Err(KernelError::InvalidInput(format!(
            "point {i} = {} has a non-zero coordinate below {:e} in magnitude",
            points[i],
            spade::MIN_ALLOWED_VALUE
        ))),
        None => Ok(()),
    }
}

fn check_points_3d(points: &[DVec3]) -> KernelResult<()> {
    super::input::check_points_3d(points, MAX_COORDINATE)
}

/// Unique points in input order and, per input point, its first occurrence (`vertex_of`)
/// and its rank among the unique points. `-0.0` equals `0.0`, as for spade and CGAL.
struct Dedup {
    unique: Vec<DVec2>,
    /// Input index of each unique point.
    first: Vec<u32>,
    /// Unique rank of each input point.
    rank: Vec<u32>,
}

fn dedup(points: &[DVec2]) -> Dedup {
    let key = |p: DVec2| ((p.x + 0.0).to_bits(), (p.y + 0.0).to_bits());
    let mut order: Vec<u32> = (0..points.len() as u32).collect();
    order.sort_unstable_by_key(|&i| (key(points[i as usize]), i));
    let mut first_of = vec![0u32; points.len()];
    for w in 0..order.len() {
        let i = order[w];
        first_of[i as usize] =
            if w > 0 && key(points[order[w - 1] as usize]) == key(points[i as usize]) {
                first_of[order[w - 1] as usize]
            } else {
                i
            };
    }
    let mut rank = vec![0u32; points.len()];
    let (mut unique, mut first) = (Vec::new(), Vec::new());
    for i in 0..points.len() {
        let f = first_of[i] as usize;
        if f == i {
            rank[i] = unique.len() as u32;
            unique.push(points[i]);
            first.push(i as u32);
        } else {
            rank[i] = rank[f];
        }
    }
    Dedup {
        unique,
        first,
        rank,
    }
}

fn to_spade(p: DVec2) -> spade::Point2<f64> {
    // `+ 0.0` turns -0.0 into 0.0, so keys and positions agree.
    spade::Point2::new(p.x + 0.0, p.y + 0.0)
}

/// Runs a spade-based kernel, turning a panic inside spade (its assertions on inputs we have
/// not foreseen) into an error instead of unwinding through the caller. Everything it touches
/// is owned by the call, so nothing is left half-updated.
fn guard<T>(op: &'static str, f: impl FnOnce() -> KernelResult<T>) -> KernelResult<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|p| {
        let msg = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        Err(KernelError::Native {
            op,
            msg: format!("spade panicked: {msg}"),
        })
    })
}

fn spade_error(op: &'static str, e: spade::InsertionError) -> KernelError {
    KernelError::Native {
        op,
        msg: format!("spade refused a point: {e:?}"),
    }
}

//! Closest-primitive search (CGAL `AABB_tree`) over 2D segments and 3D triangles.

use std::fmt;

use cxx::UniquePtr;
use glam::{DVec2, DVec3};
use rayon::prelude::*;

use super::{check_finite_2d, check_finite_3d, check_indices, decode};
use crate::error::KernelError;
use crate::kernels::input::check_count;
use crate::kernels::{Closest, ClosestPrimitiveIndex, KernelResult};

#[cxx::bridge(namespace = "overmend::cgal")]
mod ffi {
    unsafe extern "C++" {
        include!("cgal_aabb.h");

        /// Segments lifted to z = 0 (CGAL 5.5 has no 2D AABB traits).
        type SegmentTree;
        type TriangleTree;

        /// `points` interleaved xy, `segments` index pairs.
        fn segment_tree_new(points: &[f64], segments: &[u32]) -> Result<UniquePtr<SegmentTree>>;
        /// `points` interleaved xyz, `triangles` index triples.
        fn triangle_tree_new(points: &[f64], triangles: &[u32]) -> Result<UniquePtr<TriangleTree>>;

        fn size(self: &SegmentTree) -> usize;
        /// One answer per xyz query, the previous answer hinting the next.
        fn closest(
            self: &SegmentTree,
            queries: &[f64],
            points: &mut [f64],
            primitives: &mut [u32],
            distances: &mut [f64],
        ) -> Result<()>;

        fn size(self: &TriangleTree) -> usize;
        fn closest(
            self: &TriangleTree,
            queries: &[f64],
            points: &mut [f64],
            primitives: &mut [u32],
            distances: &mut [f64],
        ) -> Result<()>;
        /// [`closest`] by CGAL's own traversal (the pruned one must give its answers).
        fn closest_plain(
            self: &TriangleTree,
            queries: &[f64],
            points: &mut [f64],
            primitives: &mut [u32],
            distances: &mut [f64],
        ) -> Result<()>;
    }
}

// SAFETY: each tree owns its primitives and is fully built in its constructor, including the
// KD-tree behind accelerate_distance_queries(), so the const queries never write to it (and
// CGAL guards its remaining lazy builds with a mutex anyway); nothing is tied to the creating
// thread. Sharing `&` across threads is therefore read-only, and moving the owner is fine.
unsafe impl Send for ffi::SegmentTree {}
unsafe impl Sync for ffi::SegmentTree {}
// SAFETY: as for SegmentTree.
unsafe impl Send for ffi::TriangleTree {}
unsafe impl Sync for ffi::TriangleTree {}

/// Queries per hint chain and per rayon task. Fixed, so that the answers (which may depend on
/// the hint when two primitives are equally close) do not depend on the number of threads.
const CHUNK: usize = 1024;

/// What both bridge trees offer.
trait Tree: Send + Sync + cxx::memory::UniquePtrTarget + 'static {
    fn size(&self) -> usize;
    fn query(
        &self,
        q: &[f64],
        p: &mut [f64],
        prim: &mut [u32],
        d: &mut [f64],
    ) -> Result<(), cxx::Exception>;
}

impl Tree for ffi::SegmentTree {
    fn size(&self) -> usize {
        ffi::SegmentTree::size(self)
    }
    fn query(
        &self,
        q: &[f64],
        p: &mut [f64],
        i: &mut [u32],
        d: &mut [f64],
    ) -> Result<(), cxx::Exception> {
        self.closest(q, p, i, d)
    }
}

impl Tree for ffi::TriangleTree {
    fn size(&self) -> usize {
        ffi::TriangleTree::size(self)
    }
    fn query(
        &self,
        q: &[f64],
        p: &mut [f64],
        i: &mut [u32],
        d: &mut [f64],
    ) -> Result<(), cxx::Exception> {
        self.closest(q, p, i, d)
    }
}

/// A built CGAL AABB tree.
struct AabbIndex<T: Tree> {
    tree: UniquePtr<T>,
    kind: &'static str,
}

impl<T: Tree> fmt::Debug for AabbIndex<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("AabbIndex")
            .field("kind", &self.kind)
            .field("primitives", &self.primitive_count())
            .finish()
    }
}

impl<T: Tree> AabbIndex<T> {
    fn tree(&self) -> &T {
        // Never null: the constructors below check.
        self.tree.as_ref().expect("AABB tree pointer is never null")
    }

    fn query_chunk(&self, queries: &[DVec3], out: &mut [Closest]) -> KernelResult<()> {
        query_flat(queries, out, |q, p, i, d| self.tree().query(q, p, i, d))
    }
}

/// One hint chain of queries through a bridge call on flat slices, unpacked into `out`.
fn query_flat(
    queries: &[DVec3],
    out: &mut [Closest],
    call: impl Fn(&[f64], &mut [f64], &mut [u32], &mut [f64]) -> Result<(), cxx::Exception>,
) -> KernelResult<()> {
    let q: Vec<f64> = queries.iter().flat_map(|p| p.to_array()).collect();
    let mut points = vec![0.0; q.len()];
    let mut primitives = vec![0u32; queries.len()];
    let mut distances = vec![0.0; queries.len()];
    call(&q, &mut points, &mut primitives, &mut distances).map_err(decode("closest"))?;
    for (k, o) in out.iter_mut().enumerate() {
        *o = Closest {
            point: DVec3::from_slice(&points[3 * k..3 * k + 3]),
            primitive: primitives[k],
            distance: distances[k],
        };
    }
    Ok(())
}

impl<T: Tree> ClosestPrimitiveIndex for AabbIndex<T> {
    /// Splits the batch into fixed chunks run in parallel on the current rayon pool. Querying an
    /// index without primitives is CGAL's precondition failure, returned as
    /// [`KernelError::Cgal`].
    fn closest(&self, queries: &[DVec3], out: &mut [Closest]) -> KernelResult<()> {
        if queries.len() != out.len() {
            return Err(KernelError::InvalidInput(format!(
                "closest: {} queries but room for {} answers",
                queries.len(),
                out.len()
            )));
        }
        check_finite_3d(queries).map_err(|e| match e {
            KernelError::InvalidInput(m) => {
                KernelError::InvalidInput(format!("closest: query {m}"))
            }
            e => e,
        })?;
        queries
            .par_chunks(CHUNK)
            .zip(out.par_chunks_mut(CHUNK))
            .try_for_each(|(q, o)| self.query_chunk(q, o))
    }

    fn primitive_count(&self) -> usize {
        self.tree().size()
    }
}

fn non_null<T: Tree>(tree: &UniquePtr<T>, op: &'static str) -> KernelResult<()> {
    if tree.is_null() {
        return Err(KernelError::Cgal {
            op,
            msg: "the shim returned no tree".into(),
        });
    }
    Ok(())
}

pub(super) fn segments_2d(
    points: &[DVec2],
    segments: &[[u32; 2]],
) -> KernelResult<Box<dyn ClosestPrimitiveIndex>> {
    check_count(segments.len(), "segments")?;
    check_finite_2d(points)?;
    check_indices(segments, points.len(), "segment")?;
    let xy: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y]).collect();
    let idx: Vec<u32> = segments.iter().flatten().copied().collect();
    let tree = ffi::segment_tree_new(&xy, &idx).map_err(decode("AABB tree of segments"))?;
    non_null(&tree, "AABB tree of segments")?;
    Ok(Box::new(AabbIndex {
        tree,
        kind: "segments 2D",
    }))
}

pub(super) fn triangles_3d(
    points: &[DVec3],
    triangles: &[[u32; 3]],
) -> KernelResult<Box<dyn ClosestPrimitiveIndex>> {
    check_count(triangles.len(), "triangles")?;
    check_finite_3d(points)?;
    Ok(Box::new(AabbIndex {
        tree: triangle_tree(points, triangles)?,
        kind: "triangles 3D",
    }))
}

fn triangle_tree(
    points: &[DVec3],
    triangles: &[[u32; 3]],
) -> KernelResult<UniquePtr<ffi::TriangleTree>> {
    check_indices(triangles, points.len(), "triangle")?;
    let xyz: Vec<f64> = points.iter().flat_map(|p| p.to_array()).collect();
    let idx: Vec<u32> = triangles.iter().flatten().copied().collect();
    let tree = ffi::triangle_tree_new(&xyz, &idx).map_err(decode("AABB tree of triangles"))?;
    non_null(&tree, "AABB tree of triangles")?;
    Ok(tree)
}

/// One query on a segment tree built without the checks, its outputs sized for `outputs`
/// answers (tests provoke the shim's and CGAL's own exceptions with it: an empty tree, a
/// mismatched output). Indices are still checked: the shim trusts them.
pub(super) fn unchecked_closest(
    points: &[DVec2],
    segments: &[[u32; 2]],
    query: DVec2,
    outputs: usize,
) -> KernelResult<()> {
    check_indices(segments, points.len(), "segment")?;
    let xy: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y]).collect();
    let idx: Vec<u32> = segments.iter().flatten().copied().collect();
    let tree = ffi::segment_tree_new(&xy, &idx).map_err(decode("AABB tree of segments"))?;
    non_null(&tree, "AABB tree of segments")?;
    let mut p = vec![0.0; 3 * outputs];
    let mut prim = vec![0u32; outputs];
    let mut d = vec![0.0; outputs];
    tree.closest(&[query.x, query.y, 0.0], &mut p, &mut prim, &mut d)
        .map_err(decode("closest segment"))
}

/// The closest triangles by CGAL's own traversal (`closest_plain`), the queries in one hint
/// chain: what [`triangles_3d`]'s pruned traversal must answer, bit for bit.
pub(super) fn plain_closest_triangles(
    points: &[DVec3],
    triangles: &[[u32; 3]],
    queries: &[DVec3],
) -> KernelResult<Vec<Closest>> {
    let tree = triangle_tree(points, triangles)?;
    let mut out = vec![Closest::default(); queries.len()];
    query_flat(queries, &mut out, |q, p, i, d| {
        tree.closest_plain(q, p, i, d)
    })?;
    Ok(out)
}

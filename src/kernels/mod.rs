//! Geometric kernels behind traits, with C++ backends (CGAL, TetGen) and native Rust ones.
//!
//! Every call is batched over flat slices; no CGAL or TetGen type is visible here. Names say
//! what a kernel does; which library does it is the backend's business.

use glam::{DVec2, DVec3};

use crate::error::KernelError;

#[cfg(feature = "cgal")]
pub mod cgal;
pub mod input;
pub mod native;
#[cfg(feature = "tetgen")]
pub mod tetgen;

#[cfg(any(feature = "cgal", feature = "tetgen"))]
mod ffi_support;

pub type KernelResult<T> = Result<T, KernelError>;

// ---------------------------------------------------------------------------------------------
// Constrained Delaunay triangulation in 2D

/// What to do when two constraint segments cross.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CrossingPolicy {
    /// Return [`KernelError::CrossingConstraints`] naming the two segments.
    #[default]
    Reject,
    /// Insert the intersection point (exact predicates, constructions rounded) and split both.
    Split,
}

/// Delaunay refinement (Ruppert/Shewchuk-style, CGAL `Delaunay_mesher_2`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    /// Upper bound on the ratio circumradius / shortest edge is derived from this minimum
    /// angle (degrees). CGAL's guarantee holds up to about 20.7°.
    pub min_angle_deg: f64,
    /// Upper bound on the longest edge of a triangle; `f64::INFINITY` for none.
    pub max_edge: f64,
}

/// Input of a constrained triangulation.
#[derive(Debug, Clone, Copy)]
pub struct Cdt2Input<'a> {
    pub points: &'a [DVec2],
    /// Constraint segments as pairs of indices into `points`.
    pub segments: &'a [[u32; 2]],
    pub crossing: CrossingPolicy,
    /// Keep only triangles inside the region bounded by the constraints: a triangle is inside
    /// when its nesting level (number of constraint loops crossed from the infinite face) is
    /// odd. When false every finite triangle of the convex hull is returned.
    pub inside_only: bool,
    pub refinement: Option<Refinement>,
}

/// Output of a constrained triangulation. The first `input.points.len()` points are the input
/// points in order; the rest are Steiner points (crossings, refinement).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cdt2Output {
    pub points: Vec<DVec2>,
    /// Counter-clockwise triangles.
    pub triangles: Vec<[u32; 3]>,
}

pub trait ConstrainedTriangulator2: Send + Sync {
    fn triangulate(&self, input: &Cdt2Input<'_>) -> KernelResult<Cdt2Output>;
}

// ---------------------------------------------------------------------------------------------
// Delaunay triangulation in 2D and its Voronoi dual

/// The Voronoi edge dual to a Delaunay edge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VoronoiEdge {
    /// Between the circumcentres of the two triangles sharing the Delaunay edge.
    Segment(DVec2, DVec2),
    /// From a circumcentre to infinity, for a convex-hull edge.
    Ray { origin: DVec2, direction: DVec2 },
    /// Infinite line, when all points are collinear.
    Line { point: DVec2, direction: DVec2 },
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Delaunay2Output {
    /// Counter-clockwise triangles over the input points (duplicates merged: see `vertex_of`).
    pub triangles: Vec<[u32; 3]>,
    /// Unique Delaunay edges, `a < b`.
    pub edges: Vec<[u32; 2]>,
    /// `voronoi[k]` is dual to `edges[k]`.
    pub voronoi: Vec<VoronoiEdge>,
    /// For each input point, the index of the input point that represents it in the
    /// triangulation (itself unless it duplicates an earlier point).
    pub vertex_of: Vec<u32>,
}

impl Delaunay2Output {
    /// The same triangulation in a canonical order: each triangle rotated to start at its
    /// smallest index, triangles sorted, edges (with their duals) sorted. CGAL's own order
    /// follows its internal containers and was seen to change with the thread count of the
    /// process (same input points), which reordered the medial-axis refinement of the
    /// quadtree and so its node numbering in `--debug-dir` dumps.
    pub fn canonical(mut self) -> Self {
        for t in &mut self.triangles {
            let k = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
            t.rotate_left(k);
        }
        self.triangles.sort_unstable();
        let mut order: Vec<usize> = (0..self.edges.len()).collect();
        order.sort_unstable_by_key(|&k| self.edges[k]);
        self.edges = order.iter().map(|&k| self.edges[k]).collect();
        self.voronoi = order.iter().map(|&k| self.voronoi[k]).collect();
        self
    }
}

pub trait Delaunay2: Send + Sync {
    fn delaunay(&self, points: &[DVec2]) -> KernelResult<Delaunay2Output>;
}

// ---------------------------------------------------------------------------------------------
// Delaunay triangulation in 3D and its Voronoi dual

/// The Voronoi facet dual to a Delaunay edge in 3D: the part of the edge's bisector plane
/// closer to its two ends than to any other point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VoronoiFacet3 {
    /// Circumcentres of the finite cells around the edge, in cyclic order from the cell
    /// listed first in `tetrahedra` towards the earlier of its two neighbours. For an
    /// unbounded facet only the finite circumcentres, in order from the cell after one hull
    /// facet at the edge to the cell before the other, from the end listed first.
    /// Consecutive centres may coincide (cospherical cells); with coplanar or collinear input
    /// (no cells) the polygon is empty.
    pub polygon: Vec<DVec3>,
    /// False when an infinite cell is incident to the edge (a convex-hull edge): the facet
    /// then reaches infinity.
    pub bounded: bool,
    /// For an unbounded facet of a 3-dimensional triangulation: the unit directions of its two
    /// rays, from `polygon[0]` and from its last vertex (the outward normals of the two hull
    /// facets at the edge; zero for a hull facet too thin to have a normal in doubles). The
    /// facet is the convex hull of the polygon plus these rays. `None` when bounded.
    pub rays: Option<[DVec3; 2]>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Delaunay3Output {
    /// Finite cells, positively oriented (VTK: [`crate::mesh::tet_signed_volume`] > 0), over
    /// the input points (duplicates merged: see `vertex_of`). Empty when the points do not
    /// span space.
    pub tetrahedra: Vec<[u32; 4]>,
    /// Unique finite Delaunay edges, `a < b`, sorted (an order that does not depend on
    /// where the kernel's cells sit in memory).
    pub edges: Vec<[u32; 2]>,
    /// `voronoi[k]` is dual to `edges[k]`.
    pub voronoi: Vec<VoronoiFacet3>,
    /// For each input point, the index of the input point that represents it in the
    /// triangulation (itself unless it duplicates an earlier point).
    pub vertex_of: Vec<u32>,
}

pub trait Delaunay3: Send + Sync {
    fn delaunay3(&self, points: &[DVec3]) -> KernelResult<Delaunay3Output>;
}

// ---------------------------------------------------------------------------------------------
// Closest-primitive search

/// Closest point of an indexed primitive set to one query.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Closest {
    pub point: DVec3,
    /// Index of the primitive (segment or triangle) in the build input.
    pub primitive: u32,
    pub distance: f64,
}

/// A spatial index over segments (2D) or triangles (3D). Queries take `&self` and are safe
/// from several threads at once, so a batch may be split with rayon.
pub trait ClosestPrimitiveIndex: Send + Sync {
    /// One answer per query; `out.len()` must equal `queries.len()`.
    fn closest(&self, queries: &[DVec3], out: &mut [Closest]) -> KernelResult<()>;
    fn primitive_count(&self) -> usize;
}

/// Builds closest-primitive indices.
pub trait ClosestPrimitiveBuilder: Send + Sync {
    /// Segments in the plane z = 0, as pairs of indices into `points`.
    fn segments_2d(
        &self,
        points: &[DVec2],
        segments: &[[u32; 2]],
    ) -> KernelResult<Box<dyn ClosestPrimitiveIndex>>;
    /// Triangles as index triples into `points`.
    fn triangles_3d(
        &self,
        points: &[DVec3],
        triangles: &[[u32; 3]],
    ) -> KernelResult<Box<dyn ClosestPrimitiveIndex>>;
}

// ---------------------------------------------------------------------------------------------
// Tetrahedralization of a piecewise linear complex

/// One polygon of a facet: indices into the PLC's points, in order.
pub type Polygon = Vec<u32>;

/// A planar facet: one or more polygons (outer boundary, plus inner edges or points), holes
/// inside the facet, and a marker carried to the boundary faces of the output.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Facet {
    pub polygons: Vec<Polygon>,
    pub holes: Vec<DVec3>,
    pub marker: i32,
}

/// A region seed: every tetrahedron reached from `point` without crossing a facet gets
/// `attribute`, and `max_volume` if positive (switch `a` must be given).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionSeed {
    pub point: DVec3,
    pub attribute: f64,
    pub max_volume: f64,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plc {
    pub points: Vec<DVec3>,
    pub facets: Vec<Facet>,
    /// Points inside volumes to be left empty.
    pub holes: Vec<DVec3>,
    pub regions: Vec<RegionSeed>,
    /// Target edge length at each input point (TetGen's point metric, switch `m`): one
    /// positive value per point, or empty for none. Steiner points take sizes interpolated
    /// from the tetrahedron they are inserted in, and a tetrahedron is split while its
    /// circumradius exceeds the size at one of its vertices.
    pub point_sizes: Vec<f64>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tetrahedralization {
    /// Input points first, in order, then Steiner points.
    pub points: Vec<DVec3>,
    /// Positively oriented tetrahedra (VTK order).
    pub tetrahedra: Vec<[u32; 4]>,
    /// Region attribute per tetrahedron (empty without regions).
    pub attributes: Vec<f64>,
    /// Boundary triangles (on input facets), oriented outward, with their facet marker.
    pub boundary_triangles: Vec<[u32; 3]>,
    pub boundary_markers: Vec<i32>,
}

pub trait PlcTetrahedralizer: Send + Sync {
    /// `switches` are TetGen's command-line switches without the leading '-' (e.g. "pq1.4Y").
    /// The backend adds the switches it needs for its own output (e.g. `z`, `Q`).
    fn tetrahedralize(&self, plc: &Plc, switches: &str) -> KernelResult<Tetrahedralization>;
}

// ---------------------------------------------------------------------------------------------
// Backend selection

/// A named set of kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// CGAL for triangulations and AABB search, TetGen for tetrahedralization.
    Cgal,
    /// Pure Rust.
    Native,
}

impl Backend {
    /// The default: CGAL when compiled in, else native.
    pub fn default_available() -> Self {
        if cfg!(feature = "cgal") {
            Backend::Cgal
        } else {
            Backend::Native
        }
    }

    pub fn constrained_triangulator(self) -> KernelResult<Box<dyn ConstrainedTriangulator2>> {
        match self {
            #[cfg(feature = "cgal")]
            Backend::Cgal => Ok(Box::new(cgal::Cgal)),
            #[cfg(not(feature = "cgal"))]
            Backend::Cgal => Err(unavailable("constrained Delaunay (CGAL)", "cgal")),
            Backend::Native => native::constrained_triangulator(),
        }
    }

    pub fn delaunay2(self) -> KernelResult<Box<dyn Delaunay2>> {
        match self {
            #[cfg(feature = "cgal")]
            Backend::Cgal => Ok(Box::new(cgal::Cgal)),
            #[cfg(not(feature = "cgal"))]
            Backend::Cgal => Err(unavailable("Delaunay/Voronoi 2D (CGAL)", "cgal")),
            Backend::Native => native::delaunay2(),
        }
    }

    /// 3D Delaunay/Voronoi: CGAL only (the native backend refuses, naming the fix).
    pub fn delaunay3(self) -> KernelResult<Box<dyn Delaunay3>> {
        match self {
            #[cfg(feature = "cgal")]
            Backend::Cgal => Ok(Box::new(cgal::Cgal)),
            #[cfg(not(feature = "cgal"))]
            Backend::Cgal => Err(unavailable("Delaunay/Voronoi 3D (CGAL)", "cgal")),
            Backend::Native => native::delaunay3(),
        }
    }

    pub fn closest_primitive(self) -> KernelResult<Box<dyn ClosestPrimitiveBuilder>> {
        match self {
            #[cfg(feature = "cgal")]
            Backend::Cgal => Ok(Box::new(cgal::Cgal)),
            #[cfg(not(feature = "cgal"))]
            Backend::Cgal => Err(unavailable("AABB closest-primitive search (CGAL)", "cgal")),
            Backend::Native => native::closest_primitive(),
        }
    }

    /// TetGen is the only PLC tetrahedralizer; both backends use it when compiled in.
    pub fn plc_tetrahedralizer(self) -> KernelResult<Box<dyn PlcTetrahedralizer>> {
        #[cfg(feature = "tetgen")]
        {
            Ok(Box::new(tetgen::TetGen))
        }
        #[cfg(not(feature = "tetgen"))]
        {
            Err(unavailable("PLC tetrahedralization (TetGen)", "tetgen"))
        }
    }
}

// Only the C++ backends can be missing.
#[cfg(not(all(feature = "cgal", feature = "tetgen")))]
pub(crate) fn unavailable(what: &'static str, feature: &'static str) -> KernelError {
    KernelError::Unavailable { what, feature }
}

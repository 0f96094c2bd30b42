//! Pure-Rust kernels for comparison builds. The native-kernels issue fills these; until then
//! each constructor says clearly that the kernel is not available natively.

use super::{
    unavailable, ClosestPrimitiveBuilder, ConstrainedTriangulator2, Delaunay2, KernelResult,
};

pub fn constrained_triangulator() -> KernelResult<Box<dyn ConstrainedTriangulator2>> {
    Err(unavailable("constrained Delaunay (native)", "cgal"))
}

pub fn delaunay2() -> KernelResult<Box<dyn Delaunay2>> {
    Err(unavailable("Delaunay/Voronoi 2D (native)", "cgal"))
}

pub fn closest_primitive() -> KernelResult<Box<dyn ClosestPrimitiveBuilder>> {
    Err(unavailable("closest-primitive search (native)", "cgal"))
}

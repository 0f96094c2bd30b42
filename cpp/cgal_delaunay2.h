// Delaunay triangulation in 2D and its Voronoi dual (CGAL Delaunay_triangulation_2, Epick).
#pragma once
#include "overmend_trycatch.h"  // must come first: replaces cxx's exception catcher

#include "rust/cxx.h"

namespace overmend {
namespace cgal {

struct Delaunay2Result;

// points: interleaved xy (validated by the caller).
Delaunay2Result delaunay2(rust::Slice<const double> points);

}  // namespace cgal
}  // namespace overmend

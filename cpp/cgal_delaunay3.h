// Delaunay triangulation in 3D and its Voronoi dual (CGAL Delaunay_triangulation_3, Epick).
#pragma once
#include "overmend_trycatch.h"  // must come first: replaces cxx's exception catcher

#include "rust/cxx.h"

namespace overmend {
namespace cgal {

struct Delaunay3Result;

// points: interleaved xyz (validated by the caller).
Delaunay3Result delaunay3(rust::Slice<const double> points);

}  // namespace cgal
}  // namespace overmend

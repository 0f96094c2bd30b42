// Constrained Delaunay triangulation in 2D (CGAL Constrained_Delaunay_triangulation_2, Epick),
// with optional Delaunay refinement. No CGAL type appears here: the bridge sees flat slices.
#pragma once
#include "overmend_trycatch.h"  // must come first: replaces cxx's exception catcher

#include <cstdint>

#include "rust/cxx.h"

namespace overmend {
namespace cgal {

struct Cdt2Params;
struct Cdt2Result;

// points: interleaved xy; segments: index pairs (validated by the caller).
Cdt2Result cdt2_triangulate(rust::Slice<const double> points,
                            rust::Slice<const std::uint32_t> segments,
                            const Cdt2Params &params);

}  // namespace cgal
}  // namespace overmend

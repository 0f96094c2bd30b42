// C++ side of the TetGen bridge (src/kernels/tetgen/mod.rs). No TetGen type crosses it.
#pragma once
// Must come first: it replaces cxx's catcher so TetGen's `throw int` becomes a Rust Err.
#include "overmend_trycatch.h"

#include "rust/cxx.h"

namespace overmend {
namespace tetgen {

struct TetMesh;

// Tetrahedralizes a PLC given as flat arrays (zero-based indices, xyz interleaved):
// facet f has facet_polygon_counts[f] polygons and facet_hole_counts[f] hole points; polygon
// p has polygon_sizes[p] vertices, all listed in polygon_vertices. regions holds 5 values per
// seed (x, y, z, attribute, max volume). point_sizes is empty or holds one target edge length
// per point (TetGen's point metric, used with switch `m`). `switches` are complete and
// validated by the caller.
TetMesh tetrahedralize(rust::Slice<const double> points,
                       rust::Slice<const int> facet_polygon_counts,
                       rust::Slice<const int> polygon_sizes,
                       rust::Slice<const int> polygon_vertices,
                       rust::Slice<const int> facet_hole_counts,
                       rust::Slice<const double> facet_holes,
                       rust::Slice<const int> facet_markers,
                       rust::Slice<const double> holes,
                       rust::Slice<const double> regions,
                       rust::Slice<const double> point_sizes, rust::Str switches);

// True when libtet's calls to terminatetetgen() reach our replacement (tetgen_terminate.cpp).
bool terminate_override_in_effect() noexcept;

}  // namespace tetgen
}  // namespace overmend

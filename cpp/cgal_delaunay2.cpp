// One heavy instantiation: Delaunay_triangulation_2 with the input index as vertex info.
#include "cgal_delaunay2.h"

#include <CGAL/Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Spatial_sort_traits_adapter_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>

#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <utility>
#include <vector>

#include "overmend/src/kernels/cgal/delaunay2.rs.h"

#if defined(CGAL_NDEBUG) || defined(CGAL_NO_PRECONDITIONS)
#error "overmend relies on CGAL preconditions throwing instead of undefined behaviour"
#endif

namespace overmend {
namespace cgal {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_2;

constexpr std::uint32_t kUnset = std::numeric_limits<std::uint32_t>::max();

struct VertexInfo {
  std::uint32_t id = kUnset;
};

using Vb = CGAL::Triangulation_vertex_base_with_info_2<VertexInfo, K>;
using Tds = CGAL::Triangulation_data_structure_2<Vb>;
using Dt = CGAL::Delaunay_triangulation_2<K, Tds>;

// Voronoi edge kinds, as decoded by delaunay2.rs.
constexpr std::uint8_t kSegment = 0, kRay = 1, kLine = 2;

void push2(rust::Vec<double> &v, double a, double b, double c, double d) {
  v.push_back(a);
  v.push_back(b);
  v.push_back(c);
  v.push_back(d);
}

}  // namespace

Delaunay2Result delaunay2(rust::Slice<const double> xy) {
  const std::size_t n = xy.size() / 2;
  std::vector<Point> pts;
  pts.reserve(n);
  for (std::size_t i = 0; i < n; ++i) pts.emplace_back(xy[2 * i], xy[2 * i + 1]);

  // Hilbert order and hinted insertion; a duplicate returns the vertex already there.
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  using Traits = CGAL::Spatial_sort_traits_adapter_2<K, CGAL::Pointer_property_map<Point>::const_type>;
  CGAL::spatial_sort(order.begin(), order.end(), Traits(CGAL::make_property_map(std::as_const(pts))));
  Dt dt;
  std::vector<Dt::Vertex_handle> vh(n);
  Dt::Face_handle hint;
  for (std::size_t idx : order) {
    vh[idx] = dt.insert(pts[idx], hint);
    hint = vh[idx]->face();
  }

  Delaunay2Result out;
  out.vertex_of.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (vh[i]->info().id == kUnset) vh[i]->info().id = static_cast<std::uint32_t>(i);
    out.vertex_of.push_back(vh[i]->info().id);
  }

  if (dt.dimension() == 2) {
    out.triangles.reserve(3 * dt.number_of_faces());
    for (auto f : dt.finite_face_handles())
      for (int i = 0; i < 3; ++i) out.triangles.push_back(f->vertex(i)->info().id);
  }

  for (const Dt::Edge &e : dt.finite_edges()) {
    std::uint32_t a = e.first->vertex(Dt::cw(e.second))->info().id;
    std::uint32_t b = e.first->vertex(Dt::ccw(e.second))->info().id;
    if (a > b) std::swap(a, b);
    out.edges.push_back(a);
    out.edges.push_back(b);
    const CGAL::Object dual = dt.dual(e);
    if (const K::Segment_2 *s = CGAL::object_cast<K::Segment_2>(&dual)) {
      out.voronoi_kind.push_back(kSegment);
      push2(out.voronoi, s->source().x(), s->source().y(), s->target().x(), s->target().y());
    } else if (const K::Ray_2 *r = CGAL::object_cast<K::Ray_2>(&dual)) {
      const K::Vector_2 d = r->to_vector();
      out.voronoi_kind.push_back(kRay);
      push2(out.voronoi, r->source().x(), r->source().y(), d.x(), d.y());
    } else if (const K::Line_2 *l = CGAL::object_cast<K::Line_2>(&dual)) {
      const Point p = l->point();
      const K::Vector_2 d = l->to_vector();
      out.voronoi_kind.push_back(kLine);
      push2(out.voronoi, p.x(), p.y(), d.x(), d.y());
    } else {
      throw std::logic_error("Delaunay_triangulation_2::dual returned no segment, ray or line");
    }
  }
  return out;
}

}  // namespace cgal
}  // namespace overmend

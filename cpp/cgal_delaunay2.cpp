// One heavy instantiation: Delaunay_triangulation_2 with the input index as vertex info.
#include "cgal_delaunay2.h"

#include <CGAL/Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Exact_rational.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Spatial_sort_traits_adapter_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>

#include <cmath>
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
using Fb = CGAL::Triangulation_face_base_with_info_2<std::size_t, K>;
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Dt = CGAL::Delaunay_triangulation_2<K, Tds>;

// Voronoi edge kinds, as decoded by delaunay2.rs.
constexpr std::uint8_t kSegment = 0, kRay = 1, kLine = 2;

void push2(rust::Vec<double> &v, double a, double b, double c, double d) {
  v.push_back(a);
  v.push_back(b);
  v.push_back(c);
  v.push_back(d);
}

// Circumcentre of a Delaunay triangle. Epick constructs it in doubles and asserts on a zero
// denominator, which sliver triangles of nearly collinear input (pierce points along one
// straight wall) reach; such triangles are still strictly positive under exact predicates, so
// the exact circumcentre exists: fall back to rational arithmetic, rounded once at the end.
Point circumcentre(const Point &a, const Point &b, const Point &c) {
  const double bx = b.x() - a.x(), by = b.y() - a.y();
  const double cx = c.x() - a.x(), cy = c.y() - a.y();
  const double den = 2.0 * (bx * cy - by * cx);
  const double b2 = bx * bx + by * by, c2 = cx * cx + cy * cy;
  const double ux = (cy * b2 - by * c2) / den, uy = (bx * c2 - cx * b2) / den;
  // Trust doubles only when the determinant is far from its rounding error.
  const double err = 8.0 * std::numeric_limits<double>::epsilon() *
                     (std::abs(bx * cy) + std::abs(by * cx));
  if (std::isfinite(ux) && std::isfinite(uy) && std::abs(0.5 * den) > err) {
    return Point(a.x() + ux, a.y() + uy);
  }
  using Q = CGAL::Simple_cartesian<CGAL::Exact_rational>;
  const Q::Point_2 o = CGAL::circumcenter(Q::Point_2(a.x(), a.y()), Q::Point_2(b.x(), b.y()),
                                          Q::Point_2(c.x(), c.y()));
  return Point(CGAL::to_double(o.x()), CGAL::to_double(o.y()));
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

  std::vector<Point> centre;
  if (dt.dimension() == 2) {
    centre.reserve(dt.number_of_faces());
    for (auto f : dt.finite_face_handles()) {
      f->info() = centre.size();
      centre.push_back(circumcentre(f->vertex(0)->point(), f->vertex(1)->point(),
                                    f->vertex(2)->point()));
    }
  }

  for (Dt::Edge e : dt.finite_edges()) {
    std::uint32_t a = e.first->vertex(Dt::cw(e.second))->info().id;
    std::uint32_t b = e.first->vertex(Dt::ccw(e.second))->info().id;
    if (a > b) std::swap(a, b);
    out.edges.push_back(a);
    out.edges.push_back(b);
    if (dt.dimension() == 1) {
      // All points collinear: the dual is the perpendicular bisector.
      const Point &p = e.first->vertex(Dt::cw(e.second))->point();
      const Point &q = e.first->vertex(Dt::ccw(e.second))->point();
      out.voronoi_kind.push_back(kLine);
      push2(out.voronoi, 0.5 * (p.x() + q.x()), 0.5 * (p.y() + q.y()), -(q.y() - p.y()),
            q.x() - p.x());
      continue;
    }
    const Dt::Face_handle g = e.first->neighbor(e.second);
    if (!dt.is_infinite(e.first) && !dt.is_infinite(g)) {
      const Point &s = centre[e.first->info()], &t = centre[g->info()];
      out.voronoi_kind.push_back(kSegment);
      push2(out.voronoi, s.x(), s.y(), t.x(), t.y());
      continue;
    }
    if (dt.is_infinite(e.first)) e = dt.mirror_edge(e);
    // Hull edge of the finite face f: it runs from ccw(i) to cw(i) with f on its left, so
    // the outward direction is its right-hand normal.
    const Point &p = e.first->vertex(Dt::ccw(e.second))->point();
    const Point &q = e.first->vertex(Dt::cw(e.second))->point();
    const Point &o = centre[e.first->info()];
    out.voronoi_kind.push_back(kRay);
    push2(out.voronoi, o.x(), o.y(), q.y() - p.y(), -(q.x() - p.x()));
  }
  return out;
}

}  // namespace cgal
}  // namespace overmend

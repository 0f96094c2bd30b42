// One heavy instantiation: Constrained_Delaunay_triangulation_2 + Delaunay_mesher_2.
// A light Constrained_triangulation_2 with the default intersection tag (throws when a
// constraint crossing needs a constructed point) serves the Reject policy.
#include "cgal_cdt2.h"

#include <CGAL/Constrained_Delaunay_triangulation_2.h>
#include <CGAL/Constrained_triangulation_2.h>
#include <CGAL/Delaunay_mesh_face_base_2.h>
#include <CGAL/Delaunay_mesh_size_criteria_2.h>
#include <CGAL/Delaunay_mesher_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Spatial_sort_traits_adapter_2.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>

#include <cstddef>
#include <limits>
#include <numeric>
#include <queue>
#include <stdexcept>
#include <utility>
#include <vector>

#include "overmend/src/kernels/cgal/cdt2.rs.h"

#if defined(CGAL_NDEBUG) || defined(CGAL_NO_PRECONDITIONS)
#error "overmend relies on CGAL preconditions throwing instead of undefined behaviour"
#endif

namespace overmend {
namespace cgal {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_2;

constexpr std::uint32_t kUnset = std::numeric_limits<std::uint32_t>::max();

// Default-initialised so that Steiner vertices created by CGAL are recognisable.
struct VertexInfo {
  std::uint32_t id = kUnset;
};
struct FaceInfo {
  int nesting = -1;
};

using Vb = CGAL::Triangulation_vertex_base_with_info_2<VertexInfo, K>;
using Fb = CGAL::Triangulation_face_base_with_info_2<FaceInfo, K, CGAL::Delaunay_mesh_face_base_2<K>>;
using Tds = CGAL::Triangulation_data_structure_2<Vb, Fb>;
using Cdt = CGAL::Constrained_Delaunay_triangulation_2<K, Tds, CGAL::Exact_predicates_tag>;
using Criteria = CGAL::Delaunay_mesh_size_criteria_2<Cdt>;
// Default Itag = No_constraint_intersection_requiring_constructions_tag: T-junctions and
// collinear overlaps pass, a crossing that would need a new point throws.
using CheckCt = CGAL::Constrained_triangulation_2<K>;

std::vector<Point> to_points(rust::Slice<const double> xy) {
  std::vector<Point> pts;
  pts.reserve(xy.size() / 2);
  for (std::size_t i = 0; i + 1 < xy.size(); i += 2) pts.emplace_back(xy[i], xy[i + 1]);
  return pts;
}

// Hilbert order for fast hinted insertion (deterministic: spatial_sort seeds its own RNG).
std::vector<std::size_t> spatial_order(const std::vector<Point> &pts) {
  std::vector<std::size_t> order(pts.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  using Traits = CGAL::Spatial_sort_traits_adapter_2<K, CGAL::Pointer_property_map<Point>::const_type>;
  CGAL::spatial_sort(order.begin(), order.end(), Traits(CGAL::make_property_map(pts)));
  return order;
}

template <class Tr>
std::vector<typename Tr::Vertex_handle> insert_points(Tr &tr, const std::vector<Point> &pts,
                                                      const std::vector<std::size_t> &order) {
  std::vector<typename Tr::Vertex_handle> vh(pts.size());
  typename Tr::Face_handle hint;
  for (std::size_t idx : order) {
    vh[idx] = tr.insert(pts[idx], hint);  // a duplicate returns the existing vertex
    hint = vh[idx]->face();
  }
  return vh;
}

bool properly_cross(const Point &a, const Point &b, const Point &c, const Point &d) {
  const auto o1 = CGAL::orientation(a, b, c), o2 = CGAL::orientation(a, b, d);
  const auto o3 = CGAL::orientation(c, d, a), o4 = CGAL::orientation(c, d, b);
  return o1 != CGAL::COLLINEAR && o2 != CGAL::COLLINEAR && o1 != o2 && o3 != CGAL::COLLINEAR &&
         o4 != CGAL::COLLINEAR && o3 != o4;
}

// Finds the first pair (j, k), j < k, of input segments that cross at a point interior to both,
// by inserting the constraints in order into a triangulation that refuses such crossings.
bool find_crossing(const std::vector<Point> &pts, const std::vector<std::size_t> &order,
                   rust::Slice<const std::uint32_t> seg, std::uint32_t &a, std::uint32_t &b) {
  CheckCt ct;
  const auto vh = insert_points(ct, pts, order);
  const std::size_t m = seg.size() / 2;
  for (std::size_t k = 0; k < m; ++k) {
    const auto va = vh[seg[2 * k]], vb = vh[seg[2 * k + 1]];
    if (va == vb) continue;
    try {
      ct.insert_constraint(va, vb);
    } catch (const CheckCt::Intersection_of_constraints_exception &) {
      // The constraint being inserted crossed the interior of a constrained edge away from
      // any vertex; that edge lies on an earlier segment, which therefore crosses k properly.
      const Point &p = pts[seg[2 * k]], &q = pts[seg[2 * k + 1]];
      for (std::size_t j = 0; j < k; ++j) {
        if (properly_cross(pts[seg[2 * j]], pts[seg[2 * j + 1]], p, q)) {
          a = static_cast<std::uint32_t>(j);
          b = static_cast<std::uint32_t>(k);
          return true;
        }
      }
      throw std::logic_error("CGAL reported a constraint intersection that no segment pair explains");
    }
  }
  return false;
}

// Nesting level of every face: the number of constraints crossed from the infinite face
// (flood fill over unconstrained edges, then step across constrained ones).
void mark_domains(Cdt &cdt) {
  if (cdt.dimension() < 2) return;  // no faces to keep (and no infinite face below 1)
  for (auto f : cdt.all_face_handles()) f->info().nesting = -1;
  std::queue<Cdt::Edge> border;
  auto flood = [&](Cdt::Face_handle start, int level) {
    std::queue<Cdt::Face_handle> queue;
    queue.push(start);
    while (!queue.empty()) {
      auto f = queue.front();
      queue.pop();
      if (f->info().nesting != -1) continue;
      f->info().nesting = level;
      for (int i = 0; i < 3; ++i) {
        auto n = f->neighbor(i);
        if (n->info().nesting != -1) continue;
        if (cdt.is_constrained(Cdt::Edge(f, i)))
          border.push(Cdt::Edge(f, i));
        else
          queue.push(n);
      }
    }
  };
  flood(cdt.infinite_face(), 0);
  while (!border.empty()) {
    const auto e = border.front();
    border.pop();
    auto n = e.first->neighbor(e.second);
    if (n->info().nesting == -1) flood(n, e.first->info().nesting + 1);
  }
}

bool kept(const Cdt &cdt, Cdt::Face_handle f, bool inside_only) {
  return !cdt.is_infinite(f) && (!inside_only || f->info().nesting % 2 == 1);
}

void refine(Cdt &cdt, const Cdt2Params &params) {
  const Criteria criteria(params.shape_bound, params.size_bound);
  if (params.inside_only) {
    mark_domains(cdt);
    for (auto f : cdt.all_face_handles()) f->set_in_domain(kept(cdt, f, true));
  } else {
    // CGAL never refines faces reachable from the infinite face without crossing a constraint,
    // so the convex hull must be constrained for the whole hull to be refined.
    std::vector<std::pair<Cdt::Vertex_handle, Cdt::Vertex_handle>> hull;
    for (auto f : cdt.all_face_handles()) {
      if (!cdt.is_infinite(f)) continue;
      const int i = f->index(cdt.infinite_vertex());
      hull.emplace_back(f->vertex(Cdt::cw(i)), f->vertex(Cdt::ccw(i)));
    }
    for (const auto &e : hull) cdt.insert_constraint(e.first, e.second);
    for (auto f : cdt.all_face_handles()) f->set_in_domain(!cdt.is_infinite(f));
  }
  CGAL::refine_Delaunay_mesh_2(cdt, criteria, true);
}

}  // namespace

Cdt2Result cdt2_triangulate(rust::Slice<const double> points,
                            rust::Slice<const std::uint32_t> segments,
                            const Cdt2Params &params) {
  Cdt2Result out;
  out.crossing = false;
  out.crossing_a = out.crossing_b = 0;
  const std::vector<Point> pts = to_points(points);
  const std::vector<std::size_t> order = spatial_order(pts);

  if (!params.split_crossings &&
      find_crossing(pts, order, segments, out.crossing_a, out.crossing_b)) {
    out.crossing = true;
    return out;
  }

  Cdt cdt;
  const auto vh = insert_points(cdt, pts, order);
  // The first occurrence of a duplicated point names the vertex.
  for (std::size_t i = 0; i < vh.size(); ++i)
    if (vh[i]->info().id == kUnset) vh[i]->info().id = static_cast<std::uint32_t>(i);
  for (std::size_t k = 0; k + 1 < segments.size(); k += 2) {
    const auto va = vh[segments[k]], vb = vh[segments[k + 1]];
    if (va != vb) cdt.insert_constraint(va, vb);
  }

  if (params.refine && cdt.dimension() == 2) refine(cdt, params);
  if (params.inside_only) mark_domains(cdt);

  // Steiner points are numbered in order of first use, so unused ones (e.g. crossings outside
  // the kept region) are dropped.
  std::uint32_t next = static_cast<std::uint32_t>(pts.size());
  out.triangles.reserve(3 * cdt.number_of_faces());
  for (auto f : cdt.finite_face_handles()) {
    if (!kept(cdt, f, params.inside_only)) continue;
    for (int i = 0; i < 3; ++i) {
      auto v = f->vertex(i);
      if (v->info().id == kUnset) {
        if (next == kUnset) throw std::length_error("too many Steiner points for 32-bit indices");
        v->info().id = next++;
        out.points.push_back(v->point().x());
        out.points.push_back(v->point().y());
      }
      out.triangles.push_back(v->info().id);
    }
  }
  return out;
}

}  // namespace cgal
}  // namespace overmend

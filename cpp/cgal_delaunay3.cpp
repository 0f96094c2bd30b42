// One heavy instantiation: Delaunay_triangulation_3 with the input index as vertex info and
// the finite-cell number as cell info.
#include "cgal_delaunay3.h"

#include <CGAL/Delaunay_triangulation_3.h>
#include <CGAL/Delaunay_triangulation_cell_base_3.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Exact_rational.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/Spatial_sort_traits_adapter_3.h>
#include <CGAL/Triangulation_cell_base_with_info_3.h>
#include <CGAL/Triangulation_vertex_base_with_info_3.h>
#include <CGAL/property_map.h>
#include <CGAL/spatial_sort.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <utility>
#include <vector>

#include "overmend/src/kernels/cgal/delaunay3.rs.h"

#if defined(CGAL_NDEBUG) || defined(CGAL_NO_PRECONDITIONS)
#error "overmend relies on CGAL preconditions throwing instead of undefined behaviour"
#endif

namespace overmend {
namespace cgal {
namespace {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = K::Point_3;

constexpr std::uint32_t kUnset = std::numeric_limits<std::uint32_t>::max();

struct VertexInfo {
  std::uint32_t id = kUnset;
};

struct CellInfo {
  std::uint32_t finite = kUnset;
};

using Vb = CGAL::Triangulation_vertex_base_with_info_3<VertexInfo, K>;
using Cb0 = CGAL::Delaunay_triangulation_cell_base_3<K>;
using Cb = CGAL::Triangulation_cell_base_with_info_3<CellInfo, K, Cb0>;
using Tds = CGAL::Triangulation_data_structure_3<Vb, Cb>;
using Dt = CGAL::Delaunay_triangulation_3<K, Tds>;

void push3(rust::Vec<double> &v, double x, double y, double z) {
  v.push_back(x);
  v.push_back(y);
  v.push_back(z);
}

// Circumcentre of a Delaunay cell. In doubles the denominator (six times the volume) of a
// sliver, which pierce points on one flat or gently curved wall make by the thousand, is
// mostly rounding error, and Epick's own construction may then return inf/NaN or a point far
// from the true centre. The cell is strictly positive under exact predicates, so the exact
// centre exists: compute it in rational arithmetic, rounded once at the end, whenever the
// determinant is not well above its rounding error.
Point circumcentre(const Point &a, const Point &b, const Point &c, const Point &d) {
  const double bx = b.x() - a.x(), by = b.y() - a.y(), bz = b.z() - a.z();
  const double cx = c.x() - a.x(), cy = c.y() - a.y(), cz = c.z() - a.z();
  const double dx = d.x() - a.x(), dy = d.y() - a.y(), dz = d.z() - a.z();
  const double cdx = cy * dz - cz * dy, cdy = cz * dx - cx * dz, cdz = cx * dy - cy * dx;
  const double dbx = dy * bz - dz * by, dby = dz * bx - dx * bz, dbz = dx * by - dy * bx;
  const double bcx = by * cz - bz * cy, bcy = bz * cx - bx * cz, bcz = bx * cy - by * cx;
  const double det = bx * cdx + by * cdy + bz * cdz;
  const double perm = std::abs(bx) * (std::abs(cy * dz) + std::abs(cz * dy)) +
                      std::abs(by) * (std::abs(cz * dx) + std::abs(cx * dz)) +
                      std::abs(bz) * (std::abs(cx * dy) + std::abs(cy * dx));
  const double b2 = bx * bx + by * by + bz * bz, c2 = cx * cx + cy * cy + cz * cz,
               d2 = dx * dx + dy * dy + dz * dz;
  const double den = 2.0 * det;
  const double ux = (b2 * cdx + c2 * dbx + d2 * bcx) / den;
  const double uy = (b2 * cdy + c2 * dby + d2 * bcy) / den;
  const double uz = (b2 * cdz + c2 * dbz + d2 * bcz) / den;
  // A determinant above 1e-6 of its permanent carries a relative error below ~1e-10, so the
  // centre is equidistant to about that; below, pay for rationals.
  if (std::isfinite(ux) && std::isfinite(uy) && std::isfinite(uz) && std::abs(det) > 1e-6 * perm) {
    return Point(a.x() + ux, a.y() + uy, a.z() + uz);
  }
  using Q = CGAL::Simple_cartesian<CGAL::Exact_rational>;
  const Q::Point_3 o = CGAL::circumcenter(
      Q::Point_3(a.x(), a.y(), a.z()), Q::Point_3(b.x(), b.y(), b.z()),
      Q::Point_3(c.x(), c.y(), c.z()), Q::Point_3(d.x(), d.y(), d.z()));
  return Point(CGAL::to_double(o.x()), CGAL::to_double(o.y()), CGAL::to_double(o.z()));
}

// Outward normal (not normalised) of the hull facet between the finite cell `c` and its
// infinite neighbour `inf`: the Voronoi ray from c's circumcentre runs along it.
void hull_normal(Dt::Cell_handle c, Dt::Cell_handle inf, double out[3]) {
  const int i = c->index(inf);  // the vertex of c opposite the hull facet
  const Point &p0 = c->vertex((i + 1) & 3)->point();
  const Point &p1 = c->vertex((i + 2) & 3)->point();
  const Point &p2 = c->vertex((i + 3) & 3)->point();
  const Point &q = c->vertex(i)->point();
  const double ux = p1.x() - p0.x(), uy = p1.y() - p0.y(), uz = p1.z() - p0.z();
  const double vx = p2.x() - p0.x(), vy = p2.y() - p0.y(), vz = p2.z() - p0.z();
  double nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
  const double side = nx * (q.x() - p0.x()) + ny * (q.y() - p0.y()) + nz * (q.z() - p0.z());
  if (side > 0.0) nx = -nx, ny = -ny, nz = -nz;
  out[0] = nx;
  out[1] = ny;
  out[2] = nz;
}

}  // namespace

Delaunay3Result delaunay3(rust::Slice<const double> xyz) {
  const std::size_t n = xyz.size() / 3;
  std::vector<Point> pts;
  pts.reserve(n);
  for (std::size_t i = 0; i < n; ++i) pts.emplace_back(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);

  // Hilbert order and hinted insertion; a duplicate returns the vertex already there.
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), std::size_t{0});
  using Traits =
      CGAL::Spatial_sort_traits_adapter_3<K, CGAL::Pointer_property_map<Point>::const_type>;
  CGAL::spatial_sort(order.begin(), order.end(),
                     Traits(CGAL::make_property_map(std::as_const(pts))));
  Dt dt;
  std::vector<Dt::Vertex_handle> vh(n);
  Dt::Cell_handle hint;
  for (std::size_t idx : order) {
    vh[idx] = dt.insert(pts[idx], hint);
    hint = vh[idx]->cell();
  }

  Delaunay3Result out;
  out.vertex_of.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (vh[i]->info().id == kUnset) vh[i]->info().id = static_cast<std::uint32_t>(i);
    out.vertex_of.push_back(vh[i]->info().id);
  }
  out.dimension = static_cast<std::int32_t>(dt.dimension());

  if (dt.dimension() == 3) {
    // CGAL's cells are positively oriented: orientation(v0, v1, v2, v3) == POSITIVE, i.e.
    // det(v1 - v0, v2 - v0, v3 - v0) > 0, VTK's convention.
    out.tetrahedra.reserve(4 * dt.number_of_finite_cells());
    out.centres.reserve(3 * dt.number_of_finite_cells());
    std::uint32_t k = 0;
    for (auto c : dt.finite_cell_handles()) {
      c->info().finite = k++;
      for (int i = 0; i < 4; ++i) out.tetrahedra.push_back(c->vertex(i)->info().id);
      const Point o = circumcentre(c->vertex(0)->point(), c->vertex(1)->point(),
                                   c->vertex(2)->point(), c->vertex(3)->point());
      push3(out.centres, o.x(), o.y(), o.z());
    }
  }

  // Every finite cell has six edges, each of which lists it once: the ring size is exact.
  // CGAL's edge iterator names an edge by whichever incident cell has the smallest address,
  // so its order, and where each ring starts and which way it turns, follow the heap layout
  // (two calls on the same points in one process gave the edges in different orders, which
  // moved the medial targets and the octree with the thread count). Edges go out sorted by
  // their vertex ids, each ring from its smallest cell number towards the smaller neighbour
  // (an open ring from its smaller end).
  const std::size_t ne = dt.number_of_finite_edges();
  std::vector<std::pair<std::uint64_t, Dt::Edge>> sorted;
  sorted.reserve(ne);
  for (const Dt::Edge &e : dt.finite_edges()) {
    std::uint32_t a = e.first->vertex(e.second)->info().id;
    std::uint32_t b = e.first->vertex(e.third)->info().id;
    if (a > b) std::swap(a, b);
    sorted.emplace_back((static_cast<std::uint64_t>(a) << 32) | b, e);
  }
  std::sort(sorted.begin(), sorted.end(),
            [](const auto &x, const auto &y) { return x.first < y.first; });
  out.edges.reserve(2 * ne);
  out.ring_start.reserve(ne + 1);
  out.ring.reserve(6 * dt.number_of_finite_cells());
  out.bounded.reserve(ne);
  out.rays.reserve(6 * ne);
  out.ring_start.push_back(0);
  std::vector<Dt::Cell_handle> around;
  std::vector<std::uint32_t> ids;
  for (const auto &[key, e] : sorted) {
    out.edges.push_back(static_cast<std::uint32_t>(key >> 32));
    out.edges.push_back(static_cast<std::uint32_t>(key & 0xffffffffu));
    if (dt.dimension() < 3) {
      // Coplanar or collinear points: no cells, so no Voronoi vertices.
      out.bounded.push_back(0);
      for (int j = 0; j < 6; ++j) out.rays.push_back(0.0);
      out.ring_start.push_back(static_cast<std::uint32_t>(out.ring.size()));
      continue;
    }
    around.clear();
    Dt::Cell_circulator cc = dt.incident_cells(e), done = cc;
    do {
      around.push_back(cc);
      ++cc;
    } while (cc != done);
    const std::size_t m = around.size();
    // A hull edge has two infinite cells (one per hull facet at the edge), neighbours in the
    // circulation; the finite cells form one run between them. Start just after them.
    std::size_t start = m;
    for (std::size_t j = 0; j < m; ++j)
      if (dt.is_infinite(around[j]) && !dt.is_infinite(around[(j + 1) % m])) {
        start = j;
        break;
      }
    ids.clear();
    if (start == m) {
      for (auto c : around) ids.push_back(c->info().finite);
      const std::size_t k0 = static_cast<std::size_t>(
          std::min_element(ids.begin(), ids.end()) - ids.begin());
      std::rotate(ids.begin(), ids.begin() + static_cast<std::ptrdiff_t>(k0), ids.end());
      if (ids.size() > 2 && ids.back() < ids[1]) std::reverse(ids.begin() + 1, ids.end());
      for (std::uint32_t c : ids) out.ring.push_back(c);
      out.bounded.push_back(1);
      for (int j = 0; j < 6; ++j) out.rays.push_back(0.0);
    } else {
      const Dt::Cell_handle before = around[start];
      std::size_t j = (start + 1) % m;
      const Dt::Cell_handle first = around[j];
      Dt::Cell_handle last = first;
      while (!dt.is_infinite(around[j])) {
        ids.push_back(around[j]->info().finite);
        last = around[j];
        j = (j + 1) % m;
      }
      double n0[3], n1[3];
      hull_normal(first, before, n0);
      hull_normal(last, around[j], n1);
      const bool turn = ids.front() != ids.back()
                            ? ids.front() > ids.back()
                            : std::lexicographical_compare(n1, n1 + 3, n0, n0 + 3);
      if (turn) {
        std::reverse(ids.begin(), ids.end());
        for (int k = 0; k < 3; ++k) std::swap(n0[k], n1[k]);
      }
      for (std::uint32_t c : ids) out.ring.push_back(c);
      out.bounded.push_back(0);
      for (double v : n0) out.rays.push_back(v);
      for (double v : n1) out.rays.push_back(v);
    }
    out.ring_start.push_back(static_cast<std::uint32_t>(out.ring.size()));
  }
  return out;
}

}  // namespace cgal
}  // namespace overmend

// AABB trees over Segment_3 and Triangle_3 (both in this file: they share the traversal code).
#include "cgal_aabb.h"

#include <CGAL/AABB_segment_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Simple_cartesian.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>
#include <vector>

#include "overmend/src/kernels/cgal/aabb.rs.h"

#if defined(CGAL_NDEBUG) || defined(CGAL_NO_PRECONDITIONS)
#error "overmend relies on CGAL preconditions throwing instead of undefined behaviour"
#endif

namespace overmend {
namespace cgal {
// Not in an anonymous namespace: the public Impl classes below derive from it.
namespace detail {

using K = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point3 = K::Point_3;
// The triangle trees (3D wall and outer-shell distances) use plain double arithmetic, as
// CGAL's AABB manual advises for distance queries: the filtered predicates of Epick only
// decide which boxes a query visits, never the closest point's coordinates (constructions
// are inexact in both), and cost 15 % of the queries' time. The 2D segment trees keep Epick,
// whose outputs are pinned byte for byte.
using KS = CGAL::Simple_cartesian<double>;

template <class Kernel, class Datum, class Primitive>
struct TreeImpl {
  using Point3 = typename Kernel::Point_3;
  using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;
  // The primitives refer into `data` by iterator, so it must not move after the tree is built.
  std::vector<Datum> data;
  Tree tree;

  explicit TreeImpl(std::vector<Datum> d) : data(std::move(d)) {
    tree.insert(data.cbegin(), data.cend());
    tree.build();
    // Built now rather than lazily on the first query, so that queries never mutate the tree.
    tree.accelerate_distance_queries();
  }

  using Hint = typename Tree::Point_and_primitive_id;

  bool empty() const { return tree.empty(); }

  // The queries in order, `query1(p, hint)` answering one from a first bound.
  template <class Query1>
  void closest_with(rust::Slice<const double> q, rust::Slice<double> points,
                    rust::Slice<std::uint32_t> primitives, rust::Slice<double> distances,
                    const Query1 &query1) const {
    const std::size_t m = q.size() / 3;
    if (points.size() != 3 * m || primitives.size() != m || distances.size() != m)
      throw std::invalid_argument("closest: output slices do not match the queries");
    // CGAL's own closest_point_and_primitive(p) checks this before its kd-tree's best_hint,
    // which on an empty tree fails an internal assertion instead.
    if (m > 0) CGAL_precondition(!empty());
    Point3 prev(0.0, 0.0, 0.0);
    // Never read before the first query sets it (`near` is false then).
    Hint hint(prev, data.cbegin());
    double prev_d2 = -1.0;
    for (std::size_t i = 0; i < m; ++i) {
      const Point3 p(q[3 * i], q[3 * i + 1], q[3 * i + 2]);
      // Spatially coherent queries: the previous answer is a good first bound (2x faster).
      // A far one is a bad bound (CGAL then visits most of the tree: 15-46x slower in random
      // order, BENCHMARKS.md), so it is used only when it is at most twice the previous
      // distance away; otherwise CGAL's own kd-tree picks the first bound.
      const bool near = prev_d2 >= 0.0 && CGAL::squared_distance(p, prev) <= prev_d2;
      hint = query1(p, near ? hint : tree.best_hint(p));
      prev = p;
      prev_d2 = CGAL::squared_distance(p, hint.first);
      const Point3 &c = hint.first;
      points[3 * i] = c.x();
      points[3 * i + 1] = c.y();
      points[3 * i + 2] = c.z();
      primitives[i] = static_cast<std::uint32_t>(hint.second - data.cbegin());
      distances[i] = std::sqrt(CGAL::squared_distance(p, c));
    }
  }

  // CGAL's own closest-point traversal.
  void closest(rust::Slice<const double> q, rust::Slice<double> points,
               rust::Slice<std::uint32_t> primitives, rust::Slice<double> distances) const {
    closest_with(q, points, primitives, distances, [this](const Point3 &p, const Hint &h) {
      return tree.closest_point_and_primitive(p, h);
    });
  }
};

// What rules a triangle out of a closest-point query before CGAL projects onto it: the
// distance to any point of the triangle is at least the distance to its plane, and at
// least the distance to its centroid minus its radius about the centroid.
struct TriangleBound {
  double n[3];  // unit normal
  double a[3];  // first vertex
  double c[3];  // centroid
  double r;     // largest vertex distance from the centroid
  bool plane;   // the plane bound holds (not a near-degenerate triangle)
};

// CGAL's Projection_traits (AABB_traversal_traits.h, CGAL 5.5) with one change: a triangle
// farther from the query than the current closest point by a margin is skipped instead of
// projected. CGAL would project it, find the projection farther than its bound and keep the
// bound, so the traversal's state, the boxes it visits and the answer are CGAL's exactly.
// The margin (1e-9 of the coordinates' magnitude) is far beyond the round-off of the bounds
// and of CGAL's projection (both a few ulps of the coordinates for a triangle whose area is
// not tiny against its longest edge squared; others are never skipped).
template <class AABBTraits>
class PrunedProjection {
  using Point = typename AABBTraits::Point_3;
  using Primitive = typename AABBTraits::Primitive;
  using Id = typename Primitive::Id;
  using Node = ::CGAL::AABB_node<AABBTraits>;

 public:
  PrunedProjection(const Point &query, const typename AABBTraits::Point_and_primitive_id &hint,
                   const AABBTraits &traits, const TriangleBound *bounds, Id first,
                   double coord_scale)
      : m_closest_point(hint.first),
        m_closest_primitive(hint.second),
        m_traits(traits),
        m_bounds(bounds),
        m_first(first) {
    const double sq = (std::max)({std::abs(query.x()), std::abs(query.y()), std::abs(query.z())});
    m_margin = 1e-9 * (coord_scale + sq);
    m_q[0] = query.x();
    m_q[1] = query.y();
    m_q[2] = query.z();
    set_reach(query);
  }

  constexpr bool go_further() const { return true; }

  void intersection(const Point &query, const Primitive &primitive) {
    const TriangleBound &b = m_bounds[primitive.id() - m_first];
    if (b.plane) {
      const double d = b.n[0] * (m_q[0] - b.a[0]) + b.n[1] * (m_q[1] - b.a[1]) +
                       b.n[2] * (m_q[2] - b.a[2]);
      if (std::abs(d) > m_reach) return;
      const double e[3] = {m_q[0] - b.c[0], m_q[1] - b.c[1], m_q[2] - b.c[2]};
      const double far = m_reach + b.r;
      if (e[0] * e[0] + e[1] * e[1] + e[2] * e[2] > far * far) return;
    }
    Point new_closest_point =
        m_traits.closest_point_object()(query, primitive, m_closest_point);
    if (!m_traits.equal_3_object()(new_closest_point, m_closest_point)) {
      m_closest_primitive = primitive.id();
      m_closest_point = new_closest_point;
      set_reach(query);
    }
  }

  // CGAL's test (Compare_distance of AABB_traits, for a kernel without static filters:
  // do_intersect_sphere_box_3 of Iso_cuboid_3_Sphere_3_do_intersect.h) with the same
  // operations in the same order, on the squared radius kept instead of recomputed per box.
  bool do_intersect(const Point &, const Node &node) const {
    const CGAL::Bbox_3 &b = node.bbox();
    double distance = 0.0;
    for (int a = 0; a < 3; ++a) {
      double d;
      if (m_q[a] < b.min(a))
        d = b.min(a) - m_q[a];
      else if (m_q[a] > b.max(a))
        d = m_q[a] - b.max(a);
      else
        continue;
      d = d * d;
      if (a < 2 && d > m_sq) return false;
      distance += d;
    }
    return distance <= m_sq;
  }

  typename AABBTraits::Point_and_primitive_id closest_point_and_primitive() const {
    return {m_closest_point, m_closest_primitive};
  }

 private:
  void set_reach(const Point &query) {
    m_sq = CGAL::squared_distance(query, m_closest_point);
    m_reach = std::sqrt(m_sq) * (1.0 + 1e-12) + m_margin;
  }

  Point m_closest_point;
  Id m_closest_primitive;
  const AABBTraits &m_traits;
  const TriangleBound *m_bounds;
  Id m_first;
  double m_q[3];
  double m_margin = 0.0;
  double m_sq = 0.0;
  double m_reach = 0.0;
};

using SegmentPrimitive =
    CGAL::AABB_segment_primitive<K, std::vector<K::Segment_3>::const_iterator>;
using TrianglePrimitive =
    CGAL::AABB_triangle_primitive<KS, std::vector<KS::Triangle_3>::const_iterator>;

}  // namespace detail

using detail::K;
using detail::Point3;

struct SegmentTree::Impl : detail::TreeImpl<K, K::Segment_3, detail::SegmentPrimitive> {
  using TreeImpl::TreeImpl;
};
struct TriangleTree::Impl
    : detail::TreeImpl<detail::KS, detail::KS::Triangle_3, detail::TrianglePrimitive> {
  std::vector<detail::TriangleBound> bounds;
  double coord_scale = 0.0;

  explicit Impl(std::vector<detail::KS::Triangle_3> d) : TreeImpl(std::move(d)) {
    bounds.reserve(data.size());
    for (const auto &t : data) {
      detail::TriangleBound b{};
      double v[3][3];
      for (int k = 0; k < 3; ++k) {
        v[k][0] = t[k].x();
        v[k][1] = t[k].y();
        v[k][2] = t[k].z();
        for (int j = 0; j < 3; ++j) coord_scale = (std::max)(coord_scale, std::abs(v[k][j]));
      }
      double u[3], w[3], longest = 0.0;
      for (int j = 0; j < 3; ++j) {
        u[j] = v[1][j] - v[0][j];
        w[j] = v[2][j] - v[0][j];
        b.a[j] = v[0][j];
        b.c[j] = (v[0][j] + v[1][j] + v[2][j]) / 3.0;
      }
      for (int k = 0; k < 3; ++k) {
        double e2 = 0.0, c2 = 0.0;
        for (int j = 0; j < 3; ++j) {
          const double e = v[(k + 1) % 3][j] - v[k][j], c = v[k][j] - b.c[j];
          e2 += e * e;
          c2 += c * c;
        }
        longest = (std::max)(longest, e2);
        b.r = (std::max)(b.r, std::sqrt(c2));
      }
      b.r *= 1.0 + 1e-12;
      const double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                           u[0] * w[1] - u[1] * w[0]};
      const double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
      // Twice the area against the longest edge squared: a thin or flat triangle's normal
      // (and CGAL's projection onto its plane) carries more than round-off; never skip it.
      b.plane = len >= 1e-3 * longest && len > 0.0;
      for (int j = 0; j < 3; ++j) b.n[j] = b.plane ? n[j] / len : 0.0;
      bounds.push_back(b);
    }
  }

  // CGAL's closest-point traversal with the triangles that cannot be closer skipped
  // (PrunedProjection): the same answers, bit for bit.
  void closest(rust::Slice<const double> q, rust::Slice<double> points,
               rust::Slice<std::uint32_t> primitives, rust::Slice<double> distances) const {
    using Traits = Tree::AABB_traits;
    // CGAL's closest_point_and_primitive checks this; a bare traversal would not.
    if (!q.empty()) CGAL_precondition(!tree.empty());
    closest_with(q, points, primitives, distances, [this](const Point3 &p, const Hint &h) {
      detail::PrunedProjection<Traits> t(p, h, tree.traits(), bounds.data(), data.cbegin(),
                                         coord_scale);
      tree.traversal(p, t);
      return t.closest_point_and_primitive();
    });
  }

  void closest_plain(rust::Slice<const double> q, rust::Slice<double> points,
                     rust::Slice<std::uint32_t> primitives, rust::Slice<double> distances) const {
    TreeImpl::closest(q, points, primitives, distances);
  }
};

SegmentTree::SegmentTree(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SegmentTree::~SegmentTree() = default;
std::size_t SegmentTree::size() const { return impl_->data.size(); }
void SegmentTree::closest(rust::Slice<const double> queries, rust::Slice<double> points,
                          rust::Slice<std::uint32_t> primitives,
                          rust::Slice<double> distances) const {
  impl_->closest(queries, points, primitives, distances);
}

TriangleTree::TriangleTree(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TriangleTree::~TriangleTree() = default;
std::size_t TriangleTree::size() const { return impl_->data.size(); }
void TriangleTree::closest(rust::Slice<const double> queries, rust::Slice<double> points,
                           rust::Slice<std::uint32_t> primitives,
                           rust::Slice<double> distances) const {
  impl_->closest(queries, points, primitives, distances);
}
void TriangleTree::closest_plain(rust::Slice<const double> queries, rust::Slice<double> points,
                                 rust::Slice<std::uint32_t> primitives,
                                 rust::Slice<double> distances) const {
  impl_->closest_plain(queries, points, primitives, distances);
}

std::unique_ptr<SegmentTree> segment_tree_new(rust::Slice<const double> xy,
                                              rust::Slice<const std::uint32_t> seg) {
  std::vector<K::Segment_3> data;
  data.reserve(seg.size() / 2);
  auto p = [&](std::uint32_t i) { return Point3(xy[2 * i], xy[2 * i + 1], 0.0); };
  for (std::size_t k = 0; k + 1 < seg.size(); k += 2) data.emplace_back(p(seg[k]), p(seg[k + 1]));
  return std::make_unique<SegmentTree>(std::make_unique<SegmentTree::Impl>(std::move(data)));
}

std::unique_ptr<TriangleTree> triangle_tree_new(rust::Slice<const double> xyz,
                                                rust::Slice<const std::uint32_t> tri) {
  std::vector<detail::KS::Triangle_3> data;
  data.reserve(tri.size() / 3);
  auto p = [&](std::uint32_t i) {
    return detail::KS::Point_3(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
  };
  for (std::size_t k = 0; k + 2 < tri.size(); k += 3)
    data.emplace_back(p(tri[k]), p(tri[k + 1]), p(tri[k + 2]));
  return std::make_unique<TriangleTree>(std::make_unique<TriangleTree::Impl>(std::move(data)));
}

}  // namespace cgal
}  // namespace overmend

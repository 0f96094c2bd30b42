// AABB trees over Segment_3 and Triangle_3 (both in this file: they share the traversal code).
#include "cgal_aabb.h"

#include <CGAL/AABB_segment_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Simple_cartesian.h>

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

  void closest(rust::Slice<const double> q, rust::Slice<double> points,
               rust::Slice<std::uint32_t> primitives, rust::Slice<double> distances) const {
    const std::size_t m = q.size() / 3;
    if (points.size() != 3 * m || primitives.size() != m || distances.size() != m)
      throw std::invalid_argument("closest: output slices do not match the queries");
    typename Tree::Point_and_primitive_id hint;
    Point3 prev(0.0, 0.0, 0.0);
    double prev_d2 = -1.0;
    for (std::size_t i = 0; i < m; ++i) {
      const Point3 p(q[3 * i], q[3 * i + 1], q[3 * i + 2]);
      // Spatially coherent queries: the previous answer is a good first bound (2x faster).
      // A far one is a bad bound (CGAL then visits most of the tree: 15-46x slower in random
      // order, BENCHMARKS.md), so it is used only when it is at most twice the previous
      // distance away; otherwise CGAL's own kd-tree picks the first bound.
      const bool near = prev_d2 >= 0.0 && CGAL::squared_distance(p, prev) <= prev_d2;
      hint = near ? tree.closest_point_and_primitive(p, hint)
                  : tree.closest_point_and_primitive(p);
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
  using TreeImpl::TreeImpl;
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

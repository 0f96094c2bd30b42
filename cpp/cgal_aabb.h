// Closest-primitive search (CGAL AABB_tree, Epick) over segments (2D, lifted to z = 0) and
// triangles (3D). The trees are hidden behind pimpl so the bridge's generated code never
// compiles CGAL.
#pragma once
#include "overmend_trycatch.h"  // must come first: replaces cxx's exception catcher

#include <cstddef>
#include <cstdint>
#include <memory>

#include "rust/cxx.h"

namespace overmend {
namespace cgal {

// Queries are const and thread-safe: the tree and its distance-query KD-tree are built in the
// constructor, after which CGAL only reads them.
class SegmentTree {
 public:
  struct Impl;
  explicit SegmentTree(std::unique_ptr<Impl> impl);
  ~SegmentTree();
  std::size_t size() const;
  // queries: xyz; points: xyz out; primitives and distances: one per query.
  void closest(rust::Slice<const double> queries, rust::Slice<double> points,
               rust::Slice<std::uint32_t> primitives, rust::Slice<double> distances) const;

 private:
  std::unique_ptr<Impl> impl_;
};

class TriangleTree {
 public:
  struct Impl;
  explicit TriangleTree(std::unique_ptr<Impl> impl);
  ~TriangleTree();
  std::size_t size() const;
  // Skips the triangles that cannot be closer before CGAL projects onto them; the answers
  // are CGAL's plain traversal's (closest_plain), bit for bit.
  void closest(rust::Slice<const double> queries, rust::Slice<double> points,
               rust::Slice<std::uint32_t> primitives, rust::Slice<double> distances) const;
  void closest_plain(rust::Slice<const double> queries, rust::Slice<double> points,
                     rust::Slice<std::uint32_t> primitives, rust::Slice<double> distances) const;

 private:
  std::unique_ptr<Impl> impl_;
};

// points: xy (segments) or xyz (triangles); index lists validated by the caller.
std::unique_ptr<SegmentTree> segment_tree_new(rust::Slice<const double> points,
                                              rust::Slice<const std::uint32_t> segments);
std::unique_ptr<TriangleTree> triangle_tree_new(rust::Slice<const double> points,
                                                rust::Slice<const std::uint32_t> triangles);

}  // namespace cgal
}  // namespace overmend

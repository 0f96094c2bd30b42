// TetGen 1.5 behind flat arrays; see tetgen_shim.h and src/kernels/tetgen/mod.rs.
#include "tetgen_shim.h"

#include "overmend/src/kernels/tetgen/mod.rs.h"

#include <tetgen.h>

#include <cstddef>
#include <vector>

namespace overmend {
namespace tetgen {

namespace {

// Lengths were checked in Rust; a mismatch here is a bridge bug, reported as TetGen's
// "invalid input" code rather than read out of bounds.
void require(bool ok) {
  if (!ok) throw 10;
}

// Fills `in` so that its destructor can free whatever was allocated even if a later
// allocation throws: every count is set only once its array is allocated and initialised.
void fill_input(tetgenio &in, rust::Slice<const double> points,
                rust::Slice<const int> facet_polygon_counts,
                rust::Slice<const int> polygon_sizes,
                rust::Slice<const int> polygon_vertices,
                rust::Slice<const int> facet_hole_counts,
                rust::Slice<const double> facet_holes,
                rust::Slice<const int> facet_markers, rust::Slice<const double> holes,
                rust::Slice<const double> regions, rust::Slice<const double> point_sizes) {
  const std::size_t nf = facet_markers.size();
  require(points.size() % 3 == 0 && holes.size() % 3 == 0 && regions.size() % 5 == 0);
  require(facet_polygon_counts.size() == nf && facet_hole_counts.size() == nf);

  in.firstnumber = 0;
  in.pointlist = new REAL[points.size()];
  for (std::size_t i = 0; i < points.size(); ++i) in.pointlist[i] = points[i];
  in.numberofpoints = static_cast<int>(points.size() / 3);

  in.facetlist = new tetgenio::facet[nf];
  for (std::size_t f = 0; f < nf; ++f) tetgenio::init(&in.facetlist[f]);
  in.numberoffacets = static_cast<int>(nf);
  in.facetmarkerlist = new int[nf];
  for (std::size_t f = 0; f < nf; ++f) in.facetmarkerlist[f] = facet_markers[f];

  std::size_t poly = 0, vert = 0, hole = 0;
  for (std::size_t f = 0; f < nf; ++f) {
    tetgenio::facet &facet = in.facetlist[f];
    const int np = facet_polygon_counts[f];
    require(np >= 0 && poly + np <= polygon_sizes.size());
    facet.polygonlist = new tetgenio::polygon[np];
    for (int p = 0; p < np; ++p) tetgenio::init(&facet.polygonlist[p]);
    facet.numberofpolygons = np;
    for (int p = 0; p < np; ++p, ++poly) {
      const int nv = polygon_sizes[poly];
      require(nv >= 0 && vert + nv <= polygon_vertices.size());
      tetgenio::polygon &polygon = facet.polygonlist[p];
      polygon.vertexlist = new int[nv];
      for (int v = 0; v < nv; ++v) polygon.vertexlist[v] = polygon_vertices[vert++];
      polygon.numberofvertices = nv;
    }
    const int nh = facet_hole_counts[f];
    require(nh >= 0 && 3 * (hole + nh) <= facet_holes.size());
    if (nh > 0) {
      facet.holelist = new REAL[3 * nh];
      for (int k = 0; k < 3 * nh; ++k) facet.holelist[k] = facet_holes[3 * hole + k];
      facet.numberofholes = nh;
      hole += nh;
    }
  }
  require(poly == polygon_sizes.size() && vert == polygon_vertices.size() &&
          3 * hole == facet_holes.size());

  if (!holes.empty()) {
    in.holelist = new REAL[holes.size()];
    for (std::size_t i = 0; i < holes.size(); ++i) in.holelist[i] = holes[i];
    in.numberofholes = static_cast<int>(holes.size() / 3);
  }
  if (!point_sizes.empty()) {
    require(point_sizes.size() == points.size() / 3);
    in.pointmtrlist = new REAL[point_sizes.size()];
    for (std::size_t i = 0; i < point_sizes.size(); ++i) in.pointmtrlist[i] = point_sizes[i];
    in.numberofpointmtrs = 1;
  }
  if (!regions.empty()) {
    in.regionlist = new REAL[regions.size()];
    for (std::size_t i = 0; i < regions.size(); ++i) in.regionlist[i] = regions[i];
    in.numberofregions = static_cast<int>(regions.size() / 5);
  }
}

}  // namespace

TetMesh tetrahedralize(rust::Slice<const double> points,
                       rust::Slice<const int> facet_polygon_counts,
                       rust::Slice<const int> polygon_sizes,
                       rust::Slice<const int> polygon_vertices,
                       rust::Slice<const int> facet_hole_counts,
                       rust::Slice<const double> facet_holes,
                       rust::Slice<const int> facet_markers,
                       rust::Slice<const double> holes,
                       rust::Slice<const double> regions,
                       rust::Slice<const double> point_sizes, rust::Str switches) {
  tetgenio in, out;
  fill_input(in, points, facet_polygon_counts, polygon_sizes, polygon_vertices,
             facet_hole_counts, facet_holes, facet_markers, holes, regions, point_sizes);

  std::vector<char> sw(switches.begin(), switches.end());
  sw.push_back('\0');
  tetgenbehavior behavior;
  require(behavior.parse_commandline(sw.data()));
  // With `out` given, TetGen writes nothing to files.
  ::tetrahedralize(&behavior, &in, &out);

  TetMesh mesh;
  require(out.firstnumber == 0 && out.numberofcorners == 4);
  const std::size_t np = static_cast<std::size_t>(out.numberofpoints);
  mesh.points.reserve(3 * np);
  for (std::size_t i = 0; i < 3 * np; ++i) mesh.points.push_back(out.pointlist[i]);

  const std::size_t nt = static_cast<std::size_t>(out.numberoftetrahedra);
  mesh.tetrahedra.reserve(4 * nt);
  for (std::size_t i = 0; i < 4 * nt; ++i) mesh.tetrahedra.push_back(out.tetrahedronlist[i]);

  const int na = out.numberoftetrahedronattributes;
  mesh.attributes_per_tet = na;
  if (na > 0) {
    mesh.attributes.reserve(na * nt);
    for (std::size_t i = 0; i < na * nt; ++i)
      mesh.attributes.push_back(out.tetrahedronattributelist[i]);
  }

  const std::size_t nb = static_cast<std::size_t>(out.numberoftrifaces);
  mesh.triangles.reserve(3 * nb);
  for (std::size_t i = 0; i < 3 * nb; ++i) mesh.triangles.push_back(out.trifacelist[i]);
  if (out.trifacemarkerlist != nullptr) {
    mesh.triangle_markers.reserve(nb);
    for (std::size_t i = 0; i < nb; ++i) mesh.triangle_markers.push_back(out.trifacemarkerlist[i]);
  }
  return mesh;
}

}  // namespace tetgen
}  // namespace overmend

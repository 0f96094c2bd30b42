//! Delaunay triangulation and Voronoi dual in 2D on spade's `DelaunayTriangulation`.

use glam::DVec2;
use spade::handles::FixedVertexHandle;
use spade::{DelaunayTriangulation, Point2, Triangulation};

use super::exact::circumcentre;
use super::{check_triangulation_points, dedup, spade_error, to_spade};
use crate::error::KernelError;
use crate::kernels::{Delaunay2Output, KernelResult, VoronoiEdge};

pub(super) fn delaunay(points: &[DVec2]) -> KernelResult<Delaunay2Output> {
    check_triangulation_points(points)?;
    let d = dedup(points);
    let vertex_of: Vec<u32> = d.rank.iter().map(|&r| d.first[r as usize]).collect();
    // Stable bulk loading keeps the unique points' order: handle k is unique point k.
    let dt: DelaunayTriangulation<Point2<f64>> =
        DelaunayTriangulation::bulk_load_stable(d.unique.iter().map(|&p| to_spade(p)).collect())
            .map_err(|e| spade_error("delaunay2", e))?;
    if dt.num_vertices() != d.unique.len() {
        return Err(KernelError::InvalidInput(format!(
            "delaunay2: spade kept {} of {} distinct points",
            dt.num_vertices(),
            d.unique.len()
        )));
    }
    let id = |v: FixedVertexHandle| d.first[v.index()];
    let pos = |v: FixedVertexHandle| d.unique[v.index()];

    let mut out = Delaunay2Output {
        vertex_of,
        ..Default::default()
    };
    let planar = !dt.all_vertices_on_line();
    // Circumcentre of each inner face, by face index.
    let mut centre = vec![DVec2::NAN; dt.num_all_faces()];
    if planar {
        out.triangles.reserve(dt.num_inner_faces());
        for f in dt.inner_faces() {
            let v = f.vertices().map(|v| v.fix());
            out.triangles.push(v.map(id));
            let [a, b, c] = v.map(pos);
            centre[f.fix().index()] = circumcentre(a, b, c).ok_or_else(|| KernelError::Native {
                op: "delaunay2",
                msg: format!("spade returned the collinear triangle {:?}", v.map(id)),
            })?;
        }
    }

    out.edges.reserve(dt.num_undirected_edges());
    out.voronoi.reserve(dt.num_undirected_edges());
    for e in dt.undirected_edges() {
        let de = e.as_directed();
        let (va, vb) = (de.from().fix(), de.to().fix());
        let (a, b) = (id(va).min(id(vb)), id(va).max(id(vb)));
        out.edges.push([a, b]);
        let (p, q) = (points[a as usize], points[b as usize]);
        if !planar {
            // All points collinear: the dual is the perpendicular bisector.
            out.voronoi.push(VoronoiEdge::Line {
                point: 0.5 * (p + q),
                direction: (q - p).perp(),
            });
            continue;
        }
        let (fl, fr) = (de.face().as_inner(), de.rev().face().as_inner());
        match (fl, fr) {
            (Some(l), Some(r)) => out.voronoi.push(VoronoiEdge::Segment(
                centre[l.fix().index()],
                centre[r.fix().index()],
            )),
            (Some(f), None) | (None, Some(f)) => {
                // The hull edge with its finite face on the left runs from `s` to `t`; its
                // outward direction is the right-hand normal.
                let inner = if fl.is_some() { de } else { de.rev() };
                let (s, t) = (pos(inner.from().fix()), pos(inner.to().fix()));
                let d = t - s;
                out.voronoi.push(VoronoiEdge::Ray {
                    origin: centre[f.fix().index()],
                    direction: DVec2::new(d.y, -d.x),
                });
            }
            (None, None) => {
                return Err(KernelError::Native {
                    op: "delaunay2",
                    msg: "spade returned an edge without faces in a planar triangulation".into(),
                })
            }
        }
    }
    Ok(out)
}

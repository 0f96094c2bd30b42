//! Delaunay triangulation and Voronoi dual in 2D (CGAL `Delaunay_triangulation_2`).

use glam::DVec2;

use super::{check_finite_2d, decode};
use crate::error::KernelError;
use crate::kernels::{Delaunay2Output, KernelResult, VoronoiEdge};

#[cxx::bridge(namespace = "overmend::cgal")]
mod ffi {
    struct Delaunay2Result {
        triangles: Vec<u32>,
        edges: Vec<u32>,
        /// Per edge: 0 segment (p, q), 1 ray (origin, direction), 2 line (point, direction).
        voronoi_kind: Vec<u8>,
        /// Four numbers per edge, as `voronoi_kind` says.
        voronoi: Vec<f64>,
        vertex_of: Vec<u32>,
    }

    unsafe extern "C++" {
        include!("cgal_delaunay2.h");

        fn delaunay2(points: &[f64]) -> Result<Delaunay2Result>;
    }
}

pub(super) fn delaunay(points: &[DVec2]) -> KernelResult<Delaunay2Output> {
    if points.len() >= u32::MAX as usize {
        return Err(KernelError::InvalidInput(format!(
            "{} points exceed the 32-bit index range",
            points.len()
        )));
    }
    check_finite_2d(points)?;
    let xy: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y]).collect();
    let res = ffi::delaunay2(&xy).map_err(decode("delaunay2"))?;
    let voronoi = res
        .voronoi_kind
        .iter()
        .zip(res.voronoi.chunks_exact(4))
        .map(|(kind, v)| {
            let (p, q) = (DVec2::new(v[0], v[1]), DVec2::new(v[2], v[3]));
            match kind {
                0 => Ok(VoronoiEdge::Segment(p, q)),
                1 => Ok(VoronoiEdge::Ray {
                    origin: p,
                    direction: q,
                }),
                2 => Ok(VoronoiEdge::Line {
                    point: p,
                    direction: q,
                }),
                k => Err(KernelError::Cgal {
                    op: "delaunay2",
                    msg: format!("unknown Voronoi edge kind {k} from the shim"),
                }),
            }
        })
        .collect::<KernelResult<Vec<_>>>()?;
    Ok(Delaunay2Output {
        triangles: res
            .triangles
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect(),
        edges: res.edges.chunks_exact(2).map(|e| [e[0], e[1]]).collect(),
        voronoi,
        vertex_of: res.vertex_of,
    }
    .canonical())
}

/// [`delaunay`] without the input checks (tests provoke CGAL's own exceptions with it).
pub(super) fn unchecked(points: &[DVec2]) -> KernelResult<usize> {
    let xy: Vec<f64> = points.iter().flat_map(|p| [p.x, p.y]).collect();
    let res = ffi::delaunay2(&xy).map_err(decode("delaunay2"))?;
    Ok(res.triangles.len() / 3)
}

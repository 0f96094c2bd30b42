//! Delaunay triangulation and Voronoi dual in 3D (CGAL `Delaunay_triangulation_3`).

use glam::DVec3;

use super::{check_finite_3d, decode};
use crate::error::KernelError;
use crate::kernels::input::check_count;
use crate::kernels::{Delaunay3Output, KernelResult, VoronoiFacet3};

#[cxx::bridge(namespace = "overmend::cgal")]
mod ffi {
    struct Delaunay3Result {
        /// 3 when the points span space; 2, 1, 0 (no cells) when they are coplanar, ...
        dimension: i32,
        /// Four vertex ids per finite cell, positively oriented.
        tetrahedra: Vec<u32>,
        /// Circumcentre of each finite cell, xyz.
        centres: Vec<f64>,
        edges: Vec<u32>,
        /// Edge k's ring of finite cells is `ring[ring_start[k]..ring_start[k + 1]]`.
        ring_start: Vec<u32>,
        ring: Vec<u32>,
        /// Per edge: 1 when no infinite cell is incident.
        bounded: Vec<u8>,
        /// Per edge, six numbers: the outward normals (not normalised) of the two hull facets
        /// at an unbounded edge, for the rays from the first and the last ring centre.
        rays: Vec<f64>,
        vertex_of: Vec<u32>,
    }

    unsafe extern "C++" {
        include!("cgal_delaunay3.h");

        fn delaunay3(points: &[f64]) -> Result<Delaunay3Result>;
    }
}

fn shim_error(msg: String) -> KernelError {
    KernelError::Cgal {
        op: "delaunay3",
        msg,
    }
}

pub(super) fn delaunay(points: &[DVec3]) -> KernelResult<Delaunay3Output> {
    check_count(points.len(), "points")?;
    check_finite_3d(points)?;
    let xyz: Vec<f64> = points.iter().flat_map(|p| p.to_array()).collect();
    let res = ffi::delaunay3(&xyz).map_err(decode("delaunay3"))?;
    let ne = res.edges.len() / 2;
    if res.ring_start.len() != ne + 1 || res.bounded.len() != ne || res.rays.len() != 6 * ne {
        return Err(shim_error(format!(
            "inconsistent output from the shim: {ne} edges, {} ring starts, {} flags, {} ray numbers",
            res.ring_start.len(),
            res.bounded.len(),
            res.rays.len()
        )));
    }
    let centres: Vec<DVec3> = res
        .centres
        .chunks_exact(3)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect();
    if let Some(k) = centres.iter().position(|c| !c.is_finite()) {
        return Err(shim_error(format!(
            "the circumcentre of cell {k} is not finite ({})",
            centres[k]
        )));
    }
    let mut voronoi = Vec::with_capacity(ne);
    for k in 0..ne {
        let (s, e) = (res.ring_start[k] as usize, res.ring_start[k + 1] as usize);
        let ring = res.ring.get(s..e).ok_or_else(|| {
            shim_error(format!("edge {k}: ring {s}..{e} out of {}", res.ring.len()))
        })?;
        let polygon = ring
            .iter()
            .map(|&c| {
                centres.get(c as usize).copied().ok_or_else(|| {
                    shim_error(format!("edge {k}: cell {c} of {} cells", centres.len()))
                })
            })
            .collect::<KernelResult<Vec<_>>>()?;
        let r = &res.rays[6 * k..6 * k + 6];
        let bounded = res.bounded[k] != 0;
        voronoi.push(VoronoiFacet3 {
            polygon,
            bounded,
            rays: if bounded || res.dimension < 3 {
                None
            } else {
                Some([
                    DVec3::new(r[0], r[1], r[2]).normalize_or_zero(),
                    DVec3::new(r[3], r[4], r[5]).normalize_or_zero(),
                ])
            },
        });
    }
    Ok(Delaunay3Output {
        tetrahedra: res
            .tetrahedra
            .chunks_exact(4)
            .map(|t| [t[0], t[1], t[2], t[3]])
            .collect(),
        edges: res.edges.chunks_exact(2).map(|e| [e[0], e[1]]).collect(),
        voronoi,
        vertex_of: res.vertex_of,
    })
}

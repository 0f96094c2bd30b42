//! `overmend selftest`: runs every kernel of every backend built into this binary on a small
//! problem with a known answer, so a cluster administrator can tell after `apt install`
//! that the CGAL code, the shared libraries (libgmp, libtet) and the native kernels work on
//! that machine, before a job fails on them.

use glam::{DVec2, DVec3};

use crate::kernels::{Backend, Cdt2Input, CrossingPolicy, Facet, Plc, Refinement};

/// The outcome of one kernel check.
#[derive(Debug, Clone)]
pub struct Check {
    pub kernel: &'static str,
    pub backend: &'static str,
    /// What was measured, or what went wrong.
    pub result: Result<String, String>,
}

fn tri_area(p: &[DVec2], t: &[u32; 3]) -> f64 {
    let [a, b, c] = t.map(|i| p[i as usize]);
    0.5 * (b - a).perp_dot(c - a)
}

/// Exact answers are checked to 1e-12: every problem is a unit square or cube.
fn close(what: &str, got: f64, want: f64) -> Result<(), String> {
    if (got - want).abs() <= 1e-12 * want.abs().max(1.0) {
        Ok(())
    } else {
        Err(format!("{what} is {got}, expected {want}"))
    }
}

fn cdt(backend: Backend) -> Result<String, String> {
    let k = backend
        .constrained_triangulator()
        .map_err(|e| e.to_string())?;
    let points = [
        DVec2::new(0.0, 0.0),
        DVec2::new(1.0, 0.0),
        DVec2::new(1.0, 1.0),
        DVec2::new(0.0, 1.0),
    ];
    let segments = [[0, 1], [1, 2], [2, 3], [3, 0]];
    let out = k
        .triangulate(&Cdt2Input {
            points: &points,
            segments: &segments,
            crossing: CrossingPolicy::Reject,
            inside_only: true,
            refinement: Some(Refinement {
                min_angle_deg: 25.0,
                max_edge: 0.1,
            }),
        })
        .map_err(|e| e.to_string())?;
    let area: f64 = out.triangles.iter().map(|t| tri_area(&out.points, t)).sum();
    close("refined unit square: area", area, 1.0)?;
    if out
        .triangles
        .iter()
        .any(|t| tri_area(&out.points, t) <= 0.0)
    {
        return Err("refined unit square: a triangle is not counter-clockwise".into());
    }
    Ok(format!(
        "refined unit square: {} triangles, area 1",
        out.triangles.len()
    ))
}

fn delaunay(backend: Backend) -> Result<String, String> {
    let k = backend.delaunay2().map_err(|e| e.to_string())?;
    // A quadrilateral (no four points co-circular) and one point inside: 4 triangles
    // (2n - 2 - h with n = 5, h = 4) covering its area, 1.05.
    let points = [
        DVec2::new(0.0, 0.0),
        DVec2::new(1.0, 0.0),
        DVec2::new(1.1, 1.0),
        DVec2::new(0.0, 1.0),
        DVec2::new(0.5, 0.4),
    ];
    let out = k.delaunay(&points).map_err(|e| e.to_string())?;
    if out.triangles.len() != 4 {
        return Err(format!(
            "5 points: {} triangles, expected 4",
            out.triangles.len()
        ));
    }
    let area: f64 = out
        .triangles
        .iter()
        .map(|t| tri_area(&points, t).abs())
        .sum();
    close("5 points: area", area, 1.05)?;
    Ok(format!(
        "5 points: 4 triangles, {} Voronoi edges",
        out.voronoi.len()
    ))
}

fn delaunay3(backend: Backend) -> Result<String, String> {
    let k = backend.delaunay3().map_err(|e| e.to_string())?;
    // The unit cube's corners and its centre: the centre joined to two triangles per face,
    // 12 positive tetrahedra of volume 1 in all, 26 edges (12 sides, 6 face diagonals, 8 to
    // the centre), every Voronoi vertex equidistant from its edge's ends.
    let mut points: Vec<DVec3> = (0..8)
        .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
        .collect();
    points.push(DVec3::splat(0.5));
    let out = k.delaunay3(&points).map_err(|e| e.to_string())?;
    if out.tetrahedra.len() != 12 || out.edges.len() != 26 {
        return Err(format!(
            "cube + centre: {} tetrahedra and {} edges, expected 12 and 26",
            out.tetrahedra.len(),
            out.edges.len()
        ));
    }
    let vol = |t: &[u32; 4]| {
        let [a, b, c, d] = t.map(|i| points[i as usize]);
        crate::mesh::tet_signed_volume(a, b, c, d)
    };
    if out.tetrahedra.iter().any(|t| vol(t) <= 0.0) {
        return Err("cube + centre: a tetrahedron is not positively oriented".into());
    }
    close(
        "cube + centre: volume",
        out.tetrahedra.iter().map(vol).sum(),
        1.0,
    )?;
    for (e, f) in out.edges.iter().zip(&out.voronoi) {
        let (a, b) = (points[e[0] as usize], points[e[1] as usize]);
        for v in &f.polygon {
            close(
                "cube + centre: Voronoi vertex distance",
                (*v - a).length(),
                (*v - b).length(),
            )?;
        }
    }
    Ok("cube + centre: 12 tetrahedra, volume 1, 26 Voronoi facets".into())
}

fn closest(backend: Backend) -> Result<String, String> {
    let k = backend.closest_primitive().map_err(|e| e.to_string())?;
    let points = [
        DVec2::new(0.0, 0.0),
        DVec2::new(1.0, 0.0),
        DVec2::new(1.0, 1.0),
        DVec2::new(0.0, 1.0),
    ];
    let index = k
        .segments_2d(&points, &[[0, 1], [1, 2], [2, 3], [3, 0]])
        .map_err(|e| e.to_string())?;
    let queries: Vec<DVec3> = (0..=20)
        .map(|i| DVec3::new(-1.0 + 0.15 * i as f64, 0.3, 0.0))
        .collect();
    let mut out = vec![
        crate::kernels::Closest {
            point: DVec3::ZERO,
            primitive: 0,
            distance: 0.0
        };
        queries.len()
    ];
    index
        .closest(&queries, &mut out)
        .map_err(|e| e.to_string())?;
    for (q, c) in queries.iter().zip(&out) {
        let (x, y) = (q.x, q.y);
        let want = if (0.0..=1.0).contains(&x) {
            y.min(1.0 - y).min(x).min(1.0 - x)
        } else if x < 0.0 {
            -x
        } else {
            x - 1.0
        };
        close(&format!("distance from ({x}, {y})"), c.distance, want)?;
    }
    Ok(format!(
        "{} queries on the unit square's sides, exact",
        queries.len()
    ))
}

fn tetgen(backend: Backend) -> Result<String, String> {
    let k = backend.plc_tetrahedralizer().map_err(|e| e.to_string())?;
    let points: Vec<DVec3> = (0..8)
        .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let plc = Plc {
        points: points.clone(),
        facets: quads
            .iter()
            .enumerate()
            .map(|(m, q)| Facet {
                polygons: vec![q.to_vec()],
                holes: vec![],
                marker: m as i32 + 1,
            })
            .collect(),
        holes: vec![],
        regions: vec![],
        point_sizes: vec![],
    };
    let out = k
        .tetrahedralize(&plc, "pq1.4a0.01")
        .map_err(|e| e.to_string())?;
    let volume: f64 = out
        .tetrahedra
        .iter()
        .map(|t| {
            let [a, b, c, d] = t.map(|i| out.points[i as usize]);
            (b - a).cross(c - a).dot(d - a) / 6.0
        })
        .sum();
    close("unit cube: volume", volume, 1.0)?;
    Ok(format!(
        "unit cube: {} tetrahedra, volume 1",
        out.tetrahedra.len()
    ))
}

/// Runs every check of every backend compiled in.
pub fn self_test() -> Vec<Check> {
    let mut backends = vec![("native", Backend::Native)];
    if cfg!(feature = "cgal") {
        backends.insert(0, ("cgal", Backend::Cgal));
    }
    let mut checks = Vec::new();
    for (name, b) in backends {
        checks.push(Check {
            kernel: "constrained Delaunay 2D + refinement",
            backend: name,
            result: cdt(b),
        });
        checks.push(Check {
            kernel: "Delaunay/Voronoi 2D",
            backend: name,
            result: delaunay(b),
        });
        checks.push(Check {
            kernel: "closest primitive",
            backend: name,
            result: closest(b),
        });
    }
    // 3D Delaunay is CGAL's alone: the native backend refuses it by design.
    if cfg!(feature = "cgal") {
        checks.push(Check {
            kernel: "Delaunay/Voronoi 3D",
            backend: "cgal",
            result: delaunay3(Backend::Cgal),
        });
    }
    if cfg!(feature = "tetgen") {
        checks.push(Check {
            kernel: "PLC tetrahedralization",
            backend: "tetgen",
            result: tetgen(Backend::default_available()),
        });
    }
    checks
}

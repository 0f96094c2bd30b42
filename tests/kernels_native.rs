//! The native kernels (spade, own BVH) on real geometry (NACA 0012, 30P30N) and seeded random
//! data, checked against exact quantities (areas, edge sets, Euler's formula) and brute force:
//! the assertions of tests/kernels_cgal.rs, run in every build (also without C++).

use overmend::kernels::native::Native;
use overmend::kernels::native::Native as K;

include!("common/kernel_checks.rs");

#[test]
fn bvh_invalid_input_and_empty_index() {
    let pts = [DVec3::ZERO, DVec3::X, DVec3::Y];
    assert!(matches!(
        Native.triangles_3d(&pts, &[[0, 1, 3]]),
        Err(KernelError::InvalidInput(m)) if m.contains("triangle 0")
    ));
    assert!(matches!(
        Native.segments_2d(&[DVec2::NAN], &[]),
        Err(KernelError::InvalidInput(_))
    ));
    let index = Native.triangles_3d(&pts, &[[0, 1, 2]]).unwrap();
    let mut out = [Closest {
        point: DVec3::ZERO,
        primitive: 0,
        distance: 0.0,
    }];
    assert!(matches!(
        index.closest(&[DVec3::ZERO, DVec3::ONE], &mut out),
        Err(KernelError::InvalidInput(_))
    ));
    assert!(matches!(
        index.closest(&[DVec3::new(f64::NAN, 0.0, 0.0)], &mut out),
        Err(KernelError::InvalidInput(_))
    ));

    // Querying an empty index is refused, naming what is wrong.
    let empty = Native.triangles_3d(&pts, &[]).unwrap();
    assert_eq!(empty.primitive_count(), 0);
    assert!(empty.closest(&[], &mut []).is_ok());
    match empty.closest(&[DVec3::ONE], &mut out) {
        Err(KernelError::InvalidInput(msg)) => {
            assert!(msg.contains("no primitives"), "{msg}");
        }
        other => panic!("expected InvalidInput, got {other:?}"),
    }
}

/// Pierce points along the 30P30N slat's straight wall edges are collinear up to round-off:
/// the slivers they form need the exact circumcentre fallback. Every Voronoi segment must
/// come back, its ends equidistant from both sites.
#[test]
fn delaunay_of_raw_slat_pierce_points_has_finite_circumcentres() {
    use overmend::component::{Component, PrepareOptions};
    use overmend::kernels::Backend;
    let mesh = overmend::io::read_mesh(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/30p30n/elements/30p30n_slat.msh"),
    )
    .unwrap();
    let comp =
        Component::prepare(mesh, "slat", &PrepareOptions::default(), Backend::Native).unwrap();
    let pts: Vec<DVec2> = comp.pierce.iter().map(|p| p.point).collect();
    assert!(pts.len() > 500, "{} pierce points", pts.len());
    let dt = Native.delaunay(&pts).expect("finite circumcentres");
    for (e, v) in dt.edges.iter().zip(&dt.voronoi) {
        let (a, b) = (pts[e[0] as usize], pts[e[1] as usize]);
        let ends: Vec<DVec2> = match *v {
            VoronoiEdge::Segment(p, q) => vec![p, q],
            VoronoiEdge::Ray { origin, .. } => vec![origin],
            VoronoiEdge::Line { point, .. } => vec![point],
        };
        for p in ends {
            assert!(p.is_finite(), "edge {e:?}: {v:?}");
            let (da, db) = (p.distance(a), p.distance(b));
            assert!(
                (da - db).abs() <= 1e-6 * da.max(db).max(1e-3),
                "edge {e:?}: {da} vs {db}"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The whole 2D merge on native kernels (the only kernels of a `--features native` build)

/// Merges a real case with [`Backend::Native`]: a valid mesh of one region whose area is the
/// background's domain minus every body, with a non-empty fill.
fn native_merge(background: &str, overset: &str) {
    use overmend::gapfill::ORIGIN_FILL;
    use overmend::kernels::Backend;
    use overmend::merge::{merge_two, MergeOptions};
    use overmend::mesh::{polygon_signed_area, validate, Mesh};
    let read = |rel: &str| {
        overmend::io::read_mesh(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/fixtures")
                .join(rel),
        )
        .unwrap()
    };
    let (bg, ov) = (read(background), read(overset));
    // (outer area, wall areas) from the boundary loops.
    let loop_areas = |m: &Mesh| {
        let r = validate(m);
        let a = |l: &overmend::mesh::validate::BoundaryLoop| {
            polygon_signed_area(l.points.iter().map(|&i| m.points[i].truncate())).abs()
        };
        let outer: f64 = r.loops.iter().filter(|l| l.outer).map(a).sum();
        let walls: f64 = r.loops.iter().filter(|l| !l.outer).map(a).sum();
        (outer, walls)
    };
    let ((bg_outer, bg_walls), (_, ov_walls)) = (loop_areas(&bg), loop_areas(&ov));
    let merged = merge_two(
        bg,
        ov,
        ["background", "overset"],
        &MergeOptions {
            backend: Backend::Native,
            ..MergeOptions::default()
        },
    )
    .unwrap_or_else(|e| panic!("{background}: {e}"));
    let out = merged.mesh();
    let report = validate(out);
    assert!(
        report.is_valid(),
        "{background}: {:#?}",
        &report.findings[..report.findings.len().min(5)]
    );
    assert_eq!(report.regions, 1);
    let want = bg_outer - bg_walls - ov_walls;
    let got = out.total_measure();
    assert!((got - want).abs() <= 5e-3 * want, "area {got} vs {want}");
    let origin = &out.cell_field("origin").unwrap().data;
    let fill = origin.iter().filter(|&&o| o == ORIGIN_FILL).count();
    assert_eq!(fill, merged.outcome.fill.triangles);
    assert!(fill > 0);
}

#[test]
fn merge_naca0012_on_native_kernels() {
    native_merge(
        "naca0012/naca0012_background.msh",
        "naca0012/naca0012_nearbody.msh",
    );
}

#[test]
fn merge_cylinder_on_native_kernels() {
    native_merge(
        "openfoam/cylinder/cylinder_background.vtk",
        "openfoam/cylinder/cylinder_nearbody.vtk",
    );
}

#[test]
fn no_native_tetrahedralizer_without_tetgen() {
    use overmend::kernels::Backend;
    let got = Backend::Native.plc_tetrahedralizer();
    let tetgen = cfg!(feature = "tetgen");
    // TetGen is the only PLC tetrahedralizer: both backends use it when it is compiled in.
    assert_eq!(got.is_ok(), tetgen);
    if let Err(e) = got {
        assert!(matches!(e, KernelError::Unavailable { .. }));
        assert!(e.to_string().contains("tetgen"), "{e}");
    }
}

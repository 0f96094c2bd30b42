//! The native kernels (spade, own BVH) on real geometry (NACA 0012, 30P30N) and seeded random
//! data, checked against exact quantities (areas, edge sets, Euler's formula) and brute force:
//! the assertions of tests/kernels_cgal.rs, run in every build (also without C++).

use overmend::kernels::native::Native;
use overmend::kernels::native::Native as K;

include!("common/kernel_checks.rs");

#[test]
fn empty_bvh_query_is_refused() {
    let pts = [DVec3::ZERO, DVec3::X, DVec3::Y];
    let mut out = [Closest {
        point: DVec3::ZERO,
        primitive: 0,
        distance: 0.0,
    }];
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

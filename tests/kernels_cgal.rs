//! The CGAL kernels on real geometry (NACA 0012, 30P30N) and seeded random data, checked
//! against exact quantities (areas, edge sets, Euler's formula) and brute force.
#![cfg(feature = "cgal")]

use overmend::kernels::cgal::Cgal;
use overmend::kernels::cgal::Cgal as K;

include!("common/kernel_checks.rs");

#[test]
fn aabb_invalid_input_and_cgal_precondition() {
    let pts = [DVec3::ZERO, DVec3::X, DVec3::Y];
    assert!(matches!(
        Cgal.triangles_3d(&pts, &[[0, 1, 3]]),
        Err(KernelError::InvalidInput(m)) if m.contains("triangle 0")
    ));
    assert!(matches!(
        Cgal.segments_2d(&[DVec2::NAN], &[]),
        Err(KernelError::InvalidInput(_))
    ));
    let index = Cgal.triangles_3d(&pts, &[[0, 1, 2]]).unwrap();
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

    // Querying an empty tree violates CGAL's precondition `!empty()`: the shim's exception
    // comes back as an error instead of aborting the process.
    let empty = Cgal.triangles_3d(&pts, &[]).unwrap();
    assert_eq!(empty.primitive_count(), 0);
    assert!(empty.closest(&[], &mut []).is_ok());
    match empty.closest(&[DVec3::ONE], &mut out) {
        Err(KernelError::Cgal { op, msg }) => {
            assert_eq!(op, "closest");
            assert!(
                msg.contains("precondition") && msg.contains("empty"),
                "{msg}"
            );
        }
        other => panic!("expected a CGAL error, got {other:?}"),
    }
}

/// Regression: pierce points along the 30P30N slat's straight wall edges are collinear up to
/// round-off; Epick's circumcentre asserted (`! CGAL_NTS is_zero(den)`) on the slivers they
/// form. Every Voronoi segment must now come back, its ends equidistant from both sites.
#[test]
fn delaunay_of_raw_slat_pierce_points_has_finite_circumcentres() {
    use overmend::component::{Component, PrepareOptions};
    use overmend::kernels::Backend;
    let mesh = overmend::io::read_mesh(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/30p30n/elements/30p30n_slat.msh"),
    )
    .unwrap();
    let comp = Component::prepare(mesh, "slat", &PrepareOptions::default(), Backend::Cgal).unwrap();
    let pts: Vec<DVec2> = comp.pierce.iter().map(|p| p.point).collect();
    assert!(pts.len() > 500, "{} pierce points", pts.len());
    let dt = Cgal.delaunay(&pts).expect("no CGAL assertion");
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

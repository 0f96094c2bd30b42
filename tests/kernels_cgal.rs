//! The CGAL kernels on real geometry (NACA 0012, 30P30N) and seeded random data, checked
//! against exact quantities (areas, edge sets, Euler's formula) and brute force.
#![cfg(feature = "cgal")]

use overmend::kernels::cgal::Cgal;
use overmend::kernels::cgal::Cgal as K;

include!("common/kernel_checks.rs");

#[test]
fn empty_aabb_tree_query_is_a_cgal_error_not_an_abort() {
    let pts = [DVec3::ZERO, DVec3::X, DVec3::Y];
    let mut out = [Closest {
        point: DVec3::ZERO,
        primitive: 0,
        distance: 0.0,
    }];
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

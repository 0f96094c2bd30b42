#![cfg(all(feature = "cgal", feature = "tetgen"))]
//! Every exception the C++ shims can raise comes back as a typed error, and the process lives
//! on (cpp/overmend_trycatch.h catches everything at the bridge; src/kernels/ffi_support.rs
//! decodes it).
//!
//! CGAL: through the public API the Rust side refuses what would make CGAL throw (NaN or huge
//! coordinates, indices out of range, mismatched outputs), so those throws are provoked through
//! `kernels::cgal::unchecked`, the same shims without the checks. The one CGAL precondition
//! the public API does reach (a query on an index without primitives) is tested through it.
//! Inside a merge the error names the component and the stage (`Error::KernelStage`).
//!
//! TetGen: self-intersecting facets (code 3) and invalid input; duplicate vertices are merged
//! by TetGen (no error); a flat PLC, on which libtet 1.5 aborts the process with an assert(),
//! is refused before the call. Codes 1 (out of memory) and 2 (internal error) cannot be
//! provoked safely: the first needs memory exhausted, the second a TetGen bug; 4 (tiny
//! feature) and 5 (close facets) did not trigger on the near-degenerate inputs tried here
//! (TetGen 1.5 resolves them, see `nearly_degenerate_plcs_mesh_or_fail_typed`).

use glam::{DVec2, DVec3};
use overmend::error::{exit_code, KernelError, TetGenFailure};
use overmend::kernels::cgal::unchecked;
use overmend::kernels::tetgen::TetGen;
use overmend::kernels::{Backend, Closest, Facet, Plc, PlcTetrahedralizer};
use overmend::Error;

fn square() -> Vec<DVec2> {
    vec![
        DVec2::new(0.0, 0.0),
        DVec2::new(1.0, 0.0),
        DVec2::new(1.0, 1.0),
        DVec2::new(0.0, 1.0),
    ]
}

fn cgal_msg(r: Result<impl std::fmt::Debug, KernelError>, op: &str) -> String {
    match r {
        Err(KernelError::Cgal { op: o, msg }) => {
            assert_eq!(o, op, "{msg}");
            msg
        }
        other => panic!("expected a CGAL failure in {op}, got {other:?}"),
    }
}

#[test]
fn cgal_delaunay_assertion_on_non_finite_points() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut p = square();
        p.push(DVec2::new(bad, 0.5));
        let msg = cgal_msg(unchecked::delaunay2(&p), "delaunay2");
        assert!(msg.contains("CGAL ERROR: assertion violation"), "{msg}");
        assert!(msg.contains("infinity or NaN"), "{msg}");
        // The checked entry point refuses it before CGAL sees it.
        let dt = Backend::Cgal.delaunay2().unwrap();
        assert!(matches!(
            dt.delaunay(&p),
            Err(KernelError::InvalidInput(m)) if m.contains("point 4")
        ));
    }
    // And CGAL works afterwards.
    assert_eq!(unchecked::delaunay2(&square()).unwrap(), 2);
}

#[test]
fn cgal_cdt_assertion_on_non_finite_points() {
    let mut p = square();
    p.push(DVec2::new(0.5, f64::NAN));
    let msg = cgal_msg(unchecked::cdt2(&p, &[[0, 4], [1, 2]]), "cdt2");
    assert!(msg.contains("assertion violation"), "{msg}");
    assert_eq!(unchecked::cdt2(&square(), &[[0, 2]]).unwrap(), 2);
}

#[test]
fn cgal_aabb_precondition_on_an_empty_tree() {
    // Through the public API: an index of no segments, queried.
    let cp = Backend::Cgal.closest_primitive().unwrap();
    let index = cp.segments_2d(&square(), &[]).unwrap();
    let mut out = vec![
        Closest {
            point: DVec3::ZERO,
            primitive: 0,
            distance: 0.0,
        };
        1
    ];
    let msg = cgal_msg(
        index.closest(&[DVec3::new(0.5, 0.5, 0.0)], &mut out),
        "closest",
    );
    assert!(msg.contains("precondition violation"), "{msg}");
    assert!(msg.contains("!empty()"), "{msg}");
    // The same through the raw shim.
    let msg = cgal_msg(
        unchecked::closest_segment(&square(), &[], DVec2::new(0.5, 0.5), 1),
        "closest segment",
    );
    assert!(msg.contains("!empty()"), "{msg}");
}

#[test]
fn cgal_aabb_shim_refuses_mismatched_outputs() {
    let msg = cgal_msg(
        unchecked::closest_segment(&square(), &[[0, 1]], DVec2::new(0.5, 0.5), 2),
        "closest segment",
    );
    assert!(msg.contains("output slices do not match"), "{msg}");
    unchecked::closest_segment(&square(), &[[0, 1]], DVec2::new(0.5, 0.5), 1).unwrap();
}

#[test]
fn a_kernel_failure_in_a_merge_names_component_and_stage() {
    // No valid mesh makes a kernel fail inside a merge (the inputs are checked first), so
    // the error a stage would wrap is a real one provoked above.
    let mut p = square();
    p.push(DVec2::new(f64::NAN, 0.5));
    let source = unchecked::delaunay2(&p).unwrap_err();
    let e = Error::Kernel(source.clone()).in_stage("slat", "medial-axis Delaunay");
    let text = e.to_string();
    assert!(
        text.starts_with("component 'slat', stage medial-axis Delaunay: CGAL failed in delaunay2: CGAL ERROR: assertion violation"),
        "{text}"
    );
    assert_eq!(e.exit_code(), exit_code::FAILED);
    match &e {
        Error::KernelStage {
            component,
            stage,
            source: s,
        } => {
            assert_eq!(component, "slat");
            assert_eq!(*stage, "medial-axis Delaunay");
            assert_eq!(s, &source);
        }
        other => panic!("{other:?}"),
    }
    // Errors that are not kernel failures keep their type (and exit code).
    let e = Error::BadOption("x".into()).in_stage("slat", "medial-axis Delaunay");
    assert!(matches!(e, Error::BadOption(_)));
}

// ------------------------------------------------------------------------------ TetGen

fn quad(v: [u32; 4], marker: i32) -> Facet {
    Facet {
        polygons: vec![v.to_vec()],
        holes: vec![],
        marker,
    }
}

fn tri(v: [u32; 3], marker: i32) -> Facet {
    Facet {
        polygons: vec![v.to_vec()],
        holes: vec![],
        marker,
    }
}

/// The unit cube: corner k has x = bit 0, y = bit 1, z = bit 2.
fn cube() -> Plc {
    Plc {
        points: (0..8)
            .map(|k| DVec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, (k >> 2) as f64))
            .collect(),
        facets: vec![
            quad([0, 2, 6, 4], 1),
            quad([1, 3, 7, 5], 2),
            quad([0, 1, 5, 4], 3),
            quad([2, 3, 7, 6], 4),
            quad([0, 1, 3, 2], 5),
            quad([4, 5, 7, 6], 6),
        ],
        ..Plc::default()
    }
}

fn with_triangle(pts: [[f64; 3]; 3]) -> Plc {
    let mut p = cube();
    p.points.extend(pts.map(DVec3::from_array));
    p.facets.push(tri([8, 9, 10], 7));
    p
}

fn volume(t: &overmend::kernels::Tetrahedralization) -> f64 {
    t.tetrahedra
        .iter()
        .map(|q| {
            let [a, b, c, d] = q.map(|i| t.points[i as usize]);
            overmend::mesh::tet_signed_volume(a, b, c, d)
        })
        .sum()
}

#[test]
fn tetgen_self_intersection_is_code_3() {
    // A triangle lying in the cube's bottom face, overlapping it.
    let plc = with_triangle([[0.2, 0.2, 0.0], [0.8, 0.2, 0.0], [0.5, 0.8, 0.0]]);
    assert_eq!(
        TetGen.tetrahedralize(&plc, "p"),
        Err(KernelError::TetGen(TetGenFailure::SelfIntersection))
    );
    // A facet with three collinear vertices (zero area) is reported the same way.
    let plc = with_triangle([[0.2, 0.2, 0.5], [0.5, 0.5, 0.5], [0.8, 0.8, 0.5]]);
    let e = TetGen.tetrahedralize(&plc, "p").unwrap_err();
    assert_eq!(e, KernelError::TetGen(TetGenFailure::SelfIntersection));
    assert!(e.to_string().contains("self-intersecting facets (code 3)"));
    assert_eq!(Error::Kernel(e).exit_code(), exit_code::FAILED);
}

#[test]
fn tetgen_duplicate_vertices_are_merged() {
    // Point 8 repeats point 0 and replaces it in one facet: TetGen merges the two.
    let mut plc = cube();
    plc.points.push(plc.points[0]);
    plc.facets[0].polygons[0][0] = 8;
    let t = TetGen.tetrahedralize(&plc, "p").unwrap();
    assert!((volume(&t) - 1.0).abs() < 1e-12);
}

#[test]
fn tetgen_flat_plc_is_refused_before_libtet_aborts() {
    // All points in z = 0: libtet 1.5's exactinit() asserts maxz > 0 and aborts.
    let flat = Plc {
        points: vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y],
        facets: vec![quad([0, 1, 2, 3], 1)],
        ..Plc::default()
    };
    match TetGen.tetrahedralize(&flat, "p") {
        Err(KernelError::InvalidInput(m)) => assert!(m.contains("flat") && m.contains("z = 0")),
        other => panic!("{other:?}"),
    }
    // Coplanar in a tilted plane (every extent positive): refused as well.
    let tilted = Plc {
        points: vec![
            DVec3::ZERO,
            DVec3::new(1.0, 0.0, 1.0),
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(0.0, 1.0, 0.0),
        ],
        facets: vec![quad([0, 1, 2, 3], 1)],
        ..Plc::default()
    };
    match TetGen.tetrahedralize(&tilted, "p") {
        Err(KernelError::InvalidInput(m)) => assert!(m.contains("one plane"), "{m}"),
        other => panic!("{other:?}"),
    }
    // A real volume still goes through.
    assert!((volume(&TetGen.tetrahedralize(&cube(), "p").unwrap()) - 1.0).abs() < 1e-12);
}

#[test]
fn nearly_degenerate_plcs_mesh_or_fail_typed() {
    // Candidates for codes 4 (tiny feature) and 5 (close facets): a facet 1e-9 above the
    // bottom face, and one with a vertex 1e-13 from it. TetGen 1.5 meshes both; whatever it
    // does, it must be a volume-preserving mesh or a typed TetGen error.
    for plc in [
        with_triangle([[0.2, 0.2, 1e-9], [0.8, 0.2, 1e-9], [0.5, 0.8, 1e-9]]),
        with_triangle([[0.2, 0.2, 0.5], [0.8, 0.2, 0.5], [0.5, 0.8, 1e-13]]),
    ] {
        match TetGen.tetrahedralize(&plc, "p") {
            Ok(t) => assert!((volume(&t) - 1.0).abs() < 1e-9),
            Err(KernelError::TetGen(_)) => {}
            Err(e) => panic!("untyped failure: {e:?}"),
        }
    }
}

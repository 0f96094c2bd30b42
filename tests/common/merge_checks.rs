//! Checks of merged meshes shared by the merge tests: geometry helpers (loops, areas,
//! polygon clipping), OpenFOAM's checkMesh, and the full check of an N-component merge.
#![allow(dead_code)]

use std::collections::BTreeSet;

use glam::DVec2;
use overmend::gapfill::ORIGIN_FILL;
use overmend::merge::{MergeReport, MergedMany};
use overmend::mesh::polysplit::split_polygons;
use overmend::mesh::{polygon_signed_area, validate, CellKind, Mesh};

use super::common::assert_valid;

/// Boundary loops of a mesh as coordinate polygons: (outer loops, inner loops).
pub fn loops(mesh: &Mesh) -> (Vec<Vec<DVec2>>, Vec<Vec<DVec2>>) {
    let r = validate(mesh);
    let poly = |l: &overmend::mesh::validate::BoundaryLoop| {
        l.points
            .iter()
            .map(|&i| mesh.points[i].truncate())
            .collect::<Vec<_>>()
    };
    (
        r.loops.iter().filter(|l| l.outer).map(poly).collect(),
        r.loops.iter().filter(|l| !l.outer).map(poly).collect(),
    )
}

pub fn area(p: &[DVec2]) -> f64 {
    polygon_signed_area(p.iter().copied()).abs()
}

/// Edges of closed polylines, keyed by exact coordinates (points are copied, never moved).
pub fn edge_set(polys: &[Vec<DVec2>]) -> BTreeSet<[(u64, u64); 2]> {
    let key = |p: DVec2| (p.x.to_bits(), p.y.to_bits());
    let mut s = BTreeSet::new();
    for p in polys {
        for k in 0..p.len() {
            let (a, b) = (key(p[k]), key(p[(k + 1) % p.len()]));
            s.insert(if a < b { [a, b] } else { [b, a] });
        }
    }
    s
}

/// Sutherland–Hodgman: the part of `subject` inside the convex counter-clockwise `clip`.
pub fn clip_convex(subject: &[DVec2], clip: &[DVec2]) -> Vec<DVec2> {
    let mut out = subject.to_vec();
    for k in 0..clip.len() {
        let (a, b) = (clip[k], clip[(k + 1) % clip.len()]);
        let inside = |p: DVec2| (b - a).perp_dot(p - a) >= 0.0;
        let input = std::mem::take(&mut out);
        for i in 0..input.len() {
            let (p, q) = (input[i], input[(i + 1) % input.len()]);
            let (ip, iq) = (inside(p), inside(q));
            if ip {
                out.push(p);
            }
            if ip != iq {
                let (dp, dq) = ((b - a).perp_dot(p - a), (b - a).perp_dot(q - a));
                out.push(p + (q - p) * (dp / (dp - dq)));
            }
        }
        if out.is_empty() {
            break;
        }
    }
    out
}

pub fn ccw(mut p: Vec<DVec2>) -> Vec<DVec2> {
    if polygon_signed_area(p.iter().copied()) < 0.0 {
        p.reverse();
    }
    p
}

pub fn is_convex(p: &[DVec2]) -> bool {
    (0..p.len()).all(|k| {
        let (a, b, c) = (p[k], p[(k + 1) % p.len()], p[(k + 2) % p.len()]);
        (b - a).perp_dot(c - b) >= -1e-12 * (b - a).length() * (c - b).length()
    })
}

/// Area of the intersection of two simple polygons of which at least one is convex (a
/// non-convex quad of the other is split along its interior diagonal). Sutherland–Hodgman
/// clipping of a non-convex subject by a convex clip leaves zero-width bridges, which add no
/// area.
pub fn intersection_area(a: &[DVec2], b: &[DVec2]) -> f64 {
    let (a, b) = (ccw(a.to_vec()), ccw(b.to_vec()));
    if is_convex(&b) {
        area(&clip_convex(&a, &b))
    } else if is_convex(&a) {
        area(&clip_convex(&b, &a))
    } else if b.len() == 4 {
        // The diagonal from the reflex corner is inside.
        let r = (0..4)
            .find(|&k| (b[k] - b[(k + 3) % 4]).perp_dot(b[(k + 1) % 4] - b[k]) < 0.0)
            .expect("a non-convex quad has a reflex corner");
        let t1 = [b[r], b[(r + 1) % 4], b[(r + 2) % 4]];
        let t2 = [b[r], b[(r + 2) % 4], b[(r + 3) % 4]];
        area(&clip_convex(&a, &t1)) + area(&clip_convex(&a, &t2))
    } else {
        panic!("intersection_area: neither polygon is convex nor a quad");
    }
}

pub fn bbox(p: &[DVec2]) -> (DVec2, DVec2) {
    p.iter().fold(
        (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), &q| (lo.min(q), hi.max(q)),
    )
}

pub fn cell_polygon(m: &Mesh, i: usize) -> Vec<DVec2> {
    m.cells
        .nodes(i)
        .iter()
        .map(|&n| m.points[n as usize].truncate())
        .collect()
}

/// Area of the mesh inside the simple polygon `domain` (cells outside its box skipped).
pub fn mesh_area_in(m: &Mesh, domain: &[DVec2]) -> f64 {
    let (lo, hi) = bbox(domain);
    (0..m.cells.len())
        .map(|i| cell_polygon(m, i))
        .filter(|c| {
            let (clo, chi) = bbox(c);
            clo.x <= hi.x && chi.x >= lo.x && clo.y <= hi.y && chi.y >= lo.y
        })
        .map(|c| intersection_area(domain, &c))
        .sum()
}

/// A cell keyed by its vertex coordinates from its lowest one on (orientation kept).
pub fn cell_key(m: &Mesh, i: usize) -> Vec<(u64, u64)> {
    let mut k: Vec<(u64, u64)> = cell_polygon(m, i)
        .iter()
        .map(|p| (p.x.to_bits(), p.y.to_bits()))
        .collect();
    let start = (0..k.len()).min_by_key(|&j| k[j]).unwrap();
    k.rotate_left(start);
    k
}

pub fn check_mesh(mesh: &Mesh, what: &str) {
    if !overmend::foam::openfoam_available() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have OpenFOAM (scripts/setup.sh installs it)"
        );
        eprintln!("skipping checkMesh for {what}: OpenFOAM not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let r = overmend::foam::check_mesh(mesh, dir.path()).unwrap();
    assert!(
        r.mesh_ok && r.regions == 1,
        "{what}: checkMesh: ok={} regions={} failed={:?}",
        r.mesh_ok,
        r.regions,
        r.failed_checks
    );
}

pub fn quads(m: &Mesh) -> usize {
    m.cells
        .kinds()
        .iter()
        .filter(|&&k| k == CellKind::Quad)
        .count()
}

/// What an N-component merge produced, per input component (index into the case's files).
#[derive(Debug)]
pub struct ManyResult {
    pub merged: MergedMany,
    /// Output cells whose origin is the component.
    pub kept: Vec<usize>,
    /// Output quads whose origin is the component, and the component's input quads.
    pub quads_kept: Vec<usize>,
    pub quads_in: Vec<usize>,
    /// Output cells with an edge on the component's own walls, and input cells with one.
    pub wall_cells_kept: Vec<usize>,
    pub wall_cells_in: Vec<usize>,
}

/// Cells with an edge on one of `walls` (exact coordinates).
pub fn wall_cells(m: &Mesh, walls: &[Vec<DVec2>], only: impl Fn(usize) -> bool) -> usize {
    let w = edge_set(walls);
    (0..m.cells.len())
        .filter(|&i| {
            only(i)
                && edge_set(&[cell_polygon(m, i)])
                    .intersection(&w)
                    .next()
                    .is_some()
        })
        .count()
}

/// Checks an N-component merge of `inputs` (as placed, background first; `names` for
/// messages): valid, one region, the area identity globally and inside each overset's
/// domain, the boundary exactly the far field and every wall, each kept cell an exact copy
/// of a cell of the component its `origin` names, the report against the mesh, and
/// OpenFOAM's checkMesh.
pub fn check_merged(
    what: &str,
    names: &[String],
    inputs: &[Mesh],
    merged: MergedMany,
) -> ManyResult {
    assert_eq!(
        merged.steps.len(),
        names.len() - 1,
        "{what}: one step per overset"
    );
    for (k, step) in merged.steps.iter().enumerate() {
        assert_valid(step.mesh(), &format!("{what}: step {}", k + 1));
    }
    let out = merged.mesh().clone();
    assert_valid(&out, what);
    let report = validate(&out);
    assert_eq!(report.regions, 1, "{what}: regions");
    assert_eq!(
        report.unmarked_boundary_facets, 0,
        "{what}: unmarked boundary edges"
    );
    assert!(
        out.cells
            .kinds()
            .iter()
            .all(|k| matches!(k, CellKind::Triangle | CellKind::Quad)),
        "{what}: only triangles and quads"
    );

    let loops_in: Vec<_> = inputs.iter().map(loops).collect();
    let walls: Vec<&Vec<DVec2>> = loops_in.iter().flat_map(|(_, w)| w).collect();
    let bodies: f64 = walls.iter().map(|w| area(w)).sum();
    let want = loops_in[0].0.iter().map(|l| area(l)).sum::<f64>() - bodies;
    let got = out.total_measure();
    assert!(
        (got - want).abs() <= 5e-3 * want,
        "{what}: area {got} vs {want}"
    );
    for (k, (outer, _)) in loops_in.iter().enumerate().skip(1) {
        assert_eq!(outer.len(), 1, "{what}: component {k}: one fringe loop");
        let fringe = &outer[0];
        let want_k = area(fringe)
            - walls
                .iter()
                .map(|w| intersection_area(fringe, w))
                .sum::<f64>();
        let got_k = mesh_area_in(&out, fringe);
        assert!(
            (got_k - want_k).abs() <= 5e-3 * want_k,
            "{what}: area inside {}'s domain {got_k} vs {want_k}",
            names[k]
        );
    }

    let (out_outer, out_walls) = loops(&out);
    let mut want_edges = edge_set(&loops_in[0].0);
    for (_, w) in &loops_in {
        want_edges.extend(edge_set(w));
    }
    let mut got_edges = edge_set(&out_outer);
    got_edges.extend(edge_set(&out_walls));
    assert_eq!(
        got_edges.len(),
        want_edges.len(),
        "{what}: boundary edge count"
    );
    assert!(got_edges == want_edges, "{what}: boundary edges differ");
    assert_eq!(out_walls.len(), walls.len(), "{what}: wall loops");

    // Origins: every kept cell is a cell of the component it names.
    let origin = &out.cell_field("origin").expect("origin field").data;
    let keys: Vec<BTreeSet<Vec<(u64, u64)>>> = inputs
        .iter()
        .map(|m| {
            let m = split_polygons(m).unwrap().0;
            (0..m.cells.len()).map(|i| cell_key(&m, i)).collect()
        })
        .collect();
    let n = names.len();
    let mut kept = vec![0; n];
    let mut quads_kept = vec![0; n];
    let mut fill = 0;
    for (i, &o) in origin.iter().enumerate() {
        if o == ORIGIN_FILL {
            assert_eq!(
                out.cells.kind(i),
                CellKind::Triangle,
                "{what}: fill cell {i}"
            );
            fill += 1;
            continue;
        }
        assert!(
            o >= 0.0 && o < n as f64 && o.fract() == 0.0,
            "{what}: origin {o}"
        );
        let k = o as usize;
        assert!(
            keys[k].contains(&cell_key(&out, i)),
            "{what}: cell {i} is not a cell of {}",
            names[k]
        );
        kept[k] += 1;
        if out.cells.kind(i) == CellKind::Quad {
            quads_kept[k] += 1;
        }
    }
    assert!(fill > 0, "{what}: a gap was filled");
    assert!(
        kept.iter().all(|&c| c > 0),
        "{what}: every component keeps cells: {kept:?}"
    );

    // The report counts what the mesh holds, and every input cell is accounted for once.
    let rep = MergeReport::new(&merged);
    assert_eq!(rep.cells, out.cells.len(), "{what}: report cells");
    assert_eq!(rep.fill.triangles, fill, "{what}: report fill");
    assert!(
        rep.fill.min_angle_deg > 0.0 && rep.fill.min_angle_deg <= rep.fill.median_min_angle_deg
    );
    assert!(
        rep.area.relative_error.abs() <= 5e-3,
        "{what}: {:?}",
        rep.area
    );
    assert!((rep.area.output - got).abs() <= 1e-12 * got);
    for (k, c) in rep.components.iter().enumerate() {
        assert_eq!(c.kept, kept[k], "{what}: report kept {}", c.name);
        assert_eq!(
            c.quads_kept, quads_kept[k],
            "{what}: report quads {}",
            c.name
        );
        assert_eq!(
            c.cells_in,
            split_polygons(&inputs[k]).unwrap().0.cells.len(),
            "{what}: {}",
            c.name
        );
        assert_eq!(
            c.cells_in,
            c.kept + c.blanked + c.removed.values().sum::<usize>(),
            "{what}: {} cells accounted for: {c:?}",
            c.name
        );
    }
    // Earlier fill removed by later steps: what all steps filled minus what is left.
    let filled: usize = rep.steps.iter().map(|s| s.fill.triangles).sum();
    let refilled: usize = rep.steps.iter().map(|s| s.earlier_fill_removed).sum();
    assert_eq!(filled - refilled, fill, "{what}: fill cells accounted for");
    check_mesh(&out, what);
    ManyResult {
        merged,
        kept,
        quads_kept,
        quads_in: inputs.iter().map(quads).collect(),
        wall_cells_kept: (0..n)
            .map(|k| wall_cells(&out, &loops_in[k].1, |i| origin[i] == k as f64))
            .collect(),
        wall_cells_in: (0..n)
            .map(|k| wall_cells(&inputs[k], &loops_in[k].1, |_| true))
            .collect(),
    }
}

pub fn assert_boundary_layers_kept(r: &ManyResult, what: &str, elements: &[usize]) {
    for &k in elements {
        assert!(
            r.quads_kept[k] as f64 >= 0.9 * r.quads_in[k] as f64,
            "{what}: boundary-layer quads of {}: {} of {}",
            r.merged.names[k],
            r.quads_kept[k],
            r.quads_in[k]
        );
    }
    eprintln!(
        "{what}: cells kept {:?}, quads kept {:?} of {:?}, wall cells kept {:?} of {:?}, fill \
         min angle per step {:?}",
        r.kept,
        r.quads_kept,
        r.quads_in,
        r.wall_cells_kept,
        r.wall_cells_in,
        r.merged
            .steps
            .iter()
            .map(|s| s.outcome.fill.min_angle_deg)
            .collect::<Vec<_>>()
    );
}

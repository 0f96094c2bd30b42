//! Hole cutting (thesis §2.1.1–2.1.3) on the real fixtures: pierce points, auxiliary
//! quadtrees, medial refinement, signed distances, transfer, region D.
#![cfg(feature = "cgal")]

mod common;

use std::f64::consts::PI;

use glam::DVec2;
use overmend::auxgrid::piercing::PierceGrid;
use overmend::auxgrid::LoopSet;
use overmend::component::{Component, PrepareOptions};
use overmend::distance::{brute_force_distance, interpolate_field, transfer, Transferred};
use overmend::interface::{aux_debug_mesh, hole_region, region_mesh, Criterion, CutOptions};
use overmend::io::read_mesh;
use overmend::kernels::Backend;
use overmend::mesh::polygon_signed_area;
use overmend::{Error, Mesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn mesh(rel: &str) -> Mesh {
    read_mesh(&common::fixture(rel)).unwrap()
}

fn prepare(rel: &str, name: &str) -> Component {
    prepare_with(rel, name, &PrepareOptions::default())
}

fn prepare_with(rel: &str, name: &str, opts: &PrepareOptions) -> Component {
    Component::prepare(mesh(rel), name, opts, Backend::Cgal).unwrap()
}

const NACA_NB: &str = "naca0012/naca0012_nearbody.msh";
const NACA_BG: &str = "naca0012/naca0012_background.msh";
const SLAT: &str = "30p30n/elements/30p30n_slat.msh";
const MAIN: &str = "30p30n/elements/30p30n_main.msh";
const FLAP: &str = "30p30n/elements/30p30n_flap.msh";
const CYL_NB: &str = "openfoam/cylinder/cylinder_nearbody.msh";
const CYL_BG: &str = "openfoam/cylinder/cylinder_background.msh";

fn random_in_polygon(rng: &mut ChaCha8Rng, poly: &[DVec2], n: usize) -> Vec<DVec2> {
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for p in poly {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let set = LoopSet::new(&[poly.to_vec()]);
    let mut out = Vec::new();
    while out.len() < n {
        let p = DVec2::new(rng.gen_range(lo.x..hi.x), rng.gen_range(lo.y..hi.y));
        if set.contains(p) {
            out.push(p);
        }
    }
    out
}

#[test]
fn boundaries_come_from_the_mesh_with_their_markers() {
    let c = prepare(NACA_NB, "naca");
    assert_eq!(c.walls.len(), 1);
    assert_eq!(c.outer.len(), 1);
    assert_eq!(c.walls[0].points.len(), 160);
    assert_eq!(c.outer[0].points.len(), 120);
    assert_eq!(c.walls[0].markers, vec!["wall".to_string()]);
    assert_eq!(c.outer[0].markers, vec!["overset".to_string()]);
    // Walls run with the fluid on the left: clockwise around the body.
    assert!(polygon_signed_area(c.walls[0].points.iter().copied()) < 0.0);
    let bg = prepare(NACA_BG, "disc");
    assert!(bg.walls.is_empty() && bg.outer.len() == 1);
    assert!(bg.distance.iter().all(|d| *d == f64::INFINITY));
}

#[test]
fn pierce_points_lie_on_the_walls_and_match_the_crossing_count() {
    let c = prepare(SLAT, "slat");
    let wall = &c.walls[0].points;
    let h = c.grid.wall_spacing[0];
    let lo = c.grid.tree.root().lo;
    let grid = PierceGrid { origin: lo, h };
    // Every pierce point on its edge and on a grid line.
    for p in &c.pierce {
        let n = wall.len();
        let (a, b) = (wall[p.edge], wall[(p.edge + 1) % n]);
        let d = overmend::distance::point_segment_distance(p.point, a, b);
        assert!(d < 1e-12, "{d}");
        assert!(((b - a).normalize() - p.tangent).length() < 1e-12);
        let on_x =
            (((p.point.x - lo.x) / h - 0.5).round() * h + 0.5 * h + lo.x - p.point.x).abs() < 1e-12;
        let on_y =
            (((p.point.y - lo.y) / h - 0.5).round() * h + 0.5 * h + lo.y - p.point.y).abs() < 1e-12;
        assert!(on_x || on_y);
    }
    // Independent count: for each line, the crossings of the closed polygon by the infinite
    // line, by brute force over the edges with the half-open rule.
    let (mut xl, mut xh) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut yl, mut yh) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in wall {
        xl = xl.min(p.x);
        xh = xh.max(p.x);
        yl = yl.min(p.y);
        yh = yh.max(p.y);
    }
    let mut count = 0;
    for axis in 0..2 {
        let (o, l, hgh) = if axis == 0 {
            (lo.x, xl, xh)
        } else {
            (lo.y, yl, yh)
        };
        let i0 = ((l - o) / h).floor() as i64 - 1;
        let i1 = ((hgh - o) / h).ceil() as i64 + 1;
        for i in i0..=i1 {
            let c0 = grid.line(o, i);
            let n = wall.len();
            let mut k_line = 0;
            for k in 0..n {
                let (a, b) = (wall[k], wall[(k + 1) % n]);
                let (ac, bc) = if axis == 0 { (a.x, b.x) } else { (a.y, b.y) };
                if (ac < c0) != (bc < c0) {
                    k_line += 1;
                }
            }
            assert_eq!(
                k_line % 2,
                0,
                "a closed loop is crossed an even number of times"
            );
            count += k_line;
        }
    }
    assert_eq!(c.pierce.len(), count);
    assert!(count > 100, "{count}");
}

#[test]
fn quadtree_is_balanced_tiles_the_root_and_is_fine_at_the_walls() {
    for (rel, name) in [(NACA_NB, "naca"), (SLAT, "slat"), (CYL_NB, "cylinder")] {
        let c = prepare(rel, name);
        let t = &c.grid.tree;
        let root = t.root();
        let area: f64 = (0..t.leaf_count())
            .map(|l| t.leaf_square(l).size.powi(2))
            .sum();
        // Leaf sizes are root/2^k: in root units the sum of 4^-k is exact in binary.
        let units: f64 = (0..t.leaf_count())
            .map(|l| 0.25f64.powi(t.leaf_level(l) as i32))
            .sum();
        assert_eq!(units, 1.0, "{name}");
        assert!(
            (area - root.size * root.size).abs() < 1e-12 * area,
            "{name}"
        );
        let mut checked = 0;
        for l in 0..t.leaf_count() {
            for n in t.edge_neighbours(l) {
                assert!(
                    t.leaf_level(l).abs_diff(t.leaf_level(n)) <= 1,
                    "{name}: leaf {l}"
                );
                checked += 1;
            }
        }
        assert!(checked > t.leaf_count());
        let h = c.grid.wall_spacing[0];
        for p in &c.pierce {
            let l = t.locate(p.point).unwrap();
            assert!(
                t.leaf_square(l).size <= h,
                "{name}: leaf at a wall coarser than {h}"
            );
        }
        // Inactive nodes are exactly those outside the outer boundary.
        let outer = LoopSet::new(&c.outer_polylines());
        for (k, p) in t.nodes().iter().enumerate().step_by(7) {
            assert_eq!(c.grid.inside[k], outer.contains(*p));
        }
        assert!(c.grid.inside.iter().any(|b| !b) && c.grid.inside.iter().any(|b| *b));
        // The debug mesh is a valid quad mesh except for its hanging nodes.
        let report = overmend::mesh::validate::validate(&aux_debug_mesh(&c, None));
        assert!(
            report
                .findings
                .iter()
                .all(|f| f.kind == overmend::mesh::validate::FindingKind::HangingNode),
            "{name}: {:?}",
            &report.findings[..report.findings.len().min(3)]
        );
    }
}

#[test]
fn signed_distance_matches_brute_force_with_the_right_sign() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (rel, name) in [(SLAT, "slat"), (CYL_NB, "cylinder")] {
        let c = prepare(rel, name);
        let walls = c.wall_polylines();
        let body = LoopSet::new(&walls);
        let nodes = c.grid.tree.nodes();
        let mut negatives = 0;
        for _ in 0..2000 {
            let k = rng.gen_range(0..nodes.len());
            let p = nodes[k];
            let exact = brute_force_distance(&walls, p);
            let d = c.distance[k];
            assert!(
                (d.abs() - exact).abs() <= 1e-12 * (1.0 + exact),
                "{name} node {k}"
            );
            if exact > 1e-12 {
                assert_eq!(d < 0.0, body.contains(p), "{name} node {k} at {p}");
            }
            negatives += (d < 0.0) as usize;
        }
        assert!(negatives > 0, "{name}: some nodes are inside the body");
    }
}

/// Max |interpolated − exact| of the own wall distance at random points inside the body.
fn interpolation_error_inside(c: &Component, n: usize, seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let walls = c.wall_polylines();
    let pts = random_in_polygon(&mut rng, &walls[0], n);
    let vals = interpolate_field(&pts, &c.grid.tree, &c.distance);
    pts.iter()
        .zip(vals)
        .map(|(p, v)| (v.unwrap() + brute_force_distance(&walls, *p)).abs())
        .fold(0.0, f64::max)
}

#[test]
fn medial_refinement_makes_the_distance_accurate_across_the_camber_line() {
    let with = prepare(SLAT, "slat");
    let mut opts = PrepareOptions::default();
    opts.grid.medial = false;
    let without = prepare_with(SLAT, "slat", &opts);
    assert!(!with.grid.medial.is_empty());
    assert!(with.grid.tree.leaf_count() > without.grid.tree.leaf_count());
    // Every cell a kept Voronoi segment crosses is at the wall level.
    let lvl = with.grid.tree.level_for(with.grid.wall_spacing[0]);
    let t = &with.grid.tree;
    for s in &with.grid.medial {
        for k in 0..=8 {
            let p = s[0] + (s[1] - s[0]) * (k as f64 / 8.0);
            if let Some(l) = t.locate(p) {
                assert!(t.leaf_level(l) >= lvl);
            }
        }
    }
    let e_with = interpolation_error_inside(&with, 3000, 11);
    let e_without = interpolation_error_inside(&without, 3000, 11);
    let h = with.grid.wall_spacing[0];
    eprintln!("slat: h = {h:.3e}, error with {e_with:.3e}, without {e_without:.3e}");
    assert!(e_with < 0.5 * e_without, "{e_with} vs {e_without}");
    assert!(e_with < 0.5 * h, "{e_with} vs h = {h}");
}

#[test]
fn transfer_reproduces_a_linear_field_and_blanks_inside_bodies() {
    let a = prepare(SLAT, "slat");
    let b = prepare(MAIN, "main");
    let f = |p: DVec2| 3.0 * p.x - 2.0 * p.y + 0.5;
    let vals: Vec<f64> = b.grid.tree.nodes().iter().map(|&p| f(p)).collect();
    let got = interpolate_field(a.grid.tree.nodes(), &b.grid.tree, &vals);
    let mut n = 0;
    for (p, v) in a.grid.tree.nodes().iter().zip(got) {
        if let Some(v) = v {
            assert!((v - f(*p)).abs() < 1e-12, "{p}");
            n += 1;
        }
    }
    assert!(n > a.grid.tree.node_count() / 2);
    // Distance transfer: outside main's outer circle → Outside; inside main's body →
    // Blanked or negative.
    let t = transfer(
        a.grid.tree.nodes(),
        &b.grid.tree,
        &b.distance,
        b.outer_set(),
    );
    let main_body = LoopSet::new(&b.wall_polylines());
    let main_outer = LoopSet::new(&b.outer_polylines());
    let mut blanked = 0;
    for (p, t) in a.grid.tree.nodes().iter().zip(&t) {
        match *t {
            Transferred::Outside => assert!(!main_outer.contains(*p)),
            Transferred::Blanked => {
                assert!(main_body.contains(*p));
                blanked += 1;
            }
            Transferred::Value(v) => {
                let exact = brute_force_distance(&b.wall_polylines(), *p);
                let sign = if main_body.contains(*p) { -1.0 } else { 1.0 };
                // Bilinear error in a leaf of size s is below s (1-Lipschitz distance).
                let s = b
                    .grid
                    .tree
                    .leaf_square(b.grid.tree.locate(*p).unwrap())
                    .size;
                assert!(
                    (v - sign * exact).abs() <= s,
                    "{p}: {v} vs {}",
                    sign * exact
                );
            }
        }
    }
    assert!(
        blanked > 0,
        "the slat's grid reaches into the main element's body"
    );
}

fn check_region_inside_outer(cut: &overmend::interface::HoleCut, ov: &Component, margin: f64) {
    let outer = ov.outer_polylines();
    let set = LoopSet::new(&outer);
    for t in cut.region.triangles() {
        for p in t {
            assert!(set.contains(*p), "D vertex {p} outside the overset domain");
            assert!(
                brute_force_distance(&outer, *p) >= margin,
                "D vertex {p} within {margin} of the overset's outer boundary"
            );
        }
    }
}

#[test]
fn naca0012_region_covers_the_body_and_stays_inside_the_fringe() {
    let bg = prepare(NACA_BG, "background");
    let ov = prepare(NACA_NB, "naca0012");
    let cut = hole_region(&bg, &ov, &CutOptions::default()).unwrap();
    let region_mesh = region_mesh(&cut);
    common::assert_valid(&region_mesh, "region D");
    // The background has no walls: D is the near-body disc minus the fringe f.
    let f = cut.fringe;
    assert!((f - ov.outer_edge_length()).abs() < 1e-15);
    let wall = &ov.walls[0].points;
    for p in wall {
        assert!(cut.region.contains(*p), "wall point {p} not in D");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for p in random_in_polygon(&mut rng, wall, 500) {
        assert!(cut.region.contains(p), "body point {p} not in D");
    }
    // D ⊂ {d_outer ≥ f − s} with s the largest leaf size where φ crosses zero: the marching
    // squares put the interface within one leaf of the true level set. Bounds: discs of radii
    // r_in − f ± s, with r_in the inscribed radius of the 120-gon.
    let s = 2.0 * ov.grid.outer_spacing;
    check_region_inside_outer(&cut, &ov, f - s);
    let r = 0.75 * (PI / 120.0).cos();
    let (amin, amax) = (PI * (r - f - s).powi(2), PI * (0.75 - f + s).powi(2));
    let a = cut.region.area();
    assert!(a > amin && a < amax, "area {a} not in [{amin}, {amax}]");
    assert_eq!(region_mesh.total_measure(), a);
    assert!(!cut.interface.is_empty());
    // The criterion at the overset nodes: +∞ claim (clamped) everywhere the background exists.
    assert!(cut.overset.criterion.iter().all(|c| *c > 0.0));
}

#[test]
fn cylinder_region_is_the_near_body_annulus_disc_minus_the_fringe() {
    let bg = prepare(CYL_BG, "background");
    let ov = prepare(CYL_NB, "cylinder");
    let cut = hole_region(&bg, &ov, &CutOptions::default()).unwrap();
    common::assert_valid(&region_mesh(&cut), "region D");
    let f = cut.fringe;
    // 75 outer edges on r = 1.2: f ≈ 2π·1.2/75.
    assert!((f - 2.0 * 1.2 * (PI / 75.0).sin()).abs() < 1e-3, "{f}");
    let s = 2.0 * ov.grid.outer_spacing;
    check_region_inside_outer(&cut, &ov, f - s);
    let r = 1.2 * (PI / 75.0).cos();
    let (amin, amax) = (PI * (r - f - s).powi(2), PI * (1.2 - f + s).powi(2));
    let a = cut.region.area();
    assert!(a > amin && a < amax, "area {a} not in [{amin}, {amax}]");
    for p in &ov.walls[0].points {
        assert!(cut.region.contains(*p));
    }
    assert!(
        cut.region.contains(DVec2::ZERO),
        "the cylinder's body is in D"
    );
}

#[test]
fn slat_over_main_is_cut_by_the_equidistance_of_the_two_walls() {
    let bg = prepare(MAIN, "main");
    let ov = prepare(SLAT, "slat");
    let cut = hole_region(&bg, &ov, &CutOptions::default()).unwrap();
    common::assert_valid(&region_mesh(&cut), "region D");
    let main_wall = bg.wall_polylines();
    let slat_wall = ov.wall_polylines();
    for p in &slat_wall[0] {
        assert!(cut.region.contains(*p), "slat wall point {p} not in D");
    }
    // Points of D are closer to the slat than to the main element (to within one leaf of
    // the interface) and no main wall point is in D.
    for p in &main_wall[0] {
        assert!(!cut.region.contains(*p), "main wall point {p} in D");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut inside = 0;
    let t = &ov.grid.tree;
    for _ in 0..4000 {
        let r = t.root();
        let p = r.lo + DVec2::new(rng.gen::<f64>(), rng.gen::<f64>()) * r.size;
        if !cut.region.contains(p) {
            continue;
        }
        inside += 1;
        let s = t.leaf_square(t.locate(p).unwrap()).size;
        let (d_ov, d_bg) = (
            brute_force_distance(&slat_wall, p),
            brute_force_distance(&main_wall, p),
        );
        let in_slat = LoopSet::new(&slat_wall).contains(p);
        assert!(
            in_slat || d_ov <= d_bg + 2.0 * s,
            "{p}: d_ov {d_ov} d_bg {d_bg}"
        );
    }
    assert!(inside > 100);
    let slat_domain =
        ov.mesh.total_measure() + polygon_signed_area(slat_wall[0].iter().copied()).abs();
    assert!(cut.region.area() < slat_domain);
    assert!(cut.region.area() > polygon_signed_area(slat_wall[0].iter().copied()).abs());
}

#[test]
fn criterion_expression_parses_and_errors_name_the_expression() {
    let c = Criterion::expression("(d_bg - d_ov) - 2.5*d_bg*d_ov").unwrap();
    assert_eq!(c.eval(0.5, 0.1).unwrap(), 0.4 - 2.5 * 0.05);
    for bad in ["(d_bg - ", "d_bg - d_x", "d_bg > d_ov"] {
        let e = Criterion::expression(bad).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, Error::BadOption(_)));
        assert!(msg.contains(bad), "{msg}");
    }
    // The thesis expression used for a cut with both components having walls.
    let bg = prepare(MAIN, "main");
    let ov = prepare(SLAT, "slat");
    let plain = hole_region(&bg, &ov, &CutOptions::default()).unwrap();
    let opts = CutOptions {
        criterion: c,
        fringe: None,
    };
    let thesis = hole_region(&bg, &ov, &opts).unwrap();
    // Its claim is below the plain difference wherever both distances are positive, so D
    // shrinks.
    assert!(thesis.region.area() < plain.region.area());
    for p in &ov.walls[0].points {
        assert!(thesis.region.contains(*p));
    }
}

#[test]
fn bad_pairs_and_bad_components_give_clear_errors() {
    let slat = prepare(SLAT, "slat");
    let flap = prepare(FLAP, "flap");
    let e = hole_region(&flap, &slat, &CutOptions::default()).unwrap_err();
    assert!(
        e.to_string().contains("'flap' and 'slat'") && e.to_string().contains("do not overlap"),
        "{e}"
    );
    // Two cylinders, one shifted by 0.3: their walls cross.
    let a = prepare(CYL_NB, "left");
    let mut m = mesh(CYL_NB);
    for p in &mut m.points {
        p.x += 0.3;
    }
    let b = Component::prepare(m, "right", &PrepareOptions::default(), Backend::Cgal).unwrap();
    let e = hole_region(&a, &b, &CutOptions::default()).unwrap_err();
    assert!(e.to_string().contains("crosses a wall"), "{e}");
    // One reversed cell: inverted, named.
    let mut m = mesh(CYL_NB);
    let mut cells = overmend::Cells::new();
    for (i, (k, n)) in m.cells.iter().enumerate() {
        let mut n = n.to_vec();
        if i == 17 {
            n.reverse();
        }
        cells.push(k, &n);
    }
    m.cells = cells;
    let e = Component::prepare(m, "cyl", &PrepareOptions::default(), Backend::Cgal).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("'cyl'") && msg.contains("cell 17") && msg.contains("inverted"),
        "{msg}"
    );
}

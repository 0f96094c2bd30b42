//! Octree and watertight zero level at realistic sizes. The timing runs are ignored by
//! default: `cargo test --release --test octree -- --ignored --nocapture`.

use std::time::Instant;

use glam::DVec3;
use overmend::auxgrid::octree::Octree;
use overmend::interface::marching3::{zero_level, Region3};

/// Target points on a sphere of radius `r` at spacing about `h / 2`, size `h` on x > 0 and
/// `2h` elsewhere (like pierce points of a wall).
fn sphere_targets(r: f64, h: f64) -> Vec<(DVec3, f64)> {
    let mut out = Vec::new();
    let n = (std::f64::consts::PI * r / (0.5 * h)).ceil() as usize;
    for i in 0..n {
        let th = std::f64::consts::PI * (i as f64 + 0.5) / n as f64;
        let m = ((2 * n) as f64 * th.sin()).ceil().max(1.0) as usize;
        for j in 0..m {
            let ph = std::f64::consts::TAU * j as f64 / m as f64;
            let p = r * DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            out.push((p, if p.x > 0.0 { h } else { 2.0 * h }));
        }
    }
    out
}

fn watertight(tri: &[[u32; 3]]) -> bool {
    let mut e: Vec<(u32, u32)> = tri
        .iter()
        .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
        .collect();
    e.sort_unstable();
    let unique = e.windows(2).all(|w| w[0] != w[1]);
    unique && e.iter().all(|&(a, b)| e.binary_search(&(b, a)).is_ok())
}

#[test]
fn medium_sphere_is_watertight_and_deterministic() {
    let r = 0.6;
    let targets = sphere_targets(r, 0.04);
    let t = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, 1_000_000).unwrap();
    let phi: Vec<f64> = t.nodes().iter().map(|p| r - p.length()).collect();
    let s = zero_level(&t, &phi);
    assert!(watertight(&s.triangles));
    let again = zero_level(&t, &phi);
    assert_eq!(again.points, s.points);
    assert_eq!(again.triangles, s.triangles);
    let region = Region3::new(&t, &phi);
    let v = region.volume();
    assert!((s.enclosed_volume() - v).abs() <= 1e-9 * v);
    let exact = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    assert!((v - exact).abs() < 0.01 * exact, "{v} vs {exact}");
}

#[test]
#[ignore]
fn timing_build_and_zero_level() {
    let r = 0.6;
    for h in [0.02, 0.01, 0.006] {
        let targets = sphere_targets(r, h);
        let t0 = Instant::now();
        let t = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, 20_000_000).unwrap();
        let build = t0.elapsed().as_secs_f64();
        let phi: Vec<f64> = t.nodes().iter().map(|p| r - p.length()).collect();
        let t1 = Instant::now();
        let s = zero_level(&t, &phi);
        let zl = t1.elapsed().as_secs_f64();
        let t2 = Instant::now();
        let region = Region3::new(&t, &phi);
        let v = region.volume();
        let vol = t2.elapsed().as_secs_f64();
        let t3 = Instant::now();
        let inside = t
            .nodes()
            .iter()
            .filter(|&&p| region.contains(p * 0.999))
            .count();
        let cont = t3.elapsed().as_secs_f64();
        let bytes = postcard::to_stdvec(&t).unwrap().len();
        println!(
            "h={h}: {} targets, {} leaves, {} nodes, postcard {:.1} MB; build {build:.2} s, \
             zero_level {zl:.2} s ({} triangles), Region3 new+volume {vol:.2} s (V={v:.6}), \
             contains x{} {cont:.2} s ({inside} in)",
            targets.len(),
            t.leaf_count(),
            t.node_count(),
            bytes as f64 / 1e6,
            s.triangles.len(),
            t.node_count(),
        );
    }
}

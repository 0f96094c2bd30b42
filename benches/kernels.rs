//! Kernel benchmarks, CGAL vs native side by side in one run (not part of the tests).
//!
//! `cargo bench --bench kernels -- [filter]`: runs the cases whose name contains `filter`
//! (all without one). Best of `OVERMEND_BENCH_RUNS` runs (default 3) per case and backend;
//! seeded data, so every run and both backends see the same input. Results: BENCHMARKS.md.

use std::f64::consts::TAU;
use std::hint::black_box;
use std::time::Instant;

use glam::{DVec2, DVec3};
use overmend::kernels::{Backend, Cdt2Input, Closest, CrossingPolicy, Refinement};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SLOW_SECONDS: f64 = 10.0;

/// One timed result: best seconds and a size that says what was produced.
struct Timing {
    seconds: f64,
    output: String,
}

/// Best of `runs` runs of `f`, which returns a description of its output (checked equal
/// across runs, so a timing never hides a changing result). A case slower than
/// [`SLOW_SECONDS`] runs once: its noise is small next to its time, and the run stays short.
fn best_of(runs: usize, mut f: impl FnMut() -> Result<String, String>) -> Result<Timing, String> {
    let mut best = f64::INFINITY;
    let mut output = None::<String>;
    for _ in 0..runs.max(1) {
        if best > SLOW_SECONDS && best.is_finite() {
            break;
        }
        let t = Instant::now();
        let out = f()?;
        best = best.min(t.elapsed().as_secs_f64());
        if let Some(prev) = &output {
            if *prev != out {
                return Err(format!("output changed between runs: {prev} vs {out}"));
            }
        }
        output = Some(out);
    }
    Ok(Timing {
        seconds: best,
        output: output.unwrap_or_default(),
    })
}

/// A closed loop of `n` vertices around `c`, radius `r`, starting at index `first`.
fn circle(c: DVec2, r: f64, n: usize, first: u32, pts: &mut Vec<DVec2>, segs: &mut Vec<[u32; 2]>) {
    for k in 0..n {
        let t = TAU * k as f64 / n as f64;
        pts.push(c + r * DVec2::new(t.cos(), t.sin()));
        segs.push([first + k as u32, first + ((k + 1) % n) as u32]);
    }
}

/// The constrained domain: the square [-0.01, 1.01]^2 with four circular holes of
/// `per_hole` vertices each.
fn domain(per_hole: usize) -> (Vec<DVec2>, Vec<[u32; 2]>) {
    let mut pts = vec![
        DVec2::new(-0.01, -0.01),
        DVec2::new(1.01, -0.01),
        DVec2::new(1.01, 1.01),
        DVec2::new(-0.01, 1.01),
    ];
    let mut segs = vec![[0, 1], [1, 2], [2, 3], [3, 0]];
    for c in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)] {
        let first = pts.len() as u32;
        circle(
            DVec2::new(c.0, c.1),
            0.15,
            per_hole,
            first,
            &mut pts,
            &mut segs,
        );
    }
    (pts, segs)
}

/// `n` points in all: the domain's loops (1 % of them, as constraints) plus random points in
/// the unit square kept off the hole boundaries.
fn cdt_input(n: usize, seed: u64) -> (Vec<DVec2>, Vec<[u32; 2]>) {
    let (mut pts, segs) = domain((n / 400).max(8));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    while pts.len() < n {
        let p = DVec2::new(rng.gen(), rng.gen());
        let off_loops = [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)]
            .iter()
            .all(|&(x, y)| ((p - DVec2::new(x, y)).length() - 0.15).abs() > 1e-3);
        if off_loops {
            pts.push(p);
        }
    }
    (pts, segs)
}

/// A closed wiggly curve of `n` segments (star-shaped, 7 lobes) in the unit square.
fn curve(n: usize) -> (Vec<DVec2>, Vec<[u32; 2]>) {
    let pts = (0..n)
        .map(|k| {
            let t = TAU * k as f64 / n as f64;
            let r = 0.3 + 0.1 * (7.0 * t).sin();
            DVec2::new(0.5, 0.5) + r * DVec2::new(t.cos(), t.sin())
        })
        .collect();
    let segs = (0..n as u32).map(|k| [k, (k + 1) % n as u32]).collect();
    (pts, segs)
}

/// `side`² queries on a grid over [-0.1, 1.1]², row by row (coherent order).
fn grid_queries(side: usize) -> Vec<DVec3> {
    let h = 1.2 / side as f64;
    let mut q = Vec::with_capacity(side * side);
    for j in 0..side {
        for i in 0..side {
            q.push(DVec3::new(
                -0.1 + h * (i as f64 + 0.5),
                -0.1 + h * (j as f64 + 0.5),
                0.0,
            ));
        }
    }
    q
}

type Case = (String, Box<dyn Fn(Backend) -> Result<String, String>>);

fn cases() -> Vec<Case> {
    let mut cases: Vec<Case> = Vec::new();

    for n in [100_000usize, 1_000_000] {
        let (pts, segs) = cdt_input(n, 1);
        cases.push((
            format!("cdt {n:.0e} pts, {} constraints", segs.len()),
            Box::new(move |b: Backend| {
                let k = b.constrained_triangulator().map_err(|e| e.to_string())?;
                let out = k
                    .triangulate(&Cdt2Input {
                        points: &pts,
                        segments: &segs,
                        crossing: CrossingPolicy::Reject,
                        inside_only: true,
                        refinement: None,
                    })
                    .map_err(|e| e.to_string())?;
                Ok(format!("{} tri", black_box(out).triangles.len()))
            }),
        ));
    }

    {
        let (pts, segs) = domain(400);
        let max_edge = 0.0062;
        cases.push((
            format!("refine 20deg, max_edge {max_edge}"),
            Box::new(move |b: Backend| {
                let k = b.constrained_triangulator().map_err(|e| e.to_string())?;
                let out = k
                    .triangulate(&Cdt2Input {
                        points: &pts,
                        segments: &segs,
                        crossing: CrossingPolicy::Reject,
                        inside_only: true,
                        refinement: Some(Refinement {
                            min_angle_deg: 20.0,
                            max_edge,
                        }),
                    })
                    .map_err(|e| e.to_string())?;
                Ok(format!("{} tri", black_box(out).triangles.len()))
            }),
        ));
    }

    for m in [10_000usize, 100_000] {
        for shuffled in [false, true] {
            let (pts, segs) = curve(m);
            let mut queries = grid_queries(1000);
            if shuffled {
                queries.shuffle(&mut ChaCha8Rng::seed_from_u64(2));
            }
            let order = if shuffled { "random" } else { "coherent" };
            cases.push((
                format!("closest 1e6 q, {m:.0e} seg, {order}"),
                Box::new(move |b: Backend| {
                    let idx = b
                        .closest_primitive()
                        .and_then(|k| k.segments_2d(&pts, &segs))
                        .map_err(|e| e.to_string())?;
                    let mut out = vec![Closest::default(); queries.len()];
                    idx.closest(&queries, &mut out).map_err(|e| e.to_string())?;
                    // Sum of distances to 6 digits: equal across backends when both are right.
                    let sum: f64 = black_box(&out).iter().map(|c| c.distance).sum();
                    Ok(format!("sum d {sum:.6e}"))
                }),
            ));
        }
    }

    {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts: Vec<DVec2> = (0..100_000)
            .map(|_| DVec2::new(rng.gen(), rng.gen()))
            .collect();
        cases.push((
            "delaunay+voronoi 1e5 pts".to_string(),
            Box::new(move |b: Backend| {
                let k = b.delaunay2().map_err(|e| e.to_string())?;
                let out = k.delaunay(&pts).map_err(|e| e.to_string())?;
                let out = black_box(out);
                Ok(format!(
                    "{} tri, {} vor",
                    out.triangles.len(),
                    out.voronoi.len()
                ))
            }),
        ));
    }
    cases
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `cargo test --all-targets` runs this binary without `--bench`: do nothing then.
    if !args.iter().any(|a| a == "--bench") {
        println!("kernels bench: run with `cargo bench --bench kernels -- [filter]`");
        return;
    }
    let filter = args.iter().find(|a| !a.starts_with("--")).cloned();
    let runs: usize = std::env::var("OVERMEND_BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    println!(
        "best of {runs} runs (1 run for a case over {SLOW_SECONDS} s), {} rayon threads",
        rayon::current_num_threads()
    );
    println!(
        "{:<42} {:>10} {:>10} {:>13}  output (cgal | native)",
        "case", "cgal s", "native s", "native/cgal"
    );
    for (name, run) in cases() {
        if filter.as_ref().is_some_and(|f| !name.contains(f.as_str())) {
            continue;
        }
        let t: Vec<Result<Timing, String>> = [Backend::Cgal, Backend::Native]
            .into_iter()
            .map(|b| best_of(runs, || run(b)))
            .collect();
        let secs = |r: &Result<Timing, String>| match r {
            Ok(t) => format!("{:.3}", t.seconds),
            Err(_) => "-".to_string(),
        };
        let what = |r: &Result<Timing, String>| match r {
            Ok(t) => t.output.clone(),
            Err(e) => format!("error: {e}"),
        };
        let ratio = match (&t[0], &t[1]) {
            (Ok(c), Ok(n)) => format!("{:.2}", n.seconds / c.seconds),
            _ => "-".to_string(),
        };
        println!(
            "{:<42} {:>10} {:>10} {:>13}  {} | {}",
            name,
            secs(&t[0]),
            secs(&t[1]),
            ratio,
            what(&t[0]),
            what(&t[1])
        );
    }
}

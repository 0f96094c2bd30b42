//! Re-merging the 30P30N four-component case after moving the slat, from kept prepared work,
//! against a fresh merge (every component prepared). Not part of the tests:
//! `cargo bench --bench motion`. Best of `OVERMEND_BENCH_RUNS` runs (default 3).

use std::path::Path;
use std::time::Instant;

use overmend::component::Motion;
use overmend::io::read_mesh;
use overmend::merge::{MergeOptions, MergeReport, Session};
use overmend::mesh::Mesh;

const INPUTS: [&str; 4] = ["background", "main", "slat", "flap"];

fn best<T>(runs: usize, mut f: impl FnMut(usize) -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for k in 0..runs.max(1) {
        let t = Instant::now();
        let r = f(k);
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(r);
    }
    (best, last.expect("at least one run"))
}

fn slat_motion(k: usize) -> Motion {
    Motion {
        angle_deg: if k % 2 == 0 { 4.0 } else { -4.0 },
        // The slat's trailing edge.
        pivot: Some([0.0086127498, 0.0023239582]),
        ..Motion::default()
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if !args.iter().any(|a| a == "--bench") {
        println!("motion bench: run with `cargo bench --bench motion`");
        return;
    }
    let runs: usize = std::env::var("OVERMEND_BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/30p30n/elements");
    let meshes: Vec<(String, Mesh)> = INPUTS
        .iter()
        .map(|n| {
            let p = dir.join(format!("30p30n_{n}.msh"));
            (n.to_string(), read_mesh(&p).expect("fixture"))
        })
        .collect();
    let session = || {
        let mut s = Session::new(MergeOptions::default());
        for (n, m) in &meshes {
            s.add(n.clone(), m.clone());
        }
        s
    };
    let (fresh, f) = best(runs, |k| {
        let mut s = session();
        s.set_motion(2, slat_motion(k));
        s.merge().expect("fresh merge")
    });
    // Kept prepared work and kept steps: the slat is step 2 of 3, so step 1 is reused.
    let mut kept = session().with_step_reuse();
    kept.merge().expect("first merge");
    let (remerge, r) = best(runs, |k| {
        kept.set_motion(2, slat_motion(k));
        kept.merge().expect("re-merge")
    });
    let prep: f64 = f.prepare.iter().map(|p| p.seconds).sum();
    let rep = MergeReport::new(&r);
    println!(
        "{:<52}{:>8.3} s",
        "fresh merge, slat moved (4 prepares)", fresh
    );
    println!(
        "{:<52}{:>8.3} s",
        "re-merge after moving the slat (0 prepares)", remerge
    );
    println!("{:<52}{:>8.3} s", "  prepare time in the fresh merge", prep);
    println!(
        "{:<52}{:>8.3} s",
        "  time saved (report)", rep.time_saved_seconds
    );
    println!(
        "{:<52}{:>8} of {}",
        "  steps reused (report)",
        rep.steps_reused,
        r.steps.len()
    );
    println!(
        "{:<52}{:>8.3}",
        "  re-merge / fresh (goal <= 0.2)",
        remerge / fresh
    );
}

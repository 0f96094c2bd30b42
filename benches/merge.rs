//! The 30P30N four-component merge (background, main, slat, flap) with each kernel, time per
//! stage, and the I/O floor (reading the four inputs, writing the output) in the same run.
//! Not part of the tests: `cargo bench --bench merge`. Best of `OVERMEND_BENCH_RUNS` runs
//! (default 3). Results: BENCHMARKS.md.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use overmend::io::{read_mesh, write_mesh};
use overmend::kernels::Backend;
use overmend::merge::{merge_many, MergeOptions, MergedMany};
use overmend::mesh::Mesh;

const INPUTS: [&str; 4] = ["background", "main", "slat", "flap"];

fn paths() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/30p30n/elements");
    INPUTS
        .iter()
        .map(|n| dir.join(format!("30p30n_{n}.msh")))
        .collect()
}

fn read_all(paths: &[PathBuf]) -> Vec<(String, Mesh)> {
    paths
        .iter()
        .zip(INPUTS)
        .map(|(p, n)| {
            let m = read_mesh(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (n.to_string(), m)
        })
        .collect()
}

/// Best of `runs`, returning the last result too.
fn best<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let r = f();
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(r);
    }
    (best, last.expect("at least one run"))
}

/// Per-stage seconds summed over the steps, keyed "step k (+name): stage" and "total: stage".
fn stages(m: &MergedMany) -> BTreeMap<String, f64> {
    let mut s = BTreeMap::new();
    for (k, step) in m.steps.iter().enumerate() {
        for t in &step.times {
            s.insert(
                format!("step {} (+{}): {}", k + 1, m.names[k + 1], t.stage),
                t.seconds,
            );
            *s.entry(format!("total: {}", t.stage)).or_insert(0.0) += t.seconds;
        }
    }
    s
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `cargo test --all-targets` runs this binary without `--bench`: do nothing then.
    if !args.iter().any(|a| a == "--bench") {
        println!("merge bench: run with `cargo bench --bench merge`");
        return;
    }
    let runs: usize = std::env::var("OVERMEND_BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let paths = paths();
    let dir = tempfile::tempdir().expect("temporary directory");
    let out_path = dir.path().join("30p30n_merged.msh");

    let (read_s, comps) = best(runs, || read_all(&paths));
    let cells_in: usize = comps.iter().map(|(_, m)| m.cells.len()).sum();
    println!(
        "30P30N, 4 components, {cells_in} cells in; best of {runs} runs, {} rayon threads",
        rayon::current_num_threads()
    );

    let mut results = Vec::new();
    for backend in [Backend::Cgal, Backend::Native] {
        let opts = MergeOptions {
            backend,
            ..MergeOptions::default()
        };
        // Best run by total merge time; its stage times are the ones reported.
        let mut best_total = f64::INFINITY;
        let mut best_run = None;
        for _ in 0..runs.max(1) {
            let comps = comps.clone();
            let t = Instant::now();
            match merge_many(comps, &opts) {
                Ok(m) => {
                    let s = t.elapsed().as_secs_f64();
                    if s < best_total {
                        best_total = s;
                        best_run = Some(m);
                    }
                }
                Err(e) => {
                    println!("{backend:?}: merge failed: {e}");
                    break;
                }
            }
        }
        if let Some(m) = best_run {
            results.push((backend, best_total, m));
        }
    }
    let Some((_, _, first)) = results.first() else {
        println!("no merge succeeded");
        return;
    };
    let (write_s, ()) = best(runs, || {
        write_mesh(first.mesh(), &out_path).unwrap_or_else(|e| panic!("write: {e}"))
    });
    let floor = read_s + write_s;
    println!(
        "I/O floor: read 4 inputs {read_s:.3} s + write output ({} cells, .msh 4.1) {write_s:.3} s = {floor:.3} s",
        first.mesh().cells.len()
    );

    let per: Vec<BTreeMap<String, f64>> = results.iter().map(|(_, _, m)| stages(m)).collect();
    let mut keys: Vec<&String> = per.iter().flat_map(|s| s.keys()).collect();
    keys.sort();
    keys.dedup();
    print!("{:<46}", "stage (s)");
    for (b, _, _) in &results {
        print!(" {:>10}", format!("{b:?}"));
    }
    println!();
    for k in keys {
        print!("{k:<46}");
        for s in &per {
            print!(
                " {:>10}",
                s.get(k).map_or("-".into(), |v| format!("{v:.3}"))
            );
        }
        println!();
    }
    print!("{:<46}", "merge total (merge_many)");
    for (_, t, _) in &results {
        print!(" {t:>10.3}");
    }
    println!();
    print!("{:<46}", "output cells");
    for (_, _, m) in &results {
        print!(" {:>10}", m.mesh().cells.len());
    }
    println!();
    print!("{:<46}", "merge / I/O floor (goal <= 3)");
    for (_, t, _) in &results {
        print!(" {:>10.2}", t / floor);
    }
    println!();
    print!("{:<46}", "(read + merge + write) / I/O floor");
    for (_, t, _) in &results {
        print!(" {:>10.2}", (t + floor) / floor);
    }
    println!();
    if let [(_, c, _), (_, n, _)] = &results[..] {
        println!("native / cgal, whole merge: {:.2}", n / c);
    }
}

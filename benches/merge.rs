//! The 30P30N four-component merge (background, main, slat, flap): each kernel, 2 and 1
//! rayon threads, time per stage, the I/O floor (reading the four inputs, writing the
//! output), peak memory, and gmsh meshing the same configuration as one domain, all in one
//! run. Not part of the tests: `scripts/bench.sh` (generates the finer cases, then runs
//! `cargo bench --bench merge`); alone, `cargo bench --bench merge` does the fixtures only.
//! Results: BENCHMARKS.md.
//!
//! Every merge runs in a child process (this binary with `--child`), so that its peak
//! resident memory (VmHWM) is its own and the thread count (`RAYON_NUM_THREADS`) can differ.
//!
//! Environment:
//! - `OVERMEND_BENCH_CASES`: `name=dir,...`, each dir holding `30p30n_{background,main,slat,
//!   flap}.msh` (default: `base=` the fixtures);
//! - `OVERMEND_BENCH_GMSH`: `name=scale:file.geo,...`: gmsh meshes the single-domain `.geo`
//!   at `-clscale scale`, compared with case `name`;
//! - `OVERMEND_BENCH_SCALING`: `small,large`: T(large)/T(small);
//! - `OVERMEND_BENCH_RUNS`: best of this many runs (default 3; a merge over 10 s runs once).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use overmend::io::{read_mesh, write_mesh};
use overmend::kernels::Backend;
use overmend::merge::{merge_many, MergeOptions, MergedMany};

const INPUTS: [&str; 4] = ["background", "main", "slat", "flap"];

/// One child's measurements.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
struct Run {
    threads: usize,
    cells_in: usize,
    cells_out: usize,
    points_out: usize,
    read: f64,
    merge: f64,
    write: f64,
    /// Per-stage seconds, keyed "step k (+name): stage" and "total: stage".
    stages: BTreeMap<String, f64>,
    /// Peak resident set of the child, KiB.
    hwm_kb: u64,
    /// Over the steps: input nodes (background + overset) and seconds of the blanking by D
    /// with its clean-up sweeps.
    blank_nodes: usize,
    blank_seconds: f64,
}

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

fn vm_hwm_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

/// `--child DIR KERNEL OUT`: read, merge, write once; print the Run as JSON.
fn child(dir: &Path, kernel: &str, out: &Path) {
    let backend = match kernel {
        "cgal" => Backend::Cgal,
        _ => Backend::Native,
    };
    let t = Instant::now();
    let comps: Vec<(String, overmend::mesh::Mesh)> = INPUTS
        .iter()
        .map(|n| {
            let p = dir.join(format!("30p30n_{n}.msh"));
            let m = read_mesh(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            (n.to_string(), m)
        })
        .collect();
    let read = t.elapsed().as_secs_f64();
    let cells_in = comps.iter().map(|(_, m)| m.cells.len()).sum();
    let opts = MergeOptions {
        backend,
        ..MergeOptions::default()
    };
    let t = Instant::now();
    let m = merge_many(comps, &opts).unwrap_or_else(|e| panic!("merge: {e}"));
    let merge = t.elapsed().as_secs_f64();
    let t = Instant::now();
    write_mesh(m.mesh(), out).unwrap_or_else(|e| panic!("write: {e}"));
    let write = t.elapsed().as_secs_f64();
    let run = Run {
        threads: rayon::current_num_threads(),
        cells_in,
        cells_out: m.mesh().cells.len(),
        points_out: m.mesh().points.len(),
        read,
        merge,
        write,
        stages: stages(&m),
        hwm_kb: vm_hwm_kb(),
        blank_nodes: m
            .steps
            .iter()
            .map(|s| s.background.points.len() + s.overset.points.len())
            .sum(),
        blank_seconds: m.steps.iter().map(|s| s.outcome.blank_seconds).sum(),
    };
    println!("RESULT {}", serde_json::to_string(&run).expect("json"));
}

fn spawn(dir: &Path, kernel: &str, threads: usize, out: &Path) -> Option<Run> {
    let me = std::env::current_exe().expect("own path");
    let o = Command::new(me)
        .arg("--child")
        .arg(dir)
        .arg(kernel)
        .arg(out)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()
        .expect("spawn child");
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text.lines().find_map(|l| l.strip_prefix("RESULT "));
    match line {
        Some(l) if o.status.success() => serde_json::from_str(l).ok(),
        _ => {
            println!(
                "  {kernel} x{threads}: child failed: {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            None
        }
    }
}

/// Best of `runs` children (once if the first takes over 10 s): the minimum of each time.
fn best(dir: &Path, kernel: &str, threads: usize, out: &Path, runs: usize) -> Option<Run> {
    let mut b: Option<Run> = None;
    for i in 0..runs.max(1) {
        let r = spawn(dir, kernel, threads, out)?;
        let slow = r.merge > 10.0;
        b = Some(match b {
            None => r,
            Some(mut b) => {
                if r.merge < b.merge {
                    b.stages = r.stages.clone();
                }
                b.merge = b.merge.min(r.merge);
                b.read = b.read.min(r.read);
                b.write = b.write.min(r.write);
                b.hwm_kb = b.hwm_kb.max(r.hwm_kb);
                b
            }
        });
        if slow && i == 0 {
            break;
        }
    }
    b
}

/// gmsh meshing the single-domain .geo: (seconds, nodes, elements of dimension 2).
fn gmsh(geo: &Path, scale: &str, out: &Path, runs: usize) -> Option<(f64, usize, usize)> {
    let mut bestt = f64::INFINITY;
    for i in 0..runs.max(1) {
        let t = Instant::now();
        let st = Command::new("gmsh")
            .args(["-2", "-clscale", scale, "-format", "msh22", "-v", "1"])
            .arg(geo)
            .arg("-o")
            .arg(out)
            .output()
            .ok()?;
        let s = t.elapsed().as_secs_f64();
        if !st.status.success() {
            println!("gmsh failed on {}", geo.display());
            return None;
        }
        bestt = bestt.min(s);
        if s > 10.0 && i == 0 {
            break;
        }
    }
    let m = read_mesh(out).ok()?;
    Some((bestt, m.points.len(), m.cells.len()))
}

fn env_list(name: &str) -> Vec<(String, String)> {
    std::env::var(name)
        .unwrap_or_default()
        .split(',')
        .filter_map(|kv| {
            let (k, v) = kv.split_once('=')?;
            Some((k.trim().to_string(), v.trim().to_string()))
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(i) = args.iter().position(|a| a == "--child") {
        let a = &args[i + 1..];
        child(Path::new(&a[0]), &a[1], Path::new(&a[2]));
        return;
    }
    // `cargo test --all-targets` runs this binary without `--bench`: do nothing then.
    if !args.iter().any(|a| a == "--bench") {
        println!("merge bench: run with `scripts/bench.sh` or `cargo bench --bench merge`");
        return;
    }
    let runs: usize = std::env::var("OVERMEND_BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/30p30n/elements");
    let mut cases: Vec<(String, PathBuf)> = env_list("OVERMEND_BENCH_CASES")
        .into_iter()
        .map(|(k, v)| (k, PathBuf::from(v)))
        .collect();
    if cases.is_empty() {
        cases.push(("base".into(), fixtures));
    }
    let gmsh_cases: BTreeMap<String, String> =
        env_list("OVERMEND_BENCH_GMSH").into_iter().collect();
    let tmp = tempfile::tempdir().expect("temporary directory");
    println!(
        "30P30N merge, 4 components; best of {runs} runs (1 for a merge over 10 s); each merge \
         in its own process"
    );
    let configs = [("cgal", 2), ("native", 2), ("cgal", 1), ("native", 1)];
    let mut totals: BTreeMap<String, f64> = BTreeMap::new();
    let mut cells: BTreeMap<String, usize> = BTreeMap::new();
    for (name, dir) in &cases {
        let out = tmp.path().join(format!("{name}_merged.msh"));
        let results: Vec<(String, Run)> = configs
            .iter()
            .filter_map(|&(k, t)| Some((format!("{k} x{t}"), best(dir, k, t, &out, runs)?)))
            .collect();
        let Some((_, first)) = results.first() else {
            println!("case {name}: no merge succeeded");
            continue;
        };
        println!(
            "\n== case {name} ({}): {} cells in, {} cells / {} points out",
            dir.display(),
            first.cells_in,
            first.cells_out,
            first.points_out
        );
        let floor_of = |r: &Run| r.read + r.write;
        print!("{:<46}", "");
        for (c, _) in &results {
            print!(" {c:>11}");
        }
        println!();
        let row = |label: &str, f: &dyn Fn(&Run) -> String| {
            print!("{label:<46}");
            for (_, r) in &results {
                print!(" {:>11}", f(r));
            }
            println!();
        };
        row("read 4 inputs (s)", &|r| format!("{:.3}", r.read));
        row("write output .msh 4.1 (s)", &|r| format!("{:.3}", r.write));
        row("I/O floor = read + write (s)", &|r| {
            format!("{:.3}", floor_of(r))
        });
        let mut keys: Vec<&String> = results.iter().flat_map(|(_, r)| r.stages.keys()).collect();
        keys.sort();
        keys.dedup();
        for k in keys {
            row(k, &|r| {
                r.stages.get(k).map_or("-".into(), |v| format!("{v:.3}"))
            });
        }
        row("merge total (merge_many, s)", &|r| {
            format!("{:.3}", r.merge)
        });
        row("merge / I/O floor (goal <= 3)", &|r| {
            format!("{:.2}", r.merge / floor_of(r))
        });
        row("blanking (s; by D + clean-up, all steps)", &|r| {
            format!("{:.3}", r.blank_seconds)
        });
        // TIOGA (Exawind's overset connectivity) blanks about 1e6 nodes per second per core.
        row("blanking, input nodes / s / thread (TIOGA ~1e6)", &|r| {
            format!(
                "{:.2e}",
                r.blank_nodes as f64 / r.blank_seconds.max(1e-12) / r.threads as f64
            )
        });
        row("peak RSS (MiB)", &|r| {
            format!("{:.0}", r.hwm_kb as f64 / 1024.0)
        });
        row("peak RSS per 1e6 cells in (MiB)", &|r| {
            format!(
                "{:.0}",
                r.hwm_kb as f64 / 1024.0 / (r.cells_in as f64 / 1e6)
            )
        });
        let get = |c: &str| results.iter().find(|(n, _)| n == c).map(|(_, r)| r);
        for k in ["cgal", "native"] {
            if let (Some(a), Some(b)) = (get(&format!("{k} x1")), get(&format!("{k} x2"))) {
                println!("{k}: merge 1 thread / 2 threads: {:.2}", a.merge / b.merge);
            }
        }
        if let (Some(c), Some(n)) = (get("cgal x2"), get("native x2")) {
            println!(
                "native / cgal, whole merge (2 threads): {:.2}",
                n.merge / c.merge
            );
        }
        if let Some(spec) = gmsh_cases.get(name) {
            let (scale, geo) = spec.split_once(':').unwrap_or(("1", spec));
            let gout = tmp.path().join(format!("{name}_single.msh"));
            if let Some((g, np, nc)) = gmsh(Path::new(geo), scale, &gout, runs) {
                println!("gmsh, one domain (-clscale {scale}): {g:.3} s, {np} points, {nc} cells");
                for (c, r) in &results {
                    println!(
                        "  {c}: merge / gmsh {:.3} (goal <= 0.1); (read + merge + write) / gmsh {:.3}",
                        r.merge / g,
                        (r.merge + floor_of(r)) / g
                    );
                }
            }
        }
        for (c, r) in &results {
            totals.insert(format!("{name} {c}"), r.merge);
        }
        cells.insert(name.clone(), first.cells_in);
    }
    let scaling = std::env::var("OVERMEND_BENCH_SCALING").unwrap_or_default();
    if let Some((a, b)) = scaling.split_once(',') {
        if let (Some(&na), Some(&nb)) = (cells.get(a), cells.get(b)) {
            println!(
                "\n== scaling {a} -> {b}: cells in x{:.2}",
                nb as f64 / na as f64
            );
            for (c, _) in configs.iter().map(|&(k, t)| (format!("{k} x{t}"), ())) {
                if let (Some(ta), Some(tb)) = (
                    totals.get(&format!("{a} {c}")),
                    totals.get(&format!("{b} {c}")),
                ) {
                    // A power law T ~ n^p through the two points, read at x4 cells.
                    let ratio = nb as f64 / na as f64;
                    let p = (tb / ta).ln() / ratio.ln();
                    println!(
                        "  {c}: T({b})/T({a}) = {:.2}; exponent {p:.2}; at x4 cells {:.2} \
                         (goal <= 4.5)",
                        tb / ta,
                        4f64.powf(p)
                    );
                }
            }
        }
    }
}

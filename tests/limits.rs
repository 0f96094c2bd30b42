//! Resource limits: `--threads` changes nothing in the output, and `--max-memory` refuses a
//! merge whose up-front estimate exceeds it, the estimate being within a small factor of the
//! peak memory a real merge measures (getrusage of the child process).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::fixture;
use overmend::io::read_mesh;
use overmend::merge::MergeOptions;
use overmend::resources::estimate_merge;

fn thirty(names: &[&str]) -> Vec<PathBuf> {
    names
        .iter()
        .map(|n| fixture(&format!("30p30n/elements/30p30n_{n}.msh")))
        .collect()
}

const FOUR: [&str; 4] = ["background", "main", "slat", "flap"];

fn overmend(inputs: &[PathBuf], out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_overmend"));
    c.arg("merge")
        .args(inputs)
        .arg("-o")
        .arg(out)
        .arg("--quiet")
        .args(extra);
    c
}

/// Runs to the end and returns (exit code, peak resident set in bytes) from wait4(2).
// The child is reaped by wait4 itself, which `Child::wait` cannot do with rusage.
#[allow(clippy::zombie_processes)]
fn peak_rss(mut cmd: Command) -> (i32, f64) {
    let child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: plain wait4 on our own child, with valid out-pointers; the Child handle is
    // never waited for afterwards.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = unsafe { libc::wait4(child.id() as i32, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as i32);
    assert!(libc::WIFEXITED(status), "status {status}");
    // Linux reports ru_maxrss in KiB.
    (libc::WEXITSTATUS(status), usage.ru_maxrss as f64 * 1024.0)
}

fn components(paths: &[PathBuf]) -> Vec<(String, overmend::Mesh)> {
    paths
        .iter()
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            (name, read_mesh(p).unwrap())
        })
        .collect()
}

#[test]
fn one_and_two_threads_give_byte_identical_output() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = thirty(&FOUR);
    let mut runs = Vec::new();
    // The flag wins over RAYON_NUM_THREADS (set to the other count).
    for (threads, env) in [("1", "2"), ("2", "1")] {
        let out = dir.path().join(format!("t{threads}.msh"));
        let o = overmend(&inputs, &out, &["--threads", threads, "--max-memory", "2G"])
            .env("RAYON_NUM_THREADS", env)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        runs.push(std::fs::read(&out).unwrap());
    }
    assert!(runs[0].len() > 1_000_000, "a real mesh");
    assert!(runs[0] == runs[1], "--threads 1 and --threads 2 differ");
}

#[test]
fn zero_threads_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let o = overmend(&thirty(&FOUR[..2]), &out, &["--threads", "0"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--threads"));
    assert!(!out.exists());
}

#[test]
fn a_merge_over_the_memory_limit_is_refused_before_it_starts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let inputs = thirty(&FOUR);
    let est = estimate_merge(&components(&inputs), &MergeOptions::default()).unwrap();
    // Just below the estimate: refused, naming the largest grid, both sizes and the fix.
    let limit = format!("{}K", (est.total_bytes / 1024.0) as u64 - 1);
    let o = overmend(&inputs, &out, &["--max-memory", &limit])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    let big = est.largest().unwrap();
    assert!(
        stderr.contains(&format!("component '{}'", big.component)),
        "{stderr}"
    );
    for needle in ["--max-memory", "--wall-spacing", "MiB", "leaves"] {
        assert!(stderr.contains(needle), "{needle}: {stderr}");
    }
    assert!(!out.exists());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // The three bodies are merged into the background in steps 1-3; the background of the
    // last step carries all their walls and has the largest grid.
    assert_eq!(big.step, 3, "{:?}", est.grids);
    // A bad size is a usage error.
    let o = overmend(&inputs, &out, &["--max-memory", "lots"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a size"));
}

#[test]
fn the_estimate_is_within_a_small_factor_of_the_measured_peak() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = thirty(&FOUR);
    let comps = components(&inputs);
    let mut ratios = Vec::new();
    // Default spacing, and a wall spacing fine enough that the quadtrees dominate.
    for spacing in [None, Some(2e-4)] {
        let mut opts = MergeOptions::default();
        let mut extra = vec!["--threads".to_string(), "1".to_string()];
        if let Some(h) = spacing {
            opts.prepare.grid.wall_spacing = overmend::auxgrid::piercing::Spacing::Fixed(h);
            extra.extend(["--wall-spacing".to_string(), h.to_string()]);
        }
        let est = estimate_merge(&comps, &opts).unwrap().total_bytes;
        let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        let (code, peak) = peak_rss(overmend(&inputs, &dir.path().join("m.msh"), &extra));
        assert_eq!(code, 0);
        ratios.push((spacing, est / peak, est, peak));
    }
    eprintln!("(spacing, estimate/peak, estimate, peak): {ratios:?}");
    for &(s, r, _, _) in &ratios {
        assert!(
            (1.0 / 3.0..=3.0).contains(&r),
            "{s:?}: estimate/peak {r:.2}"
        );
    }
    // It follows the refinement: the finer spacing needs more, in both.
    assert!(
        ratios[1].2 > 1.5 * ratios[0].2 && ratios[1].3 > 1.5 * ratios[0].3,
        "{ratios:?}"
    );
}

/// 3D: the estimate (450 B per input cell + 24 MiB, fitted on the sphere benchmark) refuses a
/// limit below it before any work, naming the largest input, and stays within a small factor
/// of the peak memory a real 3D merge measures.
#[test]
#[cfg(all(feature = "cgal", feature = "tetgen"))] // the 3D merge needs both
fn a_3d_merge_over_the_memory_limit_is_refused_and_the_estimate_is_close() {
    use overmend::resources::{BASE_BYTES_3D, BYTES_PER_CELL_3D};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let inputs: Vec<PathBuf> = ["box_tet.msh", "sphere_overset.msh"]
        .iter()
        .map(|n| fixture(&format!("sphere/{n}")))
        .collect();
    // The cell counts of tests/fixtures/sphere/README.md, not read here: a mesh held by
    // this process would count in every child's peak (Linux starts a forked child's maximum
    // resident set at its parent's, and the tests of this file run in parallel). The error
    // message below confirms them.
    let cells = 21_792 + 20_822;
    let largest = "box_tet";
    let est = BASE_BYTES_3D + BYTES_PER_CELL_3D * cells as f64;
    let limit = format!("{}K", (est / 1024.0) as u64 - 1);
    let o = overmend(&inputs, &out, &["--max-memory", &limit])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&format!("'{largest}'")), "{stderr}");
    assert!(
        stderr.contains(&format!("({cells} input cells")),
        "{stderr}"
    );
    assert!(
        stderr.contains("--max-memory") && stderr.contains("MiB"),
        "{stderr}"
    );
    assert!(!out.exists());
    // Just above: it runs, and the peak is within a factor 2 of the estimate either way.
    let limit = format!("{}K", (est / 1024.0) as u64 + 1);
    let o = overmend(&inputs, &out, &["--max-memory", &limit])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (code, peak) = peak_rss(overmend(&inputs, &out, &["--max-memory", &limit]));
    assert_eq!(code, 0);
    let r = est / peak;
    assert!(
        (0.5..=2.0).contains(&r),
        "estimate {est} / peak {peak} = {r}"
    );
}

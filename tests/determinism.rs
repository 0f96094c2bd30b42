//! The same inputs give byte-identical output whatever the thread count, with either kernel
//! set, the `--debug-dir` dumps included (CGAL's Delaunay edge order once changed with the
//! thread count and renumbered the slat's quadtree there). Each run is a separate process,
//! so hash-seed dependence would show as well.

mod common;

use std::path::Path;
use std::process::Command;

use common::fixture;

fn merge(kernel: &str, threads: usize, out: &Path, debug: &Path) {
    let f = |r: &str| fixture(&format!("30p30n/elements/{r}"));
    let o = Command::new(env!("CARGO_BIN_EXE_overmend"))
        .env("RAYON_NUM_THREADS", threads.to_string())
        .arg("merge")
        .arg(f("30p30n_background.msh"))
        .arg(f("30p30n_main.msh"))
        .arg(f("30p30n_slat.msh"))
        .args(["--quiet", "--kernel", kernel, "-o"])
        .arg(out)
        .arg("--debug-dir")
        .arg(debug)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{kernel}, {threads} threads: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn merged_mesh_is_byte_identical_for_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let kernels: &[&str] = if cfg!(feature = "cgal") {
        &["cgal", "native"]
    } else {
        &["native"]
    };
    for kernel in kernels {
        let runs: Vec<Vec<u8>> = [1, 2, 2]
            .iter()
            .enumerate()
            .map(|(k, &t)| {
                let out = dir.path().join(format!("{kernel}_{k}.msh"));
                let debug = dir.path().join(format!("{kernel}_{k}_debug"));
                merge(kernel, t, &out, &debug);
                let mut bytes = std::fs::read(&out).unwrap();
                let mut dumps: Vec<_> = std::fs::read_dir(&debug)
                    .unwrap()
                    .map(|e| e.unwrap().path())
                    .collect();
                dumps.sort();
                assert!(dumps.len() >= 8, "{kernel}: debug dumps of two steps");
                for d in dumps {
                    bytes.extend(d.file_name().unwrap().as_encoded_bytes());
                    bytes.extend(std::fs::read(&d).unwrap());
                }
                bytes
            })
            .collect();
        assert!(runs[0].len() > 100_000, "{kernel}: a real mesh");
        assert!(runs[0] == runs[1], "{kernel}: 1 vs 2 threads differ");
        assert!(runs[1] == runs[2], "{kernel}: two 2-thread runs differ");
    }
}

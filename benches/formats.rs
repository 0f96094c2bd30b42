//! Read and write speed of every format (issue 13's "against the gmsh binary reader on the
//! same mesh"): one 3D mesh (`OVERMEND_BENCH_MESH`, a gmsh binary `.msh` made by gmsh; see
//! scripts/bench_io.sh) is read from gmsh binary (the baseline), then written to and read
//! back from each format, best of `OVERMEND_BENCH_RUNS` (default 3) runs each, all in one
//! process and one run. Prints a Markdown table for BENCHMARKS.md. Not part of the tests.

use std::path::{Path, PathBuf};
use std::time::Instant;

use overmend::io::{read_mesh, write_mesh};

fn best(runs: usize, mut f: impl FnMut()) -> f64 {
    (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn size(p: &Path) -> u64 {
    if p.is_dir() {
        std::fs::read_dir(p.join("constant/polyMesh"))
            .map(|d| {
                d.filter_map(|e| e.ok()?.metadata().ok())
                    .map(|m| m.len())
                    .sum()
            })
            .unwrap_or(0)
    } else {
        std::fs::metadata(p).map(|m| m.len()).unwrap_or(0)
    }
}

fn main() {
    let Some(src) = std::env::var_os("OVERMEND_BENCH_MESH").map(PathBuf::from) else {
        eprintln!("set OVERMEND_BENCH_MESH to a gmsh binary .msh (scripts/bench_io.sh does)");
        return;
    };
    let runs: usize = std::env::var("OVERMEND_BENCH_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let mut mesh = None;
    let base = best(runs, || {
        mesh = Some(read_mesh(&src).expect("the benchmark mesh reads"))
    });
    let mesh = mesh.expect("read");
    let dir = tempfile::tempdir().expect("temp dir");
    println!(
        "mesh: {} ({} cells, {} points, {} boundary faces); best of {runs}",
        src.display(),
        mesh.cells.len(),
        mesh.points.len(),
        mesh.boundary.len()
    );
    println!("\n| format | write (s) | read (s) | read / gmsh binary read | size (MB) |");
    println!("|---|---|---|---|---|");
    println!(
        "| gmsh 2.2 binary (gmsh's file, baseline) | — | {base:.3} | 1.00 | {:.1} |",
        size(&src) as f64 / 1e6
    );
    for (label, name) in [
        ("gmsh 4.1 ASCII", "m.msh"),
        ("VTK XML (.vtu)", "m.vtu"),
        ("SU2", "m.su2"),
        ("AFLR3 ASCII (.ugrid)", "m.ugrid"),
        ("AFLR3 binary (.b8.ugrid)", "m.b8.ugrid"),
        ("CGNS (HDF5)", "m.cgns"),
        ("OpenFOAM polyMesh (ASCII)", "case/"),
    ] {
        let p = dir.path().join(name);
        let w = best(runs, || write_mesh(&mesh, &p).expect("write"));
        let mut back = None;
        let r = best(runs, || back = Some(read_mesh(&p).expect("read back")));
        let back = back.expect("read");
        assert_eq!(back.cells.len(), mesh.cells.len(), "{label}");
        println!(
            "| {label} | {w:.3} | {r:.3} | {:.2} | {:.1} |",
            r / base,
            size(&p) as f64 / 1e6
        );
    }
}

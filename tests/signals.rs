//! Nothing lost: a run interrupted by SIGINT/SIGTERM at any moment, or one that fails, leaves
//! either no output at all or every output complete and valid, and never a temporary file.
//! The real binary merges the four 30P30N components while signals arrive at seeded random
//! delays spread over the whole run.

mod common;

use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use common::{assert_valid, fixture};
use overmend::io::{atomic_write, read_mesh, OutputBatch};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OUTPUTS: [&str; 3] = ["merged.msh", "report.json", "picture.png"];

fn merge_command(dir: &Path) -> Command {
    let f = |r: &str| fixture(&format!("30p30n/elements/30p30n_{r}.msh"));
    let mut c = Command::new(env!("CARGO_BIN_EXE_overmend"));
    c.arg("merge")
        .args(["background", "main", "slat", "flap"].map(f))
        .arg("-o")
        .arg(dir.join(OUTPUTS[0]))
        .arg("--report")
        .arg(dir.join(OUTPUTS[1]))
        .arg("--picture")
        .arg(dir.join(OUTPUTS[2]))
        .arg("--quiet")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Every output present, each read back and checked: the mesh valid with the report's cell
/// count, the report JSON, the picture a decodable PNG.
fn assert_complete(dir: &Path, what: &str) {
    let mut want: Vec<String> = OUTPUTS.iter().map(|s| s.to_string()).collect();
    want.sort();
    assert_eq!(entries(dir), want, "{what}");
    let mesh = read_mesh(&dir.join(OUTPUTS[0])).unwrap();
    assert_valid(&mesh, what);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join(OUTPUTS[1])).unwrap()).unwrap();
    assert_eq!(
        report["cells"].as_u64(),
        Some(mesh.cells.len() as u64),
        "{what}"
    );
    let png = png::Decoder::new(std::fs::File::open(dir.join(OUTPUTS[2])).unwrap());
    let mut reader = png.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert!(info.width > 100 && info.height > 100, "{what}");
}

#[test]
fn interrupted_merges_leave_all_outputs_or_none_and_no_temporary_file() {
    let root = tempfile::tempdir().unwrap();
    // One uninterrupted run: its outputs are the reference and its duration spreads the
    // signal delays over the whole run (no assertion on time).
    let clean = root.path().join("clean");
    std::fs::create_dir(&clean).unwrap();
    let t0 = Instant::now();
    let out = merge_command(&clean).output().unwrap();
    let full = t0.elapsed();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_complete(&clean, "uninterrupted run");
    let reference = std::fs::read(clean.join(OUTPUTS[0])).unwrap();

    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let (mut none, mut all, mut handled) = (0, 0, 0);
    for run in 0..10 {
        let dir = root.path().join(format!("run{run}"));
        std::fs::create_dir(&dir).unwrap();
        let sig = if run % 2 == 0 {
            libc::SIGINT
        } else {
            libc::SIGTERM
        };
        let delay = full.mul_f64(rng.gen_range(0.0..1.3));
        let mut child = merge_command(&dir).spawn().unwrap();
        std::thread::sleep(delay);
        // SAFETY: kill(2) on our own child, which has not been waited for yet.
        assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
        let status = child.wait().unwrap();
        let mut stderr = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
        let what = format!("run {run}: signal {sig} after {delay:?}: {status:?}: {stderr}");
        // Exit status: success (finished first), 128 + signal (the handler), or killed by the
        // signal itself (it came before main() installed the handler).
        let by_handler = status.code() == Some(128 + sig);
        assert!(
            status.success() || by_handler || status.signal() == Some(sig),
            "{what}"
        );
        handled += usize::from(by_handler);
        let names = entries(&dir);
        assert!(
            names
                .iter()
                .all(|n| !n.starts_with('.') && !n.ends_with(".tmp")),
            "{what}: a temporary file is left: {names:?}"
        );
        if names.is_empty() {
            assert!(!status.success(), "{what}: success without output");
            none += 1;
        } else {
            assert_complete(&dir, &what);
            assert!(
                std::fs::read(dir.join(OUTPUTS[0])).unwrap() == reference,
                "{what}: the mesh differs from the uninterrupted run's"
            );
            all += 1;
        }
    }
    eprintln!("{none} runs left nothing, {all} every output; {handled} exits by the handler");
    // The delays cover the run: most signals land mid-run and are handled.
    assert!(handled >= 4 && none >= 4, "{none} empty, {handled} handled");
}

#[test]
fn a_merge_that_fails_after_writing_the_mesh_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let f = |r: &str| fixture(&format!("naca0012/naca0012_{r}.msh"));
    // The picture goes into a folder that does not exist: its write fails after the mesh's.
    let out = Command::new(env!("CARGO_BIN_EXE_overmend"))
        .arg("merge")
        .args([f("background"), f("nearbody")])
        .arg("-o")
        .arg(dir.path().join("merged.vtu"))
        .arg("--report")
        .arg(dir.path().join("report.json"))
        .arg("--picture")
        .arg(dir.path().join("missing/picture.png"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("picture.png"), "{stderr}");
    assert_eq!(entries(dir.path()), Vec::<String>::new(), "{stderr}");
}

#[test]
fn output_batch_renames_on_commit_and_removes_on_drop() {
    let dir = tempfile::tempdir().unwrap();
    let p: Vec<PathBuf> = ["a.txt", "b.txt"].map(|n| dir.path().join(n)).into();
    let write = |path: &Path, text: &'static str| {
        atomic_write(path, |w| w.write_all(text.as_bytes())).unwrap()
    };
    {
        let _batch = OutputBatch::begin();
        write(&p[0], "one");
        write(&p[1], "two");
        // Written, not yet in place: two temporary files beside the targets.
        let names = entries(dir.path());
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(names
            .iter()
            .all(|n| n.starts_with(".") && n.ends_with(".tmp")));
    } // dropped uncommitted
    assert_eq!(entries(dir.path()), Vec::<String>::new());

    let batch = OutputBatch::begin();
    write(&p[0], "one");
    let inner = OutputBatch::begin(); // joins the outer batch
    write(&p[1], "two");
    inner.commit().unwrap();
    assert_eq!(entries(dir.path()).len(), 2);
    assert!(
        !p[1].exists(),
        "the inner commit must wait for the outer one"
    );
    batch.commit().unwrap();
    assert_eq!(entries(dir.path()), vec!["a.txt", "b.txt"]);
    assert_eq!(std::fs::read_to_string(&p[1]).unwrap(), "two");

    // Outside a batch: in place at once, and a failing body leaves nothing.
    write(&p[0], "three");
    assert_eq!(std::fs::read_to_string(&p[0]).unwrap(), "three");
    let e = atomic_write(&dir.path().join("c.txt"), |w| {
        w.write_all(b"partial")?;
        Err(std::io::Error::other("disk full"))
    });
    assert!(e.is_err());
    assert_eq!(entries(dir.path()), vec!["a.txt", "b.txt"]);
    assert_eq!(overmend::signals::live_temp_count(), 0);
}

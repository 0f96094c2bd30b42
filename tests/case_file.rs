//! Case files (`overmend merge --case case.toml`): the bundled 30P30N case end to end
//! through the CLI (checked like every merge, and equal to the library's merge of the same
//! case), paths relative to the case file, flags over global keys, and bad case files.
#![cfg(feature = "cgal")]

mod common;
#[path = "common/merge_checks.rs"]
mod merge_checks;

use std::path::{Path, PathBuf};
use std::process::Command;

use overmend::case::Case;
use overmend::component::transform_mesh;
use overmend::io::read_mesh;
use overmend::merge::MergeOptions;

use common::{assert_valid, fixture};
use merge_checks::{assert_boundary_layers_kept, check_merged};

fn cli(args: &[&std::ffi::OsStr]) -> (Option<i32>, String) {
    let (code, _, stderr) =
        common::run_overmend(std::iter::once("merge".as_ref()).chain(args.iter().copied()));
    (code, stderr)
}

#[test]
fn bundled_30p30n_case_merges_through_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let case_path = fixture("30p30n/case.toml");
    let out = dir.path().join("merged.msh");
    let report = dir.path().join("report.json");
    let (code, err) = cli(&[
        "--case".as_ref(),
        case_path.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--report".as_ref(),
        report.as_os_str(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let names: Vec<&str> = json["components"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    // Ascending priority: the slat (2) before the flap (3) although written after it.
    assert_eq!(names, ["disc", "main", "slat", "flap"]);
    assert_eq!(json["components"][2]["motion"]["angle_deg"], 4.0);
    assert!(json["components"][3]["motion"].is_null());

    // The same case through the library, checked in full on the inputs as placed.
    let case = Case::load(&case_path).unwrap();
    let mut opts = MergeOptions::default();
    case.apply_options(&mut opts).unwrap();
    let mut session = case.session(opts).unwrap();
    let merged = session.merge().unwrap();
    let placed: Vec<_> = case
        .components
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let m = read_mesh(&c.mesh).unwrap();
            let rigid = session
                .motion(k)
                .resolve(session.component(k).unwrap())
                .unwrap();
            transform_mesh(&m, &rigid)
        })
        .collect();
    let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    let r = check_merged("30p30n case", &names, &placed, merged);
    assert_boundary_layers_kept(&r, "30p30n case", &[1, 2, 3]);

    // The CLI wrote that mesh.
    let got = read_mesh(&out).unwrap();
    let want = r.merged.mesh();
    assert_valid(&got, "cli case output");
    assert_eq!(got.cells, want.cells);
    assert_eq!(got.points.len(), want.points.len());
    let worst = got
        .points
        .iter()
        .zip(&want.points)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    assert!(worst <= 1e-12, "points differ by {worst}");
}

/// A case of two fixture components (absolute mesh paths) plus `extra` TOML, written into
/// `dir`.
fn write_case(dir: &Path, name: &str, top: &str, extra: &str) -> PathBuf {
    let bg = fixture("30p30n/elements/30p30n_background.msh");
    let main = fixture("30p30n/elements/30p30n_main.msh");
    let text = format!(
        "{top}\n[[component]]\nname = \"disc\"\nmesh = {:?}\n\n[[component]]\nname = \"main\"\n\
         mesh = {:?}\npriority = 1\n{extra}\n",
        bg.to_str().unwrap(),
        main.to_str().unwrap()
    );
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn outputs_are_relative_to_the_case_file_and_flags_override_them() {
    let dir = tempfile::tempdir().unwrap();
    let case = write_case(
        dir.path(),
        "two.toml",
        "output = \"out/two.vtu\"\nreport = \"two.json\"\nfringe = 0.01",
        "",
    );
    std::fs::create_dir(dir.path().join("out")).unwrap();
    // Run from another folder: paths follow the case file, not the working directory.
    let o = Command::new(env!("CARGO_BIN_EXE_overmend"))
        .current_dir(std::env::temp_dir())
        .args(["merge", "--quiet", "--case"])
        .arg(&case)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stderr.is_empty(), "--quiet");
    assert_valid(&read_mesh(&dir.path().join("out/two.vtu")).unwrap(), "two");
    assert!(dir.path().join("two.json").exists());
    // -o wins over `output`.
    let other = dir.path().join("other.msh");
    let (code, err) = cli(&[
        "--case".as_ref(),
        case.as_os_str(),
        "-o".as_ref(),
        other.as_os_str(),
        "--fringe".as_ref(),
        "0.02".as_ref(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    assert!(other.exists());
    // The case's global fringe, then the flag's, reach the merge options.
    let c = Case::load(&case).unwrap();
    let mut opts = MergeOptions::default();
    c.apply_options(&mut opts).unwrap();
    assert_eq!(opts.cut.fringe, Some(0.01));
    // A case and positional meshes together are refused by the argument parser.
    let (code, _) = cli(&[
        "--case".as_ref(),
        case.as_os_str(),
        fixture("30p30n/elements/30p30n_main.msh").as_os_str(),
        "-o".as_ref(),
        other.as_os_str(),
    ]);
    assert_eq!(code, Some(2));
}

/// The case is refused with exit code 2 and a message holding every needle (through the
/// CLI), and `Case::load` refuses it too.
fn assert_bad(case: &Path, needles: &[&str]) {
    let out = case.with_extension("msh");
    let (code, err) = cli(&[
        "--case".as_ref(),
        case.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    for n in needles {
        assert!(err.contains(n), "missing '{n}' in: {err}");
    }
    assert!(
        err.contains(case.file_name().unwrap().to_str().unwrap()),
        "{err}"
    );
    assert!(!out.exists());
    assert!(Case::load(case).is_err());
}

#[test]
fn bad_case_files_are_refused_naming_the_file_and_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // An unknown global key, with its line (file:line:).
    assert_bad(
        &write_case(d, "key.toml", "min_angel = 20.0", ""),
        &["unknown field `min_angel`", "key.toml:1:"],
    );
    // An unknown key in a component (line 10: the line after `priority = 1`).
    assert_bad(
        &write_case(d, "ckey.toml", "", "prio = 3"),
        &["unknown field `prio`", "ckey.toml:10:"],
    );
    assert_bad(
        &write_case(d, "motion.toml", "", "motion = { angel = 3.0 }"),
        &["unknown field `angel`"],
    );
    // A TOML syntax error, with its line.
    assert_bad(
        &write_case(d, "syntax.toml", "grading = = 0.3", ""),
        &["syntax.toml:1:"],
    );
    // A wrong type.
    assert_bad(
        &write_case(d, "type.toml", "", "priority = \"high\""),
        &["type.toml:10:"],
    );
    // A missing mesh file, named with the component.
    assert_bad(
        &write_case(
            d,
            "missing.toml",
            "",
            "\n[[component]]\nname = \"slat\"\nmesh = \"nowhere/slat.msh\"\npriority = 2",
        ),
        &["component 'slat'", "nowhere/slat.msh", "not found"],
    );
    // Two components with one name.
    let main = fixture("30p30n/elements/30p30n_main.msh");
    assert_bad(
        &write_case(
            d,
            "dup.toml",
            "",
            &format!(
                "\n[[component]]\nname = \"main\"\nmesh = {:?}",
                main.to_str().unwrap()
            ),
        ),
        &["two components are named 'main'"],
    );
    // A criterion that does not parse, or uses an unknown variable.
    assert_bad(
        &write_case(d, "crit.toml", "", "criterion = \"d_bg - (d_ov\""),
        &["component 'main'", "criterion expression"],
    );
    assert_bad(
        &write_case(d, "crit2.toml", "", "criterion = \"d_bg - d_wall\""),
        &["unknown variable 'd_wall'"],
    );
    assert_bad(
        &write_case(d, "gcrit.toml", "criterion = \"d_bg +\"", ""),
        &["criterion expression"],
    );
    // Hole-cutting keys on the background, a bad kernel, too few components.
    let bg_offset = write_case(d, "bgoff.toml", "", "");
    let text = std::fs::read_to_string(&bg_offset).unwrap().replacen(
        "name = \"disc\"",
        "name = \"disc\"\noffset = 0.1",
        1,
    );
    std::fs::write(&bg_offset, text).unwrap();
    assert_bad(&bg_offset, &["'disc' is the background"]);
    assert_bad(
        &write_case(d, "kernel.toml", "kernel = \"fast\"", ""),
        &["kernel 'fast'"],
    );
    let one = d.join("one.toml");
    std::fs::write(&one, "[[component]]\nmesh = \"a.msh\"\n").unwrap();
    assert_bad(&one, &["at least two [[component]]"]);
    // A case file that does not exist.
    let (code, err) = cli(&[
        "--case".as_ref(),
        d.join("absent.toml").as_os_str(),
        "-o".as_ref(),
        d.join("x.msh").as_os_str(),
    ]);
    assert_eq!(code, Some(2));
    assert!(err.contains("absent.toml"), "{err}");
}

//! The CGNS project's command-line tools (Debian `cgns-convert`), run by the format tests.

use std::process::Command;

/// True when `cgns-convert`'s tools are on PATH; under CI a missing tool fails the test
/// (scripts/setup.sh installs them), elsewhere the cross-check is skipped with a message.
pub fn have_cgns_tools() -> bool {
    let ok = Command::new("sh")
        .args([
            "-c",
            "command -v cgnscheck cgns_to_vtk cgns_to_aflr3 aflr3_to_cgns plot3d_to_cgns hdf2adf",
        ])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must have cgns-convert (scripts/setup.sh installs it)"
        );
        eprintln!("skipping: Debian's cgns-convert is not installed");
    }
    ok
}

/// Runs a tool that must succeed; its stdout and stderr.
pub fn run_tool(cmd: &mut Command) -> String {
    let out = cmd.output().expect("the tool runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{cmd:?}: {text}");
    text
}

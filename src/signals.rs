//! A clean exit on SIGINT, SIGTERM and SIGHUP: no partial output and no temporary file left.
//!
//! Every temporary output file of [`crate::io::atomic_write`] is registered here from its
//! creation until it is renamed over its target or removed, and both steps happen under one
//! lock. The handler is a thread (signal-hook forwards the signal to it, so nothing
//! async-signal-unsafe runs in the signal handler itself): it takes the same lock, removes
//! every registered file and exits with 128 + the signal number *while still holding the
//! lock*, so no rename and no new temporary file can follow the removal, and a batch of renames
//! ([`crate::io::OutputBatch`]) already under way finishes before the exit.
//!
//! Library users who install no handler lose nothing: the registry is then only bookkeeping.

use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live() -> MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding the lock leaves the list intact; keep using it.
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// The exit status after `signal`: the shell convention 128 + number (130 SIGINT, 143
/// SIGTERM, 129 SIGHUP).
pub fn exit_status(signal: i32) -> i32 {
    128 + signal
}

/// Installs the handler for SIGINT, SIGTERM and SIGHUP (the CLI does this first thing).
pub fn install() -> std::io::Result<()> {
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])?;
    std::thread::Builder::new()
        .name("overmend-signals".into())
        .spawn(move || {
            if let Some(sig) = signals.forever().next() {
                let mut temps = live();
                let n = temps.len();
                for p in temps.drain(..) {
                    let _ = std::fs::remove_file(&p);
                }
                let name = match sig {
                    SIGINT => "SIGINT",
                    SIGTERM => "SIGTERM",
                    _ => "SIGHUP",
                };
                eprintln!(
                    "overmend: interrupted by {name}; no output written ({n} temporary file(s) \
                     removed)"
                );
                // Exits holding the lock on purpose (module doc).
                std::process::exit(exit_status(sig));
            }
        })?;
    Ok(())
}

/// Creates `tmp` (which must not exist) and registers it for removal on a signal.
pub(crate) fn create_temp(tmp: &Path) -> std::io::Result<File> {
    let mut temps = live();
    let f = OpenOptions::new().write(true).create_new(true).open(tmp)?;
    temps.push(tmp.to_path_buf());
    Ok(f)
}

/// Renames each `(tmp, target)` in order, all under the lock: a signal waits for the whole
/// batch. On a failed rename the temporary files not yet renamed are removed.
pub(crate) fn commit(renames: &[(PathBuf, PathBuf)]) -> Result<(), (PathBuf, std::io::Error)> {
    let mut temps = live();
    let mut result = Ok(());
    for (tmp, target) in renames {
        if result.is_ok() {
            if let Err(e) = std::fs::rename(tmp, target) {
                result = Err((target.clone(), e));
            } else {
                sync_dir(target);
            }
        }
        if result.is_err() {
            let _ = std::fs::remove_file(tmp);
        }
        temps.retain(|p| p != tmp);
    }
    result
}

/// Removes temporary files (a failed write, an abandoned batch) and forgets them.
pub(crate) fn discard(tmps: &[PathBuf]) {
    let mut temps = live();
    for tmp in tmps {
        let _ = std::fs::remove_file(tmp);
        temps.retain(|p| p != tmp);
    }
}

/// How many temporary files are registered now (tests).
pub fn live_temp_count() -> usize {
    live().len()
}

/// Makes a rename durable: fsync of the folder holding `target` (best effort; some file
/// systems refuse to sync a directory).
fn sync_dir(target: &Path) {
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

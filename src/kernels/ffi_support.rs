//! Turns the messages of `cpp/overmend_trycatch.h` back into typed errors.

use crate::error::{KernelError, TetGenFailure};

/// Which C++ library a bridge call went into, for naming a non-int exception.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Library {
    #[cfg_attr(not(feature = "cgal"), allow(dead_code))]
    Cgal,
    #[cfg_attr(not(feature = "tetgen"), allow(dead_code))]
    TetGen,
}

/// Decodes a C++ exception caught at the bridge. `op` names the kernel call for the message.
pub(crate) fn decode_exception(lib: Library, op: &'static str, e: &cxx::Exception) -> KernelError {
    let what = e.what();
    if let Some(code) = what.strip_prefix("overmend-int:") {
        return KernelError::TetGen(TetGenFailure::from_code(code.trim().parse().unwrap_or(-1)));
    }
    if what.starts_with("overmend-bad-alloc") && lib == Library::TetGen {
        return KernelError::TetGen(TetGenFailure::OutOfMemory);
    }
    let msg = what
        .strip_prefix("overmend-bad-alloc: ")
        .or_else(|| what.strip_prefix("overmend-unknown: "))
        .unwrap_or(what)
        .trim()
        .to_string();
    match lib {
        Library::Cgal => KernelError::Cgal { op, msg },
        Library::TetGen => KernelError::TetGenException { op, msg },
    }
}

//! Turns the messages of `cpp/overmend_trycatch.h` back into typed errors.

use crate::error::{KernelError, TetGenFailure};

/// Decodes a C++ exception caught at the bridge. `op` names the kernel call for the message.
pub(crate) fn decode_exception(op: &'static str, e: &cxx::Exception) -> KernelError {
    let what = e.what();
    if let Some(code) = what.strip_prefix("overmend-int:") {
        return KernelError::TetGen(TetGenFailure::from_code(code.trim().parse().unwrap_or(-1)));
    }
    let msg = what
        .strip_prefix("overmend-bad-alloc: ")
        .or_else(|| what.strip_prefix("overmend-unknown: "))
        .unwrap_or(what);
    KernelError::Cgal {
        op,
        msg: msg.trim().to_string(),
    }
}

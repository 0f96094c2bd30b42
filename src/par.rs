//! Data-parallel passes over `0..n` in fixed blocks, joined in block order: the result is
//! the serial pass's whatever the thread count (rayon's indexed collect keeps the order), and
//! a block's work stays large enough to beat the cost of collecting pieces.

use std::ops::Range;

use rayon::prelude::*;

/// `f` over the blocks `0..size`, `size..2·size`, … of `0..n` (the last one shorter), on the
/// current thread pool; the results in block order.
pub(crate) fn in_blocks<T: Send>(
    n: usize,
    size: usize,
    f: impl Fn(Range<usize>) -> T + Sync + Send,
) -> Vec<T> {
    (0..n.div_ceil(size))
        .into_par_iter()
        .map(|b| f(b * size..((b + 1) * size).min(n)))
        .collect()
}

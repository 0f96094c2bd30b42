//! Sorting face (or edge) records whose order starts with their smallest vertex: the face
//! matching of [`validate`](super::validate) and of the hole cutting's face topology
//! (`holecut::blank3::Topo3`). A counting sort on that vertex, then a small sort per vertex,
//! gives exactly the order a full comparison sort gives (the records are distinct), in two
//! linear passes instead of log n comparison passes over millions of 16–24-byte records.

use rayon::prelude::*;

/// Vertices per parallel task of the per-vertex sorts (fixed: the split does not depend on
/// the thread count, and neither does the result, which is the unique sorted order).
const VERTICES_PER_TASK: usize = 1 << 14;

/// The items of `parts` (taken as one sequence) in increasing order. `lead(item)` must be
/// below `vertices` and must be the leading part of the order: `a < b` implies
/// `lead(a) <= lead(b)` (a face key's smallest vertex, stored first). Equal items keep no
/// particular order, as with `sort_unstable`.
pub(crate) fn sort_by_lead<T, F>(parts: &[Vec<T>], vertices: usize, lead: F) -> Vec<T>
where
    T: Ord + Copy + Send + Sync,
    F: Fn(&T) -> u32 + Sync,
{
    let items = || parts.iter().flatten();
    let Some(&first) = items().next() else {
        return Vec::new();
    };
    let len = parts.iter().map(Vec::len).sum();
    let mut start = vec![0usize; vertices + 1];
    for it in items() {
        start[lead(it) as usize + 1] += 1;
    }
    for v in 0..vertices {
        start[v + 1] += start[v];
    }
    let mut next = start.clone();
    let mut out = vec![first; len];
    for it in items() {
        let v = lead(it) as usize;
        out[next[v]] = *it;
        next[v] += 1;
    }
    drop(next);
    // Split the output at task boundaries (bucket starts) so the tasks own disjoint slices.
    let mut pieces: Vec<(usize, &mut [T])> = Vec::new();
    let mut rest: &mut [T] = &mut out;
    let mut taken = 0;
    for v0 in (0..vertices).step_by(VERTICES_PER_TASK) {
        let v1 = (v0 + VERTICES_PER_TASK).min(vertices);
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(start[v1] - taken);
        taken = start[v1];
        pieces.push((v0, head));
        rest = tail;
    }
    pieces.into_par_iter().for_each(|(v0, slice)| {
        let base = start[v0];
        let v1 = (v0 + VERTICES_PER_TASK).min(vertices);
        for v in v0..v1 {
            let (a, b) = (start[v] - base, start[v + 1] - base);
            if b - a > 1 {
                slice[a..b].sort_unstable();
            }
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seeded pseudo-random face keys (sorted triples, padded) with a payload: the result
    /// equals a plain sort, including repeated keys, empty input and unused vertices.
    #[test]
    fn equals_a_full_sort() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut rnd = |m: u32| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % m as u64) as u32
        };
        for (n, nv) in [
            (0usize, 5u32),
            (1, 1),
            (1000, 7),
            (50_000, 40_000),
            (200_000, 30),
        ] {
            let items: Vec<([u32; 4], u32)> = (0..n)
                .map(|i| {
                    let mut k = [rnd(nv), rnd(nv), rnd(nv), u32::MAX];
                    k[..3].sort_unstable();
                    (k, i as u32 % 3)
                })
                .collect();
            // In two parts, as the face matching hands them over.
            let (a, b) = items.split_at(n / 3);
            let got = sort_by_lead(&[a.to_vec(), b.to_vec()], nv as usize, |r| r.0[0]);
            let mut want = items.clone();
            want.sort_unstable();
            assert_eq!(got, want, "{n} items over {nv} vertices");
        }
    }
}

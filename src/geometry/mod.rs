//! Geometric predicates and spatial indexes shared by the pipeline stages, apart from the
//! stage that first needed them: [`plane`] holds the 2D predicates (orientation with a static
//! error bound, segment contact, point in polygon, distances, boxes) and [`index2`] the 2D
//! spatial indexes (polygon edges bucketed by slabs or on a grid). 3D predicates and indexes
//! join them beside these ([`space`]), never inside a 2D function.
//!
//! Also here, because every stage's hot loops use them: [`FastMap`] / [`FastSet`] and the
//! undirected edge key [`key`].

use std::collections::{HashMap, HashSet};

pub mod index2;
pub mod plane;
pub mod space;

/// Hash maps on integer keys in the hot loops: foldhash with a fixed seed (SipHash was 21 %
/// of a merge's instructions). Nothing iterates these maps in an order that reaches the
/// output, and the fixed seed keeps even that order the same from run to run.
pub type FastMap<K, V> = HashMap<K, V, foldhash::fast::FixedState>;

/// Hash set of the hot loops, with [`FastMap`]'s fixed-seed hasher.
pub type FastSet<K> = HashSet<K, foldhash::fast::FixedState>;

/// An undirected edge between two point indices: the smaller index first ([`key`]).
pub type EdgeKey = (u32, u32);

/// The [`EdgeKey`] of the edge a–b (or b–a).
pub fn key(a: u32, b: u32) -> EdgeKey {
    if a < b {
        (a, b)
    } else {
        (b, a)
    }
}

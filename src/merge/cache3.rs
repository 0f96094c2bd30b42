//! The prepare cache of 3D components (`--cache DIR` on a 3D merge): a [`Component3`]'s
//! prepared work (shells, pierce points, octree, distances) in one postcard file per
//! component, kept by `cache`'s bookkeeping beside the 2D entries but never mistaken for one:
//! its own file extension (`.prep3`), magic and layout version, and a key that hashes the
//! mesh's dimension with its content, the prepare options, the kernels and overmend's version.

use std::path::Path;

use super::cache::{cache_key, through_cache, Cached, EntryKind};
use super::MergeOptions;
use crate::component3::{Component3, PreparedData3};
use crate::mesh::Mesh;
use crate::Result;

/// Mixed into the key: a 3D entry's key differs from any 2D entry's even for one mesh.
const KEY_TAG3: u64 = 0x3d3d_3d3d_3d3d_3d3d;

impl Cached for Component3 {
    type Data = PreparedData3;
    const KIND: EntryKind = EntryKind {
        ext: "prep3",
        magic: *b"overmd3d",
        // Version of the 3D entry layout.
        format: 1,
        what: "3D prepare cache entry",
    };
    fn data(&self) -> PreparedData3 {
        Component3::data(self)
    }
    fn from_data(mesh: Mesh, name: &str, data: PreparedData3) -> Result<Self> {
        Component3::from_data(mesh, name, data)
    }
}

/// Prepares a 3D component, through the cache directory when there is one. Returns the
/// component, the cache outcome ("hit", "miss", "stale") and, for a hit, the prepare time
/// stored with the entry.
pub(super) fn prepare_cached3(
    mesh: Mesh,
    name: &str,
    opts: &MergeOptions,
    cache: Option<&Path>,
) -> Result<(Component3, Option<&'static str>, Option<f64>)> {
    let key = |mesh: &Mesh| cache_key(mesh, opts, KEY_TAG3);
    through_cache(mesh, name, cache, key, |mesh: Mesh| {
        Component3::prepare(mesh, name, &opts.prepare.grid, opts.backend)
    })
}

//! The prepare cache of 3D components (`--cache DIR` on a 3D merge): a [`Component3`]'s
//! prepared work (shells, pierce points, octree, distances) in one postcard file per
//! component, beside the 2D entries but never mistaken for one: its own file extension
//! (`.prep3`), magic and layout version, and a key that hashes the mesh's dimension with its
//! content, the prepare options, the kernels and overmend's version.

use std::path::Path;
use std::time::Instant;

use super::cache::cache_key;
use super::MergeOptions;
use crate::component3::{Component3, PreparedData3};
use crate::mesh::Mesh;
use crate::{Error, Result};

/// Version of the 3D entry layout; checked on read, so an old layout is recomputed.
const CACHE_FORMAT3: u32 = 1;
const CACHE_MAGIC3: [u8; 8] = *b"overmd3d";
/// Mixed into the key: a 3D entry's key differs from any 2D entry's even for one mesh.
const KEY_TAG3: u64 = 0x3d3d_3d3d_3d3d_3d3d;

#[derive(serde::Serialize, serde::Deserialize)]
struct CacheEntry3 {
    magic: [u8; 8],
    format: u32,
    key: [u64; 2],
    prepare_seconds: f64,
    data: PreparedData3,
}

/// The cache file of `mesh` prepared with `opts`, in `dir`.
pub(super) fn entry_path3(dir: &Path, mesh: &Mesh, opts: &MergeOptions) -> std::path::PathBuf {
    let key = cache_key(mesh, opts, KEY_TAG3);
    dir.join(format!("{:016x}{:016x}.prep3", key[0], key[1]))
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
    let prepare = |mesh: Mesh| Component3::prepare(mesh, name, &opts.prepare.grid, opts.backend);
    let Some(dir) = cache else {
        return Ok((prepare(mesh)?, None, None));
    };
    let key = cache_key(&mesh, opts, KEY_TAG3);
    let path = entry_path3(dir, &mesh, opts);
    let mut outcome = "miss";
    if let Ok(bytes) = std::fs::read(&path) {
        outcome = "stale";
        if let Ok(entry) = postcard::from_bytes::<CacheEntry3>(&bytes) {
            if entry.magic == CACHE_MAGIC3 && entry.format == CACHE_FORMAT3 && entry.key == key {
                if let Ok(c) = Component3::from_data(mesh.clone(), name, entry.data) {
                    return Ok((c, Some("hit"), Some(entry.prepare_seconds)));
                }
            }
        }
    }
    let clock = Instant::now();
    let c = prepare(mesh)?;
    let entry = CacheEntry3 {
        magic: CACHE_MAGIC3,
        format: CACHE_FORMAT3,
        key,
        prepare_seconds: clock.elapsed().as_secs_f64(),
        data: c.data(),
    };
    let bytes = postcard::to_stdvec(&entry)
        .map_err(|e| Error::BadOption(format!("cannot encode the 3D prepare cache entry: {e}")))?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    crate::io::atomic_write(&path, |w| w.write_all(&bytes))?;
    Ok((c, Some(outcome), None))
}

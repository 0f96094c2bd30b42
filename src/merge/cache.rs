//! The prepare cache (`--cache DIR`): a component's prepared work in one postcard file per
//! component, named by a hash of everything the work depends on. The entry bookkeeping (key,
//! header, read, check, write) is written once here, generic over the prepared data
//! ([`Cached`]); the 2D entries are defined here, the 3D ones in `cache3`, each kind with its
//! own file extension, magic and layout version ([`EntryKind`]), so one is never read as the
//! other.

use std::hash::{Hash, Hasher};
use std::path::Path;
use std::time::Instant;

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::MergeOptions;
use crate::component::{Component, PreparedData};
use crate::mesh::Mesh;
use crate::{Error, Result};

/// Version of the 2D cache entry layout; part of the key (of 3D entries too, which only adds
/// to their own version), so an old layout is never read.
const CACHE_FORMAT: u32 = 2;

/// What tells one kind of cache entry from another; checked on read, so an entry of another
/// kind or an old layout is recomputed ("stale").
pub(super) struct EntryKind {
    /// File extension of the entries.
    pub ext: &'static str,
    pub magic: [u8; 8],
    /// Version of the entry layout.
    pub format: u32,
    /// What the entry is, in errors.
    pub what: &'static str,
}

/// A component whose prepared work the cache keeps.
pub(super) trait Cached: Sized {
    type Data: Serialize + DeserializeOwned;
    const KIND: EntryKind;
    fn data(&self) -> Self::Data;
    fn from_data(mesh: Mesh, name: &str, data: Self::Data) -> Result<Self>;
}

impl Cached for Component {
    type Data = PreparedData;
    const KIND: EntryKind = EntryKind {
        ext: "prep",
        magic: *b"overmend",
        format: CACHE_FORMAT,
        what: "prepare cache entry",
    };
    fn data(&self) -> PreparedData {
        Component::data(self)
    }
    fn from_data(mesh: Mesh, name: &str, data: PreparedData) -> Result<Self> {
        Component::from_data(mesh, name, data)
    }
}

#[derive(serde::Serialize, serde::Deserialize)]
struct CacheEntry<D> {
    magic: [u8; 8],
    format: u32,
    key: [u64; 2],
    prepare_seconds: f64,
    data: D,
}

/// Prepares a component with `prepare`, through the cache directory when there is one
/// (`key` of the mesh, computed only then). Returns the component, the cache outcome ("hit",
/// "miss", "stale") and, for a hit, the prepare time stored with the entry.
pub(super) fn through_cache<C: Cached>(
    mesh: Mesh,
    name: &str,
    cache: Option<&Path>,
    key: impl FnOnce(&Mesh) -> [u64; 2],
    prepare: impl FnOnce(Mesh) -> Result<C>,
) -> Result<(C, Option<&'static str>, Option<f64>)> {
    let Some(dir) = cache else {
        return Ok((prepare(mesh)?, None, None));
    };
    let kind = &C::KIND;
    let key = key(&mesh);
    let path = dir.join(format!("{:016x}{:016x}.{}", key[0], key[1], kind.ext));
    let mut outcome = "miss";
    if let Ok(bytes) = std::fs::read(&path) {
        outcome = "stale";
        if let Ok(entry) = postcard::from_bytes::<CacheEntry<C::Data>>(&bytes) {
            if entry.magic == kind.magic && entry.format == kind.format && entry.key == key {
                if let Ok(c) = C::from_data(mesh.clone(), name, entry.data) {
                    return Ok((c, Some("hit"), Some(entry.prepare_seconds)));
                }
            }
        }
    }
    let clock = Instant::now();
    let c = prepare(mesh)?;
    let entry = CacheEntry {
        magic: kind.magic,
        format: kind.format,
        key,
        prepare_seconds: clock.elapsed().as_secs_f64(),
        data: c.data(),
    };
    let bytes = postcard::to_stdvec(&entry)
        .map_err(|e| Error::BadOption(format!("cannot encode the {}: {e}", kind.what)))?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    crate::io::atomic_write(&path, |w| w.write_all(&bytes))?;
    Ok((c, Some(outcome), None))
}

/// Prepares a component, through the cache directory when there is one. Returns the
/// component, the cache outcome and, for a hit, the prepare time stored with the entry.
pub(super) fn prepare_cached(
    mesh: Mesh,
    name: &str,
    index: usize,
    opts: &MergeOptions,
    cache: Option<&Path>,
) -> Result<(Component, Option<&'static str>, Option<f64>)> {
    let feature = opts.features.get(index);
    let key = |mesh: &Mesh| cache_key(mesh, opts, feature_hash(feature));
    through_cache(mesh, name, cache, key, |mesh: Mesh| {
        let mut c = Component::prepare(mesh, name, &opts.prepare, opts.backend)?;
        if let Some(lines) = feature {
            c.use_feature_distance(lines, opts.backend)?;
        }
        Ok(c)
    })
}

/// 128-bit key of a prepare: the mesh content (points, cells, boundary elements, markers),
/// the prepare options, the kernels, overmend's version and the cache layout. Two SipHash
/// passes with different prefixes (std's hasher is stable for a given toolchain; a new one
/// only costs a miss).
pub(super) fn cache_key(mesh: &Mesh, opts: &MergeOptions, feature: u64) -> [u64; 2] {
    let mut out = [0u64; 2];
    for (k, o) in out.iter_mut().enumerate() {
        #[allow(deprecated)]
        let mut h = std::hash::SipHasher::new_with_keys(0x6f76_6572_6d65_6e64, k as u64);
        CACHE_FORMAT.hash(&mut h);
        env!("CARGO_PKG_VERSION").hash(&mut h);
        format!("{:?}|{:?}", opts.prepare, opts.backend).hash(&mut h);
        feature.hash(&mut h);
        mesh.dim.hash(&mut h);
        for p in &mesh.points {
            p.to_array().map(f64::to_bits).hash(&mut h);
        }
        for cells in [&mesh.cells, &mesh.boundary] {
            cells.len().hash(&mut h);
            for i in 0..cells.len() {
                cells.kind(i).name().hash(&mut h);
                cells.nodes(i).hash(&mut h);
            }
        }
        mesh.cell_marker.hash(&mut h);
        mesh.boundary_marker.hash(&mut h);
        for m in &mesh.markers {
            (&m.name, m.tag, m.dim).hash(&mut h);
        }
        *o = h.finish();
    }
    out
}

/// A stable hash of a component's feature polylines (0 for none): part of what its prepared
/// work depends on.
pub(super) fn feature_hash(lines: Option<&[Vec<glam::DVec2>]>) -> u64 {
    let Some(lines) = lines else { return 0 };
    #[allow(deprecated)]
    let mut h = std::hash::SipHasher::new_with_keys(0x0066_6561_7475_7265, 1);
    for l in lines {
        l.len().hash(&mut h);
        for p in l {
            p.to_array().map(f64::to_bits).hash(&mut h);
        }
    }
    h.finish() | 1
}

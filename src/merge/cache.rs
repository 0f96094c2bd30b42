//! The prepare cache (`--cache DIR`): a component's prepared work in one postcard file per
//! component, named by a hash of everything the work depends on.

use std::hash::{Hash, Hasher};
use std::path::Path;
use std::time::Instant;

use super::MergeOptions;
use crate::component::{Component, PreparedData};
use crate::mesh::Mesh;
use crate::{Error, Result};

/// Version of the cache entry layout; part of the key, so an old layout is never read.
const CACHE_FORMAT: u32 = 1;
const CACHE_MAGIC: [u8; 8] = *b"overmend";

#[derive(serde::Serialize, serde::Deserialize)]
struct CacheEntry {
    magic: [u8; 8],
    format: u32,
    key: [u64; 2],
    prepare_seconds: f64,
    data: PreparedData,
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
    let prepare = |mesh: Mesh| -> Result<Component> {
        let mut c = Component::prepare(mesh, name, &opts.prepare, opts.backend)?;
        if let Some(lines) = feature {
            c.use_feature_distance(lines, opts.backend)?;
        }
        Ok(c)
    };
    let Some(dir) = cache else {
        return Ok((prepare(mesh)?, None, None));
    };
    let key = cache_key(&mesh, opts, feature_hash(feature));
    let path = dir.join(format!("{:016x}{:016x}.prep", key[0], key[1]));
    let mut outcome = "miss";
    if let Ok(bytes) = std::fs::read(&path) {
        outcome = "stale";
        if let Ok(entry) = postcard::from_bytes::<CacheEntry>(&bytes) {
            if entry.magic == CACHE_MAGIC && entry.format == CACHE_FORMAT && entry.key == key {
                if let Ok(c) = Component::from_data(mesh.clone(), name, entry.data) {
                    return Ok((c, Some("hit"), Some(entry.prepare_seconds)));
                }
            }
        }
    }
    let clock = Instant::now();
    let c = prepare(mesh)?;
    let entry = CacheEntry {
        magic: CACHE_MAGIC,
        format: CACHE_FORMAT,
        key,
        prepare_seconds: clock.elapsed().as_secs_f64(),
        data: c.data(),
    };
    let bytes = postcard::to_stdvec(&entry)
        .map_err(|e| Error::BadOption(format!("cannot encode the prepare cache entry: {e}")))?;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    crate::io::atomic_write(&path, |w| w.write_all(&bytes))?;
    Ok((c, Some(outcome), None))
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

//! The 2D merge, stage by stage (thesis §2.1): per component [`Component::prepare`]
//! (boundaries, piercing, auxiliary quadtree, medial refinement, wall distance), then between
//! the two the hole-cutting region D ([`hole_region_placed`]), then blanking, clean-up and the
//! gap fill ([`merge_pair`]). [`merge_many`] merges N components incrementally: each overset
//! into the result so far, which becomes the next step's background mesh.
//!
//! Each component is prepared exactly once, in its own frame: the background of step k is
//! the union of the prepared components 0..k (see [`hole_region_placed`]), never a re-prepared
//! merged mesh. A [`Session`] keeps the prepared components, so a caller can move one
//! ([`Session::set_motion`]) and merge again without redoing any prepare; with
//! [`Session::with_cache`] prepared work also survives across processes.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use crate::component::{
    transform_mesh, Component, Motion, Placed, PrepareOptions, PreparedData, Rigid,
};
use crate::gapfill::{merge_pair, CellSource, FillOptions, MergeOutcome, ORIGIN_FILL};
use crate::interface::{
    aux_debug_mesh, background_fields, hole_region_placed, region_mesh, CutOptions, HoleCut,
};
use crate::io::write_mesh;
use crate::kernels::Backend;
use crate::mesh::{CellKind, Field, Mesh};
use crate::{Error, Result};

/// Every option of a two-component merge.
#[derive(Debug, Clone)]
pub struct MergeOptions {
    pub prepare: PrepareOptions,
    pub cut: CutOptions,
    pub fill: FillOptions,
    pub backend: Backend,
    /// Feature-driven components (`--feature`, thesis §3.2), by component index: their
    /// distance is taken from the feature polylines (in the component's own coordinates, so
    /// a feature moves with its component), not from walls.
    pub features: crate::distance::feature::Features,
}

impl Default for MergeOptions {
    fn default() -> Self {
        MergeOptions {
            prepare: PrepareOptions::default(),
            cut: CutOptions::default(),
            fill: FillOptions::default(),
            backend: Backend::default_available(),
            features: Default::default(),
        }
    }
}

/// Wall-clock seconds of one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// One merge step with everything that led to it (for reports and the debug dump).
#[derive(Debug, Clone)]
pub struct Merged {
    /// The prepared components of the step (own frames): the background's parts (every
    /// component merged before), then the overset.
    pub components: Vec<Arc<Component>>,
    /// Their placements, in the same order.
    pub placements: Vec<Rigid>,
    /// The step's background mesh (the result so far; component 0 placed for step 1).
    pub background: Mesh,
    /// The overset mesh as placed (moved by its motion).
    pub overset: Mesh,
    pub cut: HoleCut,
    /// The options the step was cut with.
    pub cut_options: CutOptions,
    pub outcome: MergeOutcome,
    pub times: Vec<StageTime>,
}

impl Merged {
    pub fn mesh(&self) -> &Mesh {
        &self.outcome.mesh
    }

    /// The overset's prepared component.
    pub fn overset_component(&self) -> &Component {
        self.components.last().expect("a step has an overset")
    }
}

/// Merges an overset mesh into a background mesh, both unmoved. `names` name the two
/// components in errors.
pub fn merge_two(
    background: Mesh,
    overset: Mesh,
    names: [&str; 2],
    opts: &MergeOptions,
) -> Result<Merged> {
    opts.features
        .check(&[names[0].to_string(), names[1].to_string()])?;
    let clock = Instant::now();
    let bg = Arc::new(Component::prepare(
        background,
        names[0],
        &opts.prepare,
        opts.backend,
    )?);
    let t_bg = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let mut ov = Component::prepare(overset, names[1], &opts.prepare, opts.backend)?;
    if let Some(lines) = opts.features.get(1) {
        ov.use_feature_distance(lines, opts.backend)?;
    }
    let ov = Arc::new(ov);
    let t_ov = clock.elapsed().as_secs_f64();
    let mesh = bg.mesh.clone();
    let mut m = merge_step(
        vec![(bg, Rigid::IDENTITY), (ov, Rigid::IDENTITY)],
        mesh,
        &opts.cut,
        opts,
    )?;
    m.times.splice(
        0..0,
        [
            StageTime {
                stage: "prepare background",
                seconds: t_bg,
            },
            StageTime {
                stage: "prepare overset",
                seconds: t_ov,
            },
        ],
    );
    Ok(m)
}

/// One step: the last of `placed` merged into `background_mesh`, the union of the others.
fn merge_step(
    placed: Vec<(Arc<Component>, Rigid)>,
    background_mesh: Mesh,
    cut_opts: &CutOptions,
    opts: &MergeOptions,
) -> Result<Merged> {
    let mut times = Vec::new();
    let mut clock = Instant::now();
    let mut lap = |stage: &'static str| {
        times.push(StageTime {
            stage,
            seconds: clock.elapsed().as_secs_f64(),
        });
        clock = Instant::now();
    };
    let views: Vec<Placed> = placed.iter().map(|(c, r)| Placed::new(c, *r)).collect();
    let (ov, parts) = views.split_last().expect("a step has two components");
    let overset = ov.mesh();
    crate::mesh::validate::units::check_units(
        &background_mesh,
        &parts_name(parts),
        &overset,
        ov.name(),
    )?;
    // The hole cutting reports components that do not overlap and walls that cross.
    let cut = hole_region_placed(parts, ov, cut_opts)?;
    check_inside(&parts[0], ov)?;
    lap("hole cutting");
    let outcome = merge_pair(
        &background_mesh,
        &overset,
        &cut.region,
        &opts.fill,
        opts.backend,
    )
    .map_err(|e| e.in_stage(ov.name(), "gap fill (constrained Delaunay)"))?;
    lap("blank and fill");
    let (components, placements) = placed.into_iter().unzip();
    Ok(Merged {
        components,
        placements,
        background: background_mesh,
        overset,
        cut,
        cut_options: cut_opts.clone(),
        outcome,
        times,
    })
}

/// How a component's prepared work was obtained in one merge.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PrepareInfo {
    /// "prepared" (computed in this merge), "kept" (from an earlier merge of the session) or
    /// "cache" (read from the `--cache` directory).
    pub source: &'static str,
    /// True unless the work was computed in this merge.
    pub reused: bool,
    /// Seconds of the prepare when the component was first prepared (measured then; for a
    /// cache entry, the time stored with it).
    pub prepare_seconds: f64,
    /// Seconds spent on it in this merge (the prepare, or reading the cache entry).
    pub seconds: f64,
    /// What happened with the cache, when one is used: "hit", "miss", or "stale" (an entry
    /// that could not be read or did not match, recomputed and overwritten).
    pub cache: Option<&'static str>,
}

/// The motion applied to a component, resolved (the pivot filled in).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MotionReport {
    pub dx: f64,
    pub dy: f64,
    pub angle_deg: f64,
    pub pivot: [f64; 2],
}

/// An N-component merge: step k (0-based) merged component k + 1 into the result of the
/// steps before it (component 0, the background, for step 0).
#[derive(Debug, Clone)]
pub struct MergedMany {
    /// Component names, in merge order (0: the background).
    pub names: Vec<String>,
    /// One merge step per overset. The `origin` field of each step's mesh holds component
    /// indices into `names` (and [`ORIGIN_FILL`] for every fill cell so far).
    pub steps: Vec<Merged>,
    /// Per step: the `origin` of each cell of its (polygon-split) background, i.e. which
    /// component the background cells the step blanked or kept came from.
    pub background_origins: Vec<Vec<f64>>,
    /// Per component: how its prepared work was obtained.
    pub prepare: Vec<PrepareInfo>,
    /// Per component: its motion, when it has one.
    pub motions: Vec<Option<MotionReport>>,
}

impl MergedMany {
    /// The final mesh.
    pub fn mesh(&self) -> &Mesh {
        self.steps
            .last()
            .expect("a multi-merge has at least one step")
            .mesh()
    }
}

/// Merges `components` incrementally in the order given: the first is the background, each
/// next one is an overset merged into the result so far (which has the walls of every
/// component merged before it). In the final mesh the cell field `origin` is the index of the
/// component a kept cell came from, or [`ORIGIN_FILL`] for cells of any step's gap fill.
/// Each component is prepared once ([`Session`] with no motions).
pub fn merge_many(components: Vec<(String, Mesh)>, opts: &MergeOptions) -> Result<MergedMany> {
    let mut session = Session::new(opts.clone());
    for (name, mesh) in components {
        session.add(name, mesh);
    }
    session.merge()
}

/// Progress of a [`Session::merge`]: `done` of `total` stages finished, `stage` starting.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    pub done: usize,
    pub total: usize,
    pub stage: &'a str,
}

type ProgressFn = Box<dyn FnMut(Progress) + Send>;

/// What prepared work depends on besides the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PrepareKey {
    prepare: PrepareOptions,
    backend: Backend,
    /// Hash of the component's feature polylines (0: none).
    feature: u64,
}

#[derive(Debug)]
struct Entry {
    name: String,
    /// The input mesh until it is prepared (then it lives in the component).
    mesh: Option<Mesh>,
    prepared: Option<(Arc<Component>, PrepareKey)>,
    prepare_seconds: f64,
    prepares: usize,
    motion: Motion,
    cut: Option<CutOptions>,
}

/// Prepared components kept between merges: add the components, merge, move one
/// ([`Session::set_motion`]) and merge again; only a component whose prepare inputs changed
/// (its mesh, or the prepare options or kernels) is prepared again.
///
/// Merge order is the order of [`Session::add`]: the first component is the background.
pub struct Session {
    opts: MergeOptions,
    entries: Vec<Entry>,
    cache: Option<PathBuf>,
    progress: Option<ProgressFn>,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("opts", &self.opts)
            .field("entries", &self.entries)
            .field("cache", &self.cache)
            .finish_non_exhaustive()
    }
}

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

impl Session {
    pub fn new(opts: MergeOptions) -> Session {
        Session {
            opts,
            entries: Vec::new(),
            cache: None,
            progress: None,
        }
    }

    /// Keep prepared components in `dir` too (created when first written): one file per
    /// component, named by a hash of the mesh content, the prepare options, the kernels and
    /// overmend's version, so an entry is only ever read back for the same inputs. An entry
    /// that cannot be read or does not match (corrupt, truncated, another layout) is silently
    /// recomputed and overwritten; the report says so (`cache: "stale"`).
    pub fn with_cache(mut self, dir: impl Into<PathBuf>) -> Session {
        self.cache = Some(dir.into());
        self
    }

    /// Called before each stage of [`Session::merge`] (for progress bars).
    pub fn set_progress(&mut self, f: impl FnMut(Progress) + Send + 'static) {
        self.progress = Some(Box::new(f));
    }

    pub fn options(&self) -> &MergeOptions {
        &self.opts
    }

    /// The options; changing the prepare options or the kernels makes the next merge
    /// prepare every component again.
    pub fn options_mut(&mut self) -> &mut MergeOptions {
        &mut self.opts
    }

    /// Adds a component (prepared at the next merge); returns its index.
    pub fn add(&mut self, name: impl Into<String>, mesh: Mesh) -> usize {
        self.entries.push(Entry {
            name: name.into(),
            mesh: Some(mesh),
            prepared: None,
            prepare_seconds: 0.0,
            prepares: 0,
            motion: Motion::default(),
            cut: None,
        });
        self.entries.len() - 1
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn names(&self) -> Vec<String> {
        self.entries.iter().map(|e| e.name.clone()).collect()
    }

    /// A component by name, or by its 0-based index written as a number (a name wins).
    pub fn find(&self, name_or_index: &str) -> Result<usize> {
        find_component(name_or_index, &self.names())
    }

    /// The components' input meshes (in their own coordinates), in merge order.
    pub fn inputs(&self) -> Vec<(&str, &Mesh)> {
        self.entries
            .iter()
            .map(|e| {
                let mesh = match (&e.mesh, &e.prepared) {
                    (Some(m), _) => m,
                    (None, Some((c, _))) => &c.mesh,
                    (None, None) => unreachable!("an entry has a mesh or a component"),
                };
                (e.name.as_str(), mesh)
            })
            .collect()
    }

    /// Sets the rigid motion of component `k` (replacing any earlier one: motions are
    /// relative to the component's own mesh, not cumulative).
    pub fn set_motion(&mut self, k: usize, motion: Motion) {
        self.entries[k].motion = motion;
    }

    pub fn motion(&self, k: usize) -> Motion {
        self.entries[k].motion
    }

    /// Hole-cutting options (criterion, fringe) for the step in which component `k` is the
    /// overset, instead of the session's.
    pub fn set_cut_options(&mut self, k: usize, cut: CutOptions) {
        self.entries[k].cut = Some(cut);
    }

    /// How many times component `k` was prepared (computed, not read from the cache).
    pub fn prepare_count(&self, k: usize) -> usize {
        self.entries[k].prepares
    }

    /// The prepared component `k`, once a merge prepared it.
    pub fn component(&self, k: usize) -> Option<&Arc<Component>> {
        self.entries[k].prepared.as_ref().map(|(c, _)| c)
    }

    fn tick(&mut self, done: usize, total: usize, stage: &str) {
        if let Some(f) = &mut self.progress {
            f(Progress { done, total, stage });
        }
    }

    /// Merges the components in order, preparing those not prepared yet (or whose prepare
    /// inputs changed) and reusing the others.
    pub fn merge(&mut self) -> Result<MergedMany> {
        let n = self.entries.len();
        if n < 2 {
            return Err(Error::BadOption(format!(
                "a merge needs a background and at least one overset ({n} component(s) given)"
            )));
        }
        self.opts.features.check(&self.names())?;
        let keys: Vec<PrepareKey> = (0..n)
            .map(|k| PrepareKey {
                prepare: self.opts.prepare,
                backend: self.opts.backend,
                feature: feature_hash(self.opts.features.get(k)),
            })
            .collect();
        let to_prepare = self
            .entries
            .iter()
            .zip(&keys)
            .filter(|(e, key)| !matches!(&e.prepared, Some((_, k)) if k == *key))
            .count();
        let total = to_prepare + 2 * (n - 1);
        let mut done = 0;
        let mut prepare = Vec::with_capacity(n);
        for k in 0..n {
            let key = keys[k];
            if matches!(&self.entries[k].prepared, Some((_, pk)) if *pk == key) {
                prepare.push(PrepareInfo {
                    source: "kept",
                    reused: true,
                    prepare_seconds: self.entries[k].prepare_seconds,
                    seconds: 0.0,
                    cache: None,
                });
                continue;
            }
            let stage = format!("prepare {}", self.entries[k].name);
            self.tick(done, total, &stage);
            let e = &mut self.entries[k];
            // A copy: a failed prepare leaves the entry as it was, ready for another merge.
            let mesh = match (&e.mesh, &e.prepared) {
                (Some(m), _) => m.clone(),
                (None, Some((c, _))) => c.mesh.clone(),
                (None, None) => unreachable!("an entry has a mesh or a component"),
            };
            let clock = Instant::now();
            let (comp, cache, stored_seconds) =
                prepare_cached(mesh, &e.name, k, &self.opts, self.cache.as_deref())?;
            let seconds = clock.elapsed().as_secs_f64();
            let from_cache = cache == Some("hit");
            if !from_cache {
                e.prepares += 1;
            }
            e.prepare_seconds = stored_seconds.unwrap_or(seconds);
            e.mesh = None;
            e.prepared = Some((Arc::new(comp), key));
            prepare.push(PrepareInfo {
                source: if from_cache { "cache" } else { "prepared" },
                reused: from_cache,
                prepare_seconds: e.prepare_seconds,
                seconds,
                cache,
            });
            done += 1;
        }
        let mut placed = Vec::with_capacity(n);
        let mut motions = Vec::with_capacity(n);
        for e in &self.entries {
            let comp = e.prepared.as_ref().expect("prepared above").0.clone();
            let rigid = e.motion.resolve(&comp)?;
            motions.push((!e.motion.is_none()).then(|| {
                let pivot = match e.motion.pivot {
                    Some(p) => p,
                    None if e.motion.angle_deg == 0.0 => [0.0, 0.0],
                    None => comp.default_pivot().to_array(),
                };
                MotionReport {
                    dx: e.motion.dx,
                    dy: e.motion.dy,
                    angle_deg: e.motion.angle_deg,
                    pivot,
                }
            }));
            placed.push((comp, rigid));
        }
        let names = self.names();
        let mut current = transform_mesh(&placed[0].0.mesh, &placed[0].1);
        let mut steps: Vec<Merged> = Vec::with_capacity(n - 1);
        let mut background_origins = Vec::with_capacity(n - 1);
        for k in 1..n {
            // Step 1's background has no origin field yet: all its cells are component 0.
            if current.cell_field("origin").is_none() {
                current.cell_fields.push(Field {
                    name: "origin".into(),
                    components: 1,
                    data: vec![0.0; current.cells.len()],
                });
            }
            let stage = format!("merge {} ({k}/{})", names[k], n - 1);
            self.tick(done, total, &stage);
            let cut = self.entries[k]
                .cut
                .clone()
                .unwrap_or_else(|| self.opts.cut.clone());
            let mut merged = merge_step(placed[..=k].to_vec(), current, &cut, &self.opts)?;
            done += 2;
            background_origins.push(relabel_origin(&mut merged, k as f64)?);
            current = merged.mesh().clone();
            steps.push(merged);
        }
        self.tick(total, total, "done");
        Ok(MergedMany {
            names,
            steps,
            background_origins,
            prepare,
            motions,
        })
    }
}

/// The name of a step's background: its components joined by `+`.
fn parts_name(parts: &[Placed]) -> String {
    parts.iter().map(|p| p.name()).collect::<Vec<_>>().join("+")
}

/// Resolves a component given on the command line (`--move`, `--feature` ...): its name, or
/// its 0-based index written as a number (a name wins).
pub fn find_component(name_or_index: &str, names: &[String]) -> Result<usize> {
    if let Some(k) = names.iter().position(|n| n == name_or_index) {
        return Ok(k);
    }
    match name_or_index.parse::<usize>() {
        Ok(k) if k < names.len() => Ok(k),
        _ => Err(Error::BadOption(format!(
            "no component '{name_or_index}' (the components are {}, or their index 0 to {})",
            names
                .iter()
                .map(|n| format!("'{n}'"))
                .collect::<Vec<_>>()
                .join(", "),
            names.len().saturating_sub(1)
        ))),
    }
}

/// Prepares a component, through the cache directory when there is one. Returns the
/// component, the cache outcome and, for a hit, the prepare time stored with the entry.
fn prepare_cached(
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
fn cache_key(mesh: &Mesh, opts: &MergeOptions, feature: u64) -> [u64; 2] {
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
fn feature_hash(lines: Option<&[Vec<glam::DVec2>]>) -> u64 {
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

/// Rewrites the step's `origin` field from the cells' sources: a background cell keeps the
/// background's own origin (a component index or fill from an earlier step), an overset cell
/// gets `overset_index`. Returns the background's origins.
fn relabel_origin(merged: &mut Merged, overset_index: f64) -> Result<Vec<f64>> {
    let bg = &merged.background;
    // Sources index the polygon-split background; splitting copies cell fields.
    let split;
    let bg_split = if bg.cells.kinds().contains(&CellKind::Polygon) {
        split = crate::mesh::polysplit::split_polygons(bg)?.0;
        &split
    } else {
        bg
    };
    let prev = bg_split
        .cell_field("origin")
        .filter(|f| f.components == 1 && f.data.len() == bg_split.cells.len())
        .map(|f| f.data.clone())
        .unwrap_or_else(|| vec![0.0; bg_split.cells.len()]);
    let data: Vec<f64> = merged
        .outcome
        .sources
        .iter()
        .map(|s| match *s {
            CellSource::Background(i) => prev[i as usize],
            CellSource::Overset(_) => overset_index,
            CellSource::Fill(_) => ORIGIN_FILL,
        })
        .collect();
    let mesh = &mut merged.outcome.mesh;
    match mesh.cell_fields.iter_mut().find(|f| f.name == "origin") {
        Some(f) => f.data = data,
        None => mesh.cell_fields.push(Field {
            name: "origin".into(),
            components: 1,
            data,
        }),
    }
    Ok(prev)
}

/// An overset whose outer boundary leaves the background's far field is refused: the merged
/// domain would be the union, which the gap fill does not build (its far field would be
/// part background, part overset fringe).
fn check_inside(bg: &Placed, ov: &Placed) -> Result<()> {
    let outside = ov
        .outer_polylines()
        .into_iter()
        .flatten()
        .find(|&p| !bg.in_outer(p));
    match outside {
        Some(p) => Err(crate::Error::Components {
            first: bg.name().to_string(),
            second: ov.name().to_string(),
            msg: format!(
                "the overset sticks out of the background: its outer boundary leaves the \
                 background's far field at ({:.6}, {:.6}); enlarge the background or shrink \
                 the overset",
                p.x, p.y
            ),
        }),
        None => Ok(()),
    }
}

/// An auxiliary grid for ParaView, in world coordinates.
fn placed_aux(c: &Component, r: &Rigid, fields: Option<&crate::interface::CutFields>) -> Mesh {
    transform_mesh(&aux_debug_mesh(c, fields), r)
}

/// Writes what ParaView users want to look at into `dir` (created if missing): each
/// auxiliary quadtree with its distance and criterion fields (`aux_background.vtu` for the
/// background's first part, `aux_background_NAME.vtu` for the components merged after it,
/// `aux_overset.vtu`), region D with the interface, and each input with a cell field `kept`
/// (1 kept, 0 removed), all in world coordinates. Every file name starts with `prefix`
/// (e.g. `step1_`).
pub fn write_debug(dir: &Path, prefix: &str, merged: &Merged) -> Result<()> {
    let cut_opts = &merged.cut_options;
    std::fs::create_dir_all(dir).map_err(|e| crate::Error::io(dir, e))?;
    let file = |name: &str| dir.join(format!("{prefix}{name}"));
    let cut = &merged.cut;
    let n = merged.components.len();
    let ov = Placed::new(&merged.components[n - 1], merged.placements[n - 1]);
    for j in 0..n - 1 {
        let (c, r) = (&merged.components[j], merged.placements[j]);
        let fields = background_fields(&Placed::new(c, r), &ov, cut_opts);
        let name = if j == 0 {
            "aux_background.vtu".to_string()
        } else {
            format!("aux_background_{}.vtu", c.name)
        };
        write_mesh(&placed_aux(c, &r, Some(&fields)), &file(&name))?;
    }
    write_mesh(
        &placed_aux(ov.component, &ov.rigid, Some(&cut.overset)),
        &file("aux_overset.vtu"),
    )?;
    write_mesh(&region_mesh(cut), &file("region_d.vtu"))?;
    let blanked = &merged.outcome.blanked;
    for (mesh, keep, name) in [
        (
            &merged.background,
            &blanked.background.keep,
            "blanked_background.vtu",
        ),
        (
            &merged.overset,
            &blanked.overset.keep,
            "blanked_overset.vtu",
        ),
    ] {
        let mut m = crate::mesh::polysplit::split_polygons(mesh)?.0;
        m.cell_fields.push(Field {
            name: "kept".into(),
            components: 1,
            data: keep.iter().map(|&k| f64::from(u8::from(k))).collect(),
        });
        write_mesh(&m, &file(name))?;
    }
    Ok(())
}

/// [`write_debug`] for every step of an N-component merge: `step1_*`, `step2_*`, ...
pub fn write_debug_many(dir: &Path, merged: &MergedMany) -> Result<()> {
    for (k, step) in merged.steps.iter().enumerate() {
        write_debug(dir, &format!("step{}_", k + 1), step)?;
    }
    Ok(())
}

// ------------------------------------------------------------------------------ the report

/// What happened to one component's cells over all steps (cells after polygon splitting).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ComponentReport {
    pub name: String,
    /// Cells of the component when it entered the merge.
    pub cells_in: usize,
    /// Cells in the final mesh.
    pub kept: usize,
    /// Cells removed by the region-D rule, over all steps.
    pub blanked: usize,
    /// Cells removed by the clean-up, by reason, over all steps.
    pub removed: BTreeMap<String, usize>,
    /// Quads in / kept (boundary layers).
    pub quads_in: usize,
    pub quads_kept: usize,
    /// How its prepared work was obtained (computed, kept from an earlier merge, cache).
    pub prepare: PrepareInfo,
    /// Its rigid motion, when it was moved.
    pub motion: Option<MotionReport>,
}

/// One step: an overset merged into the result so far.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StepReport {
    pub background: String,
    pub overset: String,
    pub fill: crate::gapfill::FillStats,
    /// Fill cells of earlier steps removed by this one.
    pub earlier_fill_removed: usize,
    pub cleanup_passes: usize,
    pub times: Vec<StageTime>,
}

/// Angles of the fill triangles of the final mesh (each triangle's smallest angle).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FillReport {
    pub triangles: usize,
    pub min_angle_deg: f64,
    pub median_min_angle_deg: f64,
}

/// Output area against the background's domain minus every body.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AreaIdentity {
    pub output: f64,
    pub domain: f64,
    pub bodies: f64,
    /// (output − (domain − bodies)) / (domain − bodies).
    pub relative_error: f64,
}

/// The merge report (`--report`): per component, per step, fill, area identity, times.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MergeReport {
    pub components: Vec<ComponentReport>,
    pub steps: Vec<StepReport>,
    pub fill: FillReport,
    pub area: AreaIdentity,
    pub cells: usize,
    pub points: usize,
    /// Stages outside the steps (reading, writing), filled in by the caller.
    pub io_times: Vec<StageTime>,
    /// Names of the components whose prepared work was reused (kept or from the cache).
    pub reused: Vec<String>,
    /// Prepare time saved by the reuse: the sum of the reused components' prepare times
    /// (as measured when each was first prepared) minus the time spent reading cache entries.
    pub time_saved_seconds: f64,
    /// Seconds spent preparing (or reading cache entries) in this merge.
    pub prepare_seconds: f64,
}

impl MergeReport {
    pub fn new(m: &MergedMany) -> MergeReport {
        let n = m.names.len();
        let out = m.mesh();
        let origin = out
            .cell_field("origin")
            .map(|f| f.data.clone())
            .unwrap_or_default();
        let mut comps: Vec<ComponentReport> = m
            .names
            .iter()
            .zip(&m.prepare)
            .zip(&m.motions)
            .map(|((name, prep), motion)| ComponentReport {
                name: name.clone(),
                prepare: prep.clone(),
                motion: motion.clone(),
                cells_in: 0,
                kept: 0,
                blanked: 0,
                removed: BTreeMap::new(),
                quads_in: 0,
                quads_kept: 0,
            })
            .collect();
        let slot =
            |o: f64| (o >= 0.0 && o.fract() == 0.0 && (o as usize) < n).then_some(o as usize);
        let mut steps = Vec::with_capacity(m.steps.len());
        for (s, step) in m.steps.iter().enumerate() {
            let b = &step.outcome.blanked;
            let prev = &m.background_origins[s];
            if s == 0 {
                comps[0].cells_in = b.background.cells_in;
                comps[0].quads_in = quads(&step.background);
            }
            comps[s + 1].cells_in = b.overset.cells_in;
            comps[s + 1].quads_in = quads(&step.overset);
            let mut earlier_fill_removed = 0;
            // Owner of each cell: a component, or None for a fill cell of an earlier step.
            let bg_owner: Vec<Option<usize>> = prev.iter().map(|&o| slot(o)).collect();
            let ov_owner = vec![Some(s + 1); b.overset.keep.len()];
            for (cut, owner) in [(&b.background, bg_owner), (&b.overset, ov_owner)] {
                let mut by_cleanup = vec![false; cut.keep.len()];
                for r in &cut.removed {
                    by_cleanup[r.cell] = true;
                    match owner[r.cell] {
                        Some(k) => {
                            *comps[k]
                                .removed
                                .entry(format!("{:?}", r.reason))
                                .or_default() += 1
                        }
                        None => earlier_fill_removed += 1,
                    }
                }
                for (i, &kept) in cut.keep.iter().enumerate() {
                    if !kept && !by_cleanup[i] {
                        match owner[i] {
                            Some(k) => comps[k].blanked += 1,
                            None => earlier_fill_removed += 1,
                        }
                    }
                }
            }
            steps.push(StepReport {
                background: m.names[..=s].join("+"),
                overset: m.names[s + 1].clone(),
                fill: step.outcome.fill,
                earlier_fill_removed,
                cleanup_passes: b.passes,
                times: step.times.clone(),
            });
        }
        let mut fill_angles = Vec::new();
        for (i, &o) in origin.iter().enumerate() {
            if let Some(k) = slot(o) {
                comps[k].kept += 1;
                if out.cells.kind(i) == CellKind::Quad {
                    comps[k].quads_kept += 1;
                }
            } else if o == ORIGIN_FILL && out.cells.kind(i) == CellKind::Triangle {
                let [a, b, c] =
                    [0, 1, 2].map(|j| out.points[out.cells.nodes(i)[j] as usize].truncate());
                fill_angles.push(crate::mesh::polysplit::min_angle(a, b, c).to_degrees());
            }
        }
        fill_angles.sort_by(f64::total_cmp);
        let loop_area = |l: &crate::component::BoundaryLoop| {
            crate::mesh::polygon_signed_area(l.points.iter().copied()).abs()
        };
        let first = &m.steps[0];
        let domain: f64 = first.components[0].outer.iter().map(loop_area).sum();
        let bodies: f64 = first.components[0].walls.iter().map(loop_area).sum::<f64>()
            + m.steps
                .iter()
                .flat_map(|s| s.overset_component().walls.iter())
                .map(loop_area)
                .sum::<f64>();
        let output = out.total_measure();
        let want = domain - bodies;
        MergeReport {
            components: comps,
            steps,
            fill: FillReport {
                triangles: fill_angles.len(),
                min_angle_deg: fill_angles.first().copied().unwrap_or(f64::NAN),
                median_min_angle_deg: fill_angles
                    .get(fill_angles.len() / 2)
                    .copied()
                    .unwrap_or(f64::NAN),
            },
            area: AreaIdentity {
                output,
                domain,
                bodies,
                relative_error: (output - want) / want,
            },
            cells: out.cells.len(),
            points: out.points.len(),
            io_times: Vec::new(),
            reused: m
                .names
                .iter()
                .zip(&m.prepare)
                .filter(|(_, p)| p.reused)
                .map(|(n, _)| n.clone())
                .collect(),
            time_saved_seconds: m
                .prepare
                .iter()
                .filter(|p| p.reused)
                .map(|p| (p.prepare_seconds - p.seconds).max(0.0))
                .sum::<f64>()
                + 0.0, // an empty sum is -0.0
            prepare_seconds: m.prepare.iter().map(|p| p.seconds).sum(),
        }
    }

    /// The human summary (several lines, no trailing newline).
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "components (cells in → kept; blanked by D; removed by clean-up):"
        );
        for c in &self.components {
            let removed: Vec<String> = c.removed.iter().map(|(r, k)| format!("{k} {r}")).collect();
            let _ = writeln!(
                s,
                "  {:<24} {:>7} → {:>7}; blanked {:>6}; removed {:>5}{}; quads kept {}/{}",
                c.name,
                c.cells_in,
                c.kept,
                c.blanked,
                c.removed.values().sum::<usize>(),
                if removed.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", removed.join(", "))
                },
                c.quads_kept,
                c.quads_in
            );
        }
        let moved: Vec<String> = self
            .components
            .iter()
            .filter_map(|c| {
                c.motion.as_ref().map(|m| {
                    format!(
                        "{} by ({}, {}) and {}° about ({}, {})",
                        c.name, m.dx, m.dy, m.angle_deg, m.pivot[0], m.pivot[1]
                    )
                })
            })
            .collect();
        if !moved.is_empty() {
            let _ = writeln!(s, "moved: {}", moved.join("; "));
        }
        let how: Vec<String> = self
            .components
            .iter()
            .map(|c| {
                let p = &c.prepare;
                match p.source {
                    "prepared" => format!("{} prepared in {:.2} s", c.name, p.seconds),
                    "cache" => format!(
                        "{} from the cache ({:.2} s, was {:.2} s)",
                        c.name, p.seconds, p.prepare_seconds
                    ),
                    _ => format!("{} reused (was {:.2} s)", c.name, p.prepare_seconds),
                }
            })
            .collect();
        let _ = writeln!(
            s,
            "prepare: {}; {} reused, {:.2} s saved",
            how.join(", "),
            self.reused.len(),
            self.time_saved_seconds
        );
        for (k, st) in self.steps.iter().enumerate() {
            let t: Vec<String> = st
                .times
                .iter()
                .map(|t| format!("{} {:.2} s", t.stage, t.seconds))
                .collect();
            let _ = writeln!(
                s,
                "step {}: {} into {}: fill {} triangles (min angle {:.1}°), {} earlier fill \
                 cells removed; {}",
                k + 1,
                st.overset,
                st.background,
                st.fill.triangles,
                st.fill.min_angle_deg,
                st.earlier_fill_removed,
                t.join(", ")
            );
        }
        let _ = writeln!(
            s,
            "fill in the output: {} triangles, smallest angle min {:.1}°, median {:.1}°",
            self.fill.triangles, self.fill.min_angle_deg, self.fill.median_min_angle_deg
        );
        let _ = writeln!(
            s,
            "area: {:.9e} = domain {:.9e} − bodies {:.9e} ({:+.2e} relative)",
            self.area.output, self.area.domain, self.area.bodies, self.area.relative_error
        );
        let io: Vec<String> = self
            .io_times
            .iter()
            .map(|t| format!("{} {:.2} s", t.stage, t.seconds))
            .collect();
        let _ = write!(
            s,
            "output: {} cells, {} points{}",
            self.cells,
            self.points,
            if io.is_empty() {
                String::new()
            } else {
                format!("; {}", io.join(", "))
            }
        );
        s
    }
}

fn quads(m: &Mesh) -> usize {
    m.cells
        .kinds()
        .iter()
        .filter(|&&k| k == CellKind::Quad)
        .count()
}

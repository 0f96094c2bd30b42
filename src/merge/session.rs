//! [`Session`]: prepared components kept between merges, so that a moved component is merged
//! again without redoing any prepare.

use std::path::PathBuf;
use std::sync::Arc;

use super::cache::{feature_hash, prepare_cached};
use super::entries::Entries;
use super::{merge_step, MergeOptions, Merged, MergedMany, MotionReport, PrepareInfo};
use crate::component::{transform_mesh, Component, Motion, PrepareOptions, Rigid};
use crate::gapfill::{CellSource, ORIGIN_FILL};
use crate::interface::CutOptions;
use crate::kernels::Backend;
use crate::mesh::{CellKind, Field, Mesh};
use crate::{Error, Result};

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

type Entries2 = Entries<Component, Motion, PrepareKey, ()>;

/// Prepared components kept between merges: add the components, merge, move one
/// ([`Session::set_motion`]) and merge again; only a component whose prepare inputs changed
/// (its mesh, or the prepare options or kernels) is prepared again.
///
/// Merge order is the order of [`Session::add`]: the first component is the background.
pub struct Session {
    opts: MergeOptions,
    entries: Entries2,
    cache: Option<PathBuf>,
    progress: Option<ProgressFn>,
    /// The last merge's steps, kept for [`Session::with_step_reuse`] (empty otherwise).
    kept: Vec<KeptStep>,
    keep_steps: bool,
    /// Bumped by every change a step's result may depend on besides the components and
    /// their placements (options, hole-cutting options): kept steps of another generation
    /// are not reused.
    generation: u64,
}

/// One step of the last merge, with what it was made from.
struct KeptStep {
    generation: u64,
    /// The components (prepared work, by identity) and placements of the step, background
    /// parts first, the overset last.
    parts: Vec<(Arc<Component>, Rigid)>,
    merged: Merged,
    background_origin: Vec<f64>,
}

impl KeptStep {
    fn made_from(&self, generation: u64, parts: &[(Arc<Component>, Rigid)]) -> bool {
        self.generation == generation
            && self.parts.len() == parts.len()
            && self
                .parts
                .iter()
                .zip(parts)
                .all(|((a, ra), (b, rb))| Arc::ptr_eq(a, b) && ra == rb)
    }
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

impl Session {
    pub fn new(opts: MergeOptions) -> Session {
        Session {
            opts,
            entries: Entries::new(),
            cache: None,
            progress: None,
            kept: Vec::new(),
            keep_steps: false,
            generation: 0,
        }
    }

    /// Keep each merge's steps, so that the next merge reuses the leading steps whose
    /// components, placements and options did not change (after moving the component of
    /// step k, steps 1..k-1 are taken as they were; the report says how many). Costs the
    /// memory of one more copy of every step's meshes.
    pub fn with_step_reuse(mut self) -> Session {
        self.keep_steps = true;
        self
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
        self.generation += 1;
        &mut self.opts
    }

    /// Adds a component (prepared at the next merge); returns its index.
    pub fn add(&mut self, name: impl Into<String>, mesh: Mesh) -> usize {
        self.entries.add(name.into(), mesh)
    }

    pub fn len(&self) -> usize {
        self.entries.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.0.is_empty()
    }

    pub fn names(&self) -> Vec<String> {
        self.entries.names()
    }

    /// A component by name, or by its 0-based index written as a number (a name wins).
    pub fn find(&self, name_or_index: &str) -> Result<usize> {
        self.entries.find(name_or_index)
    }

    /// The components' input meshes (in their own coordinates), in merge order.
    pub fn inputs(&self) -> Vec<(&str, &Mesh)> {
        self.entries.inputs()
    }

    /// Sets the rigid motion of component `k` (replacing any earlier one: motions are
    /// relative to the component's own mesh, not cumulative).
    pub fn set_motion(&mut self, k: usize, motion: Motion) {
        self.entries.0[k].motion = motion;
    }

    pub fn motion(&self, k: usize) -> Motion {
        self.entries.0[k].motion
    }

    /// Hole-cutting options (criterion, fringe) for the step in which component `k` is the
    /// overset, instead of the session's.
    pub fn set_cut_options(&mut self, k: usize, cut: CutOptions) {
        self.generation += 1;
        self.entries.0[k].cut = Some(cut);
    }

    /// Component `k`'s own hole-cutting options, if it has any.
    pub fn cut_options(&self, k: usize) -> Option<&CutOptions> {
        self.entries.0[k].cut.as_ref()
    }

    /// How many times component `k` was prepared (computed, not read from the cache).
    pub fn prepare_count(&self, k: usize) -> usize {
        self.entries.0[k].prepares
    }

    /// The prepared component `k`, once a merge prepared it.
    pub fn component(&self, k: usize) -> Option<&Arc<Component>> {
        self.entries.0[k].prepared.as_ref().map(|(c, _)| c)
    }

    fn tick(&mut self, done: usize, total: usize, stage: &str) {
        if let Some(f) = &mut self.progress {
            f(Progress { done, total, stage });
        }
    }

    /// Merges the components in order, preparing those not prepared yet (or whose prepare
    /// inputs changed) and reusing the others.
    pub fn merge(&mut self) -> Result<MergedMany> {
        let n = self.entries.0.len();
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
        let total = self.entries.to_prepare(&keys) + 2 * (n - 1);
        let mut done = 0;
        let Session {
            opts,
            entries,
            cache,
            progress,
            ..
        } = self;
        let prepared = entries.prepare_all(
            &keys,
            |stage| {
                if let Some(f) = progress {
                    f(Progress { done, total, stage });
                }
                done += 1;
            },
            |mesh, name, k| prepare_cached(mesh, name, k, opts, cache.as_deref()),
        )?;
        let prepare: Vec<PrepareInfo> = prepared.info;
        let mut placed = Vec::with_capacity(n);
        let mut motions = Vec::with_capacity(n);
        for e in &self.entries.0 {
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
        let mut reused = 0;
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
            // A kept step stands while every step before it was kept too (its background
            // is their output).
            if reused + 1 == k {
                if let Some(kept) = self
                    .kept
                    .get(k - 1)
                    .filter(|s| s.made_from(self.generation, &placed[..=k]))
                {
                    done += 2;
                    reused += 1;
                    background_origins.push(kept.background_origin.clone());
                    current = kept.merged.mesh().clone();
                    steps.push(kept.merged.clone());
                    continue;
                }
            }
            let cut = self.entries.0[k]
                .cut
                .clone()
                .unwrap_or_else(|| self.opts.cut.clone());
            let mut merged = merge_step(placed[..=k].to_vec(), current, k == 1, &cut, &self.opts)?;
            done += 2;
            background_origins.push(relabel_origin(&mut merged, k as f64)?);
            current = merged.mesh().clone();
            steps.push(merged);
        }
        self.kept = if self.keep_steps {
            steps
                .iter()
                .zip(&background_origins)
                .enumerate()
                .map(|(j, (m, o))| KeptStep {
                    generation: self.generation,
                    parts: placed[..=j + 1].to_vec(),
                    merged: m.clone(),
                    background_origin: o.clone(),
                })
                .collect()
        } else {
            Vec::new()
        };
        self.tick(total, total, "done");
        Ok(MergedMany {
            names,
            steps,
            background_origins,
            prepare,
            motions,
            steps_reused: reused,
        })
    }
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

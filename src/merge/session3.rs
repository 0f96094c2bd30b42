//! [`Session3`]: prepared 3D components kept between merges, the 3D sibling of
//! [`super::Session`]. A component moved with [`Session3::set_motion`] is merged again from
//! its kept octree and distances (queries are mapped into its own frame); only a component
//! whose prepare inputs changed (its mesh, the prepare options or the kernels) is prepared
//! again. With [`Session3::with_cache`] prepared work also survives across processes.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use super::cache3::prepare_cached3;
use super::solid::{merge_placed3, MergedMany3, MotionReport3, StageTime3};
use super::{find_component, MergeOptions, PrepareInfo, Progress};
use crate::auxgrid::GridOptions;
use crate::component3::{Component3, Motion3};
use crate::distance::feature3::Feature3;
use crate::interface::CutOptions;
use crate::kernels::Backend;
use crate::mesh::Mesh;
use crate::{Error, Result};

/// What prepared 3D work depends on besides the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PrepareKey3 {
    grid: GridOptions,
    backend: Backend,
}

#[derive(Debug)]
struct Entry3 {
    name: String,
    /// The input mesh until it is prepared (then it lives in the component).
    mesh: Option<Mesh>,
    prepared: Option<(Arc<Component3>, PrepareKey3)>,
    prepare_seconds: f64,
    prepares: usize,
    motion: Motion3,
    cut: Option<CutOptions>,
    /// The feature (`--feature` in 3D: polylines and surfaces): applied to a copy of the
    /// prepared component for each merge, so the prepare (and its cache entry) stays the
    /// plain one.
    feature: Option<Feature3>,
}

/// Prepared 3D components kept between merges: add the components, merge, move one
/// ([`Session3::set_motion`]) and merge again without a prepare.
///
/// Merge order is the order of [`Session3::add`]: the first component is the background.
#[derive(Debug)]
pub struct Session3 {
    opts: MergeOptions,
    entries: Vec<Entry3>,
    cache: Option<PathBuf>,
}

impl Session3 {
    pub fn new(opts: MergeOptions) -> Session3 {
        Session3 {
            opts,
            entries: Vec::new(),
            cache: None,
        }
    }

    /// Keep prepared components in `dir` too (created when first written), one `.prep3` file
    /// per component named by a hash of the mesh content, the prepare options, the kernels
    /// and overmend's version. An entry that cannot be read or does not match is recomputed
    /// and overwritten; the report says so (`cache: "stale"`).
    pub fn with_cache(mut self, dir: impl Into<PathBuf>) -> Session3 {
        self.cache = Some(dir.into());
        self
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
        self.entries.push(Entry3 {
            name: name.into(),
            mesh: Some(mesh),
            prepared: None,
            prepare_seconds: 0.0,
            prepares: 0,
            motion: Motion3::default(),
            cut: None,
            feature: None,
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

    /// Sets the rigid motion of component `k` (replacing any earlier one: motions are
    /// relative to the component's own mesh, not cumulative).
    pub fn set_motion(&mut self, k: usize, motion: Motion3) {
        self.entries[k].motion = motion;
    }

    pub fn motion(&self, k: usize) -> Motion3 {
        self.entries[k].motion
    }

    /// Hole-cutting options for the step in which component `k` is the overset.
    pub fn set_cut_options(&mut self, k: usize, cut: CutOptions) {
        self.entries[k].cut = Some(cut);
    }

    /// Makes component `k` feature-driven in the next merges (its wall-less patch takes its
    /// distance from these polylines and surfaces, [`Component3::use_feature`]); repeated
    /// calls add to it.
    pub fn add_feature(&mut self, k: usize, feature: Feature3) {
        self.entries[k]
            .feature
            .get_or_insert_with(Feature3::default)
            .extend(feature);
    }

    /// How many times component `k` was prepared (computed, not kept or read from the
    /// cache).
    pub fn prepare_count(&self, k: usize) -> usize {
        self.entries[k].prepares
    }

    /// The prepared component `k`, once a merge prepared it.
    pub fn component(&self, k: usize) -> Option<&Arc<Component3>> {
        self.entries[k].prepared.as_ref().map(|(c, _)| c)
    }

    /// Merges the components in order, preparing those not prepared yet (or whose prepare
    /// inputs changed) and reusing the others; `progress` hears of every stage as it starts.
    /// A failed merge (a bad motion, an overset moved out of the background) leaves the
    /// session ready for another one.
    pub fn merge(&mut self, mut progress: Option<&mut dyn FnMut(Progress)>) -> Result<MergedMany3> {
        let n = self.entries.len();
        if n < 2 {
            return Err(Error::BadOption(
                "merge needs a background and at least one overset mesh".into(),
            ));
        }
        let key = PrepareKey3 {
            grid: self.opts.prepare.grid,
            backend: self.opts.backend,
        };
        let kept = |e: &Entry3| matches!(&e.prepared, Some((_, k)) if *k == key);
        let to_prepare = self.entries.iter().filter(|e| !kept(e)).count();
        let total = to_prepare + 3 * (n - 1);
        let mut done = 0;
        let mut times = Vec::new();
        let mut prepare = Vec::with_capacity(n);
        for k in 0..n {
            if kept(&self.entries[k]) {
                prepare.push(PrepareInfo {
                    source: "kept",
                    reused: true,
                    prepare_seconds: self.entries[k].prepare_seconds,
                    seconds: 0.0,
                    cache: None,
                });
                continue;
            }
            let e = &mut self.entries[k];
            let stage = format!("prepare {}", e.name);
            if let Some(f) = progress.as_mut() {
                f(Progress {
                    done,
                    total,
                    stage: &stage,
                });
            }
            // A copy: a failed prepare leaves the entry as it was.
            let mesh = match (&e.mesh, &e.prepared) {
                (Some(m), _) => m.clone(),
                (None, Some((c, _))) => c.mesh.clone(),
                (None, None) => unreachable!("an entry has a mesh or a component"),
            };
            let clock = Instant::now();
            let (comp, cache, stored) =
                prepare_cached3(mesh, &e.name, &self.opts, self.cache.as_deref())?;
            let seconds = clock.elapsed().as_secs_f64();
            let hit = cache == Some("hit");
            if !hit {
                e.prepares += 1;
            }
            e.prepare_seconds = stored.unwrap_or(seconds);
            e.mesh = None;
            e.prepared = Some((Arc::new(comp), key));
            times.push(StageTime3 {
                stage: stage.clone(),
                seconds,
            });
            prepare.push(PrepareInfo {
                source: if hit { "cache" } else { "prepared" },
                reused: hit,
                prepare_seconds: e.prepare_seconds,
                seconds,
                cache,
            });
            done += 1;
        }
        let mut components = Vec::with_capacity(n);
        let mut rigids = Vec::with_capacity(n);
        let mut motions = Vec::with_capacity(n);
        for (k, e) in self.entries.iter().enumerate() {
            let mut comp = e.prepared.as_ref().expect("prepared above").0.clone();
            if let Some(feature) = &e.feature {
                if k == 0 {
                    return Err(Error::BadOption(format!(
                        "a feature on the background '{}': only an overset (a patch) can take \
                         its distance from a feature",
                        e.name
                    )));
                }
                let clock = Instant::now();
                let mut c = (*comp).clone();
                c.use_feature(feature, &self.opts.prepare.grid, self.opts.backend)?;
                comp = Arc::new(c);
                times.push(StageTime3 {
                    stage: format!("feature {}", e.name),
                    seconds: clock.elapsed().as_secs_f64(),
                });
            }
            rigids.push(e.motion.resolve(&comp)?);
            motions.push((!e.motion.is_none()).then(|| MotionReport3 {
                translate: e.motion.translate,
                axis: e.motion.axis,
                angle_deg: e.motion.angle_deg,
                pivot: e.motion.resolved_pivot(&comp),
            }));
            components.push(comp);
        }
        let cuts = self.entries.iter().map(|e| e.cut.clone()).collect();
        let mut m = merge_placed3(
            self.names(),
            components,
            rigids,
            cuts,
            &self.opts,
            done,
            total,
            progress,
        )?;
        times.append(&mut m.times);
        m.times = times;
        m.prepare = prepare;
        m.motions = motions;
        Ok(m)
    }
}

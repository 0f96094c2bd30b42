//! [`Session3`]: prepared 3D components kept between merges, the 3D sibling of
//! [`super::Session`]. A component moved with [`Session3::set_motion`] is merged again from
//! its kept octree and distances (queries are mapped into its own frame); only a component
//! whose prepare inputs changed (its mesh, the prepare options or the kernels) is prepared
//! again. With [`Session3::with_cache`] prepared work also survives across processes.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use super::cache3::prepare_cached3;
use super::entries::Entries;
use super::solid::{merge_placed3, MergedMany3, MotionReport3, StageTime3};
use super::{MergeOptions, Progress};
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

/// Per component besides the common entry: the feature (`--feature` in 3D: polylines and
/// surfaces), applied to a copy of the prepared component for each merge, so the prepare
/// (and its cache entry) stays the plain one.
type Entries3 = Entries<Component3, Motion3, PrepareKey3, Option<Feature3>>;

/// Prepared 3D components kept between merges: add the components, merge, move one
/// ([`Session3::set_motion`]) and merge again without a prepare.
///
/// Merge order is the order of [`Session3::add`]: the first component is the background.
#[derive(Debug)]
pub struct Session3 {
    opts: MergeOptions,
    entries: Entries3,
    cache: Option<PathBuf>,
}

impl Session3 {
    pub fn new(opts: MergeOptions) -> Session3 {
        Session3 {
            opts,
            entries: Entries::new(),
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

    /// Sets the rigid motion of component `k` (replacing any earlier one: motions are
    /// relative to the component's own mesh, not cumulative).
    pub fn set_motion(&mut self, k: usize, motion: Motion3) {
        self.entries.0[k].motion = motion;
    }

    pub fn motion(&self, k: usize) -> Motion3 {
        self.entries.0[k].motion
    }

    /// Hole-cutting options for the step in which component `k` is the overset.
    pub fn set_cut_options(&mut self, k: usize, cut: CutOptions) {
        self.entries.0[k].cut = Some(cut);
    }

    /// Makes component `k` feature-driven in the next merges (its wall-less patch takes its
    /// distance from these polylines and surfaces, [`Component3::use_feature`]); repeated
    /// calls add to it.
    pub fn add_feature(&mut self, k: usize, feature: Feature3) {
        self.entries.0[k]
            .extra
            .get_or_insert_with(Feature3::default)
            .extend(feature);
    }

    /// How many times component `k` was prepared (computed, not kept or read from the
    /// cache).
    pub fn prepare_count(&self, k: usize) -> usize {
        self.entries.0[k].prepares
    }

    /// The prepared component `k`, once a merge prepared it.
    pub fn component(&self, k: usize) -> Option<&Arc<Component3>> {
        self.entries.0[k].prepared.as_ref().map(|(c, _)| c)
    }

    /// Merges the components in order, preparing those not prepared yet (or whose prepare
    /// inputs changed) and reusing the others; `progress` hears of every stage as it starts.
    /// A failed merge (a bad motion, an overset moved out of the background) leaves the
    /// session ready for another one.
    pub fn merge(&mut self, mut progress: Option<&mut dyn FnMut(Progress)>) -> Result<MergedMany3> {
        let n = self.entries.0.len();
        if n < 2 {
            return Err(Error::BadOption(
                "merge needs a background and at least one overset mesh".into(),
            ));
        }
        let keys = vec![
            PrepareKey3 {
                grid: self.opts.prepare.grid,
                backend: self.opts.backend,
            };
            n
        ];
        let total = self.entries.to_prepare(&keys) + 3 * (n - 1);
        let mut done = 0;
        let (opts, cache) = (&self.opts, self.cache.as_deref());
        let prepared = self.entries.prepare_all(
            &keys,
            |stage| {
                if let Some(f) = progress.as_mut() {
                    f(Progress { done, total, stage });
                }
                done += 1;
            },
            |mesh, name, _| prepare_cached3(mesh, name, opts, cache),
        )?;
        let mut times = Vec::new();
        if let Some((stage, seconds)) = prepared.stage {
            times.push(StageTime3 { stage, seconds });
        }
        let prepare = prepared.info;
        let mut components = Vec::with_capacity(n);
        let mut rigids = Vec::with_capacity(n);
        let mut motions = Vec::with_capacity(n);
        for (k, e) in self.entries.0.iter().enumerate() {
            let mut comp = e.prepared.as_ref().expect("prepared above").0.clone();
            if let Some(feature) = &e.extra {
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
        let cuts = self.entries.0.iter().map(|e| e.cut.clone()).collect();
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

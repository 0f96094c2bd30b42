//! The components of a session, written once for 2D ([`super::Session`]) and 3D
//! ([`super::session3::Session3`]): each component's name, its mesh until it is prepared,
//! the prepared work with the key it was prepared under, its motion and hole-cutting
//! options, and the prepare loop that keeps what is still valid and prepares the rest.

use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;

use super::{find_component, PrepareInfo};
use crate::interface::CutOptions;
use crate::mesh::Mesh;
use crate::Result;

/// Prepared work that holds its component's mesh.
pub(super) trait Prepared {
    fn mesh(&self) -> &Mesh;
}

impl Prepared for crate::component::Component {
    fn mesh(&self) -> &Mesh {
        &self.mesh
    }
}

impl Prepared for crate::component3::Component3 {
    fn mesh(&self) -> &Mesh {
        &self.mesh
    }
}

/// One component: `C` the prepared work, `M` the motion, `K` what the prepare depends on
/// besides the mesh, `X` what else a dimension keeps per component.
#[derive(Debug)]
pub(super) struct Entry<C, M, K, X> {
    pub name: String,
    /// The input mesh until it is prepared (then it lives in the component).
    pub mesh: Option<Mesh>,
    pub prepared: Option<(Arc<C>, K)>,
    pub prepare_seconds: f64,
    pub prepares: usize,
    pub motion: M,
    pub cut: Option<CutOptions>,
    pub extra: X,
}

/// The components in merge order (the first is the background).
#[derive(Debug)]
pub(super) struct Entries<C, M, K, X>(pub Vec<Entry<C, M, K, X>>);

/// What [`Entries::prepare_all`] did: per component what the report says, and, when it
/// prepared any, the wall-clock stage of its prepares (their name and seconds).
#[derive(Debug)]
pub(super) struct PreparedAll {
    pub info: Vec<PrepareInfo>,
    pub stage: Option<(String, f64)>,
}

/// What one prepare returns: the work, the cache's verdict, the stored prepare time.
pub(super) type Prepare<C> = (C, Option<&'static str>, Option<f64>);

impl<C: Prepared, M: Copy + Default, K: Copy + PartialEq, X: Default> Entries<C, M, K, X> {
    pub fn new() -> Self {
        Entries(Vec::new())
    }

    /// Adds a component (prepared at the next merge); returns its index.
    pub fn add(&mut self, name: String, mesh: Mesh) -> usize {
        self.0.push(Entry {
            name,
            mesh: Some(mesh),
            prepared: None,
            prepare_seconds: 0.0,
            prepares: 0,
            motion: M::default(),
            cut: None,
            extra: X::default(),
        });
        self.0.len() - 1
    }

    pub fn names(&self) -> Vec<String> {
        self.0.iter().map(|e| e.name.clone()).collect()
    }

    /// A component by name, or by its 0-based index written as a number (a name wins).
    pub fn find(&self, name_or_index: &str) -> Result<usize> {
        find_component(name_or_index, &self.names())
    }

    /// The components' input meshes (in their own coordinates), in merge order.
    pub fn inputs(&self) -> Vec<(&str, &Mesh)> {
        self.0
            .iter()
            .map(|e| (e.name.as_str(), Self::input(e)))
            .collect()
    }

    fn input(e: &Entry<C, M, K, X>) -> &Mesh {
        match (&e.mesh, &e.prepared) {
            (Some(m), _) => m,
            (None, Some((c, _))) => c.mesh(),
            (None, None) => unreachable!("an entry has a mesh or a component"),
        }
    }

    fn kept(e: &Entry<C, M, K, X>, key: &K) -> bool {
        matches!(&e.prepared, Some((_, k)) if k == key)
    }

    /// How many components the next [`Entries::prepare_all`] with these keys prepares.
    pub fn to_prepare(&self, keys: &[K]) -> usize {
        self.0
            .iter()
            .zip(keys)
            .filter(|(e, k)| !Self::kept(e, k))
            .count()
    }

    /// Keeps each component prepared under its key (`keys[k]`) and prepares the others with
    /// `prepare(mesh, name, k)`, side by side (each prepare depends on its own mesh only, and
    /// their serial parts, such as the validation's face sweep, overlap), telling `start`
    /// each prepare's stage name first. The components prepared share one stage in the
    /// times, its wall clock (`prepare a + b`); each one's own seconds are in its
    /// [`PrepareInfo`]. A failed prepare leaves its entry and those after it as they were
    /// (it works on a copy of the mesh), ready for another merge; the first failure in
    /// component order is the error, as if they ran one after the other.
    pub fn prepare_all(
        &mut self,
        keys: &[K],
        mut start: impl FnMut(&str),
        prepare: impl Fn(Mesh, &str, usize) -> Result<Prepare<C>> + Sync,
    ) -> Result<PreparedAll>
    where
        C: Send,
    {
        let mut jobs = Vec::new();
        for (k, e) in self.0.iter().enumerate() {
            if !Self::kept(e, &keys[k]) {
                start(&format!("prepare {}", e.name));
                jobs.push((k, Self::input(e).clone(), e.name.as_str()));
            }
        }
        let stage = (!jobs.is_empty()).then(|| {
            let names: Vec<&str> = jobs.iter().map(|j| j.2).collect();
            format!("prepare {}", names.join(" + "))
        });
        let clock = Instant::now();
        let one = |(k, mesh, name): (usize, Mesh, &str)| {
            let clock = Instant::now();
            let got = prepare(mesh, name, k);
            (k, got, clock.elapsed().as_secs_f64())
        };
        let done: Vec<(usize, Result<Prepare<C>>, f64)> = jobs.into_par_iter().map(one).collect();
        let wall = clock.elapsed().as_secs_f64();
        let mut info: Vec<Option<PrepareInfo>> = vec![None; self.0.len()];
        for (k, got, seconds) in done {
            let (comp, cache, stored) = got?;
            let e = &mut self.0[k];
            let hit = cache == Some("hit");
            if !hit {
                e.prepares += 1;
            }
            e.prepare_seconds = stored.unwrap_or(seconds);
            e.mesh = None;
            e.prepared = Some((Arc::new(comp), keys[k]));
            info[k] = Some(PrepareInfo {
                source: if hit { "cache" } else { "prepared" },
                reused: hit,
                prepare_seconds: e.prepare_seconds,
                seconds,
                cache,
            });
        }
        let info = info
            .into_iter()
            .zip(&self.0)
            .map(|(i, e)| {
                i.unwrap_or(PrepareInfo {
                    source: "kept",
                    reused: true,
                    prepare_seconds: e.prepare_seconds,
                    seconds: 0.0,
                    cache: None,
                })
            })
            .collect();
        Ok(PreparedAll {
            info,
            stage: stage.map(|s| (s, wall)),
        })
    }
}

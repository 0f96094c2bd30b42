//! The components of a session, written once for 2D ([`super::Session`]) and 3D
//! ([`super::session3::Session3`]): each component's name, its mesh until it is prepared,
//! the prepared work with the key it was prepared under, its motion and hole-cutting
//! options, and the prepare loop that keeps what is still valid and prepares the rest.

use std::sync::Arc;
use std::time::Instant;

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

/// Per component after [`Entries::prepare_all`]: what the report says, and the stage name
/// and seconds of a prepare run in this merge.
pub(super) type Prepared1 = (PrepareInfo, Option<(String, f64)>);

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
    /// `prepare(mesh, name, k)`, telling `start` each stage's name first. Per component: what
    /// the report says, and the seconds of a prepare run now (for the stage times). A failed
    /// prepare leaves its entry as it was (it works on a copy of the mesh), ready for another
    /// merge.
    pub fn prepare_all(
        &mut self,
        keys: &[K],
        mut start: impl FnMut(&str),
        mut prepare: impl FnMut(Mesh, &str, usize) -> Result<Prepare<C>>,
    ) -> Result<Vec<Prepared1>> {
        let mut out = Vec::with_capacity(self.0.len());
        for (k, e) in self.0.iter_mut().enumerate() {
            if Self::kept(e, &keys[k]) {
                out.push((
                    PrepareInfo {
                        source: "kept",
                        reused: true,
                        prepare_seconds: e.prepare_seconds,
                        seconds: 0.0,
                        cache: None,
                    },
                    None,
                ));
                continue;
            }
            let stage = format!("prepare {}", e.name);
            start(&stage);
            let mesh = Self::input(e).clone();
            let clock = Instant::now();
            let (comp, cache, stored) = prepare(mesh, &e.name, k)?;
            let seconds = clock.elapsed().as_secs_f64();
            let hit = cache == Some("hit");
            if !hit {
                e.prepares += 1;
            }
            e.prepare_seconds = stored.unwrap_or(seconds);
            e.mesh = None;
            e.prepared = Some((Arc::new(comp), keys[k]));
            out.push((
                PrepareInfo {
                    source: if hit { "cache" } else { "prepared" },
                    reused: hit,
                    prepare_seconds: e.prepare_seconds,
                    seconds,
                    cache,
                },
                Some((stage, seconds)),
            ));
        }
        Ok(out)
    }
}

//! Case files (`overmend merge --case case.toml`): the components of a merge with their
//! per-component settings, and global options, for configurations one does not want to
//! retype.
//!
//! ```toml
//! output = "merged.msh"          # paths are relative to the case file
//! kernel = "cgal"                # global options; command-line flags override them
//!
//! [[component]]
//! name = "background"            # default: the mesh file's stem
//! mesh = "elements/30p30n_background.msh"
//! priority = 0                   # merge order: ascending priority, stable
//!
//! [[component]]
//! mesh = "elements/30p30n_slat.msh"
//! priority = 2
//! offset = 0.0                   # or criterion = "d_bg - d_ov"
//! fringe = 0.002
//! wall_priority = 5              # shared walls: the higher keeps its wall (default: merge
//!                                # index, a later component wins); global: wall_tolerance
//! motion = { dx = 0.0, dy = 0.0, angle = -3.0, pivot = [0.0, 0.0] }
//! # in 3D: motion = { translate = [0.1, 0.0, 0.0], axis = [0.0, 0.0, 1.0], angle = 5.0,
//! #                   pivot = [0.0, 0.0, 0.0] }   (every key optional; pivot default: the
//! #                   centroid of the component's bodies)
//! # feature = "shock_outline.txt"  # a wall-less patch's distance from a feature (§3.2);
//! #                                  in 3D 'x y z' polylines or an .stl sheet
//! ```
//!
//! Merge order is ascending `priority` (default 0), stable for equal priorities (file
//! order); the lowest is the background. A component's `criterion`, `offset` and `fringe`
//! apply to the step in which it is merged as the overset, so the background may not have
//! them. Precedence for a step's hole-cutting options: the component's keys, then the
//! command line's flags, then the case file's global keys, then the defaults. Unknown keys
//! are errors naming the file and the key.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::auxgrid::piercing::Spacing;
use crate::component::Motion;
use crate::component3::Motion3;
use crate::interface::Criterion;
use crate::kernels::Backend;
use crate::merge::{MergeOptions, Session};
use crate::{Error, Result};

/// The global keys of a case file (each a command-line flag of `overmend merge`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseOptions {
    pub output: Option<PathBuf>,
    pub report: Option<PathBuf>,
    pub cache: Option<PathBuf>,
    /// "cgal" or "native".
    pub kernel: Option<String>,
    pub criterion: Option<String>,
    pub offset: Option<f64>,
    pub fringe: Option<f64>,
    /// Shared walls: the largest distance between two discretizations of one wall
    /// (`--wall-tolerance`).
    pub wall_tolerance: Option<f64>,
    pub wall_spacing: Option<f64>,
    pub alpha: Option<f64>,
    pub medial: Option<bool>,
    pub min_angle: Option<f64>,
    pub grading: Option<f64>,
    /// Grade the gap fill between the two meshes' cell sizes (`--smooth-transition`).
    pub smooth_transition: Option<bool>,
    /// The `[[component]]` tables as written (emptied in [`Case::options`], whose
    /// components are in [`Case::components`]).
    #[serde(rename = "component", default)]
    pub components: Vec<CaseComponent>,
}

/// A component's rigid motion in a case file (degrees; `pivot` in the component's own
/// coordinates, default the centroid of its bodies). 2D keys: `dx`, `dy`, `angle`
/// (counter-clockwise), `pivot = [x, y]`. 3D keys: `translate = [dx, dy, dz]`,
/// `axis = [ax, ay, az]` with `angle` (right-handed about the axis), `pivot = [x, y, z]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseMotion {
    pub dx: Option<f64>,
    pub dy: Option<f64>,
    pub angle: Option<f64>,
    pub pivot: Option<Vec<f64>>,
    pub translate: Option<Vec<f64>>,
    pub axis: Option<Vec<f64>>,
}

/// A case motion sorted by its keys' dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CaseMotionKind {
    Planar(Motion),
    Solid(Motion3),
}

impl CaseMotion {
    /// The 2D or 3D motion the keys describe. Errors name the key: 2D and 3D keys mixed, a
    /// vector of the wrong length, `angle` with a 3-value `pivot` but no `axis`.
    pub fn kind(&self) -> std::result::Result<CaseMotionKind, String> {
        let len_of = |key: &str, v: &Option<Vec<f64>>, n: usize| match v {
            Some(v) if v.len() != n => Err(format!(
                "motion key `{key}` has {} value(s); it takes {n}",
                v.len()
            )),
            _ => Ok(()),
        };
        len_of("translate", &self.translate, 3)?;
        len_of("axis", &self.axis, 3)?;
        let pivot_dim = match self.pivot.as_ref().map(Vec::len) {
            None => None,
            Some(n @ (2 | 3)) => Some(n),
            Some(n) => {
                return Err(format!(
                    "motion key `pivot` has {n} value(s); it takes 2 (2D: [x, y]) or 3 \
                     (3D: [x, y, z])"
                ))
            }
        };
        let mut planar: Vec<&str> = Vec::new();
        if self.dx.is_some() {
            planar.push("dx");
        }
        if self.dy.is_some() {
            planar.push("dy");
        }
        if pivot_dim == Some(2) {
            planar.push("pivot = [x, y]");
        }
        let mut solid: Vec<&str> = Vec::new();
        if self.translate.is_some() {
            solid.push("translate");
        }
        if self.axis.is_some() {
            solid.push("axis");
        }
        if pivot_dim == Some(3) {
            solid.push("pivot = [x, y, z]");
        }
        if !planar.is_empty() && !solid.is_empty() {
            return Err(format!(
                "motion mixes 2D keys ({}) with 3D keys ({}): a 2D motion is {{ dx, dy, \
                 angle, pivot = [x, y] }}, a 3D one {{ translate = [dx, dy, dz], axis = \
                 [ax, ay, az], angle, pivot = [x, y, z] }}",
                planar.join(", "),
                solid.join(", ")
            ));
        }
        let angle = self.angle.unwrap_or(0.0);
        if solid.is_empty() {
            return Ok(CaseMotionKind::Planar(Motion {
                dx: self.dx.unwrap_or(0.0),
                dy: self.dy.unwrap_or(0.0),
                angle_deg: angle,
                pivot: self.pivot.as_ref().map(|p| [p[0], p[1]]),
            }));
        }
        let v3 = |v: &Option<Vec<f64>>| v.as_ref().map(|v| [v[0], v[1], v[2]]);
        if self.angle.is_some() && self.axis.is_none() {
            return Err(
                "motion key `angle` of a 3D motion needs `axis = [ax, ay, az]` (the rotation \
                 axis)"
                    .into(),
            );
        }
        Ok(CaseMotionKind::Solid(Motion3 {
            translate: v3(&self.translate).unwrap_or([0.0; 3]),
            axis: v3(&self.axis).unwrap_or([0.0, 0.0, 1.0]),
            angle_deg: angle,
            pivot: v3(&self.pivot),
        }))
    }
}

/// One `[[component]]` table. New per-component keys go here (and are then accepted by
/// `deny_unknown_fields`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseComponent {
    pub name: Option<String>,
    /// The mesh file, relative to the case file.
    pub mesh: PathBuf,
    #[serde(default)]
    pub priority: i64,
    pub criterion: Option<String>,
    pub offset: Option<f64>,
    pub fringe: Option<f64>,
    /// Priority on shared walls (`--priority`; default: the merge index, a later component
    /// wins).
    pub wall_priority: Option<i64>,
    pub motion: Option<CaseMotion>,
    /// A feature file (relative to the case file): the component's distance is taken from
    /// its polylines instead of walls (`--feature`).
    pub feature: Option<PathBuf>,
}

/// A component of a loaded case: name resolved, mesh path resolved against the case file,
/// criterion parsed.
#[derive(Debug, Clone)]
pub struct ResolvedComponent {
    pub name: String,
    pub mesh: PathBuf,
    pub priority: i64,
    pub criterion: Option<Criterion>,
    pub offset: Option<f64>,
    pub fringe: Option<f64>,
    pub wall_priority: Option<i64>,
    /// The 2D motion (`dx`, `dy`, `angle`, `pivot = [x, y]`).
    pub motion: Option<Motion>,
    /// The 3D motion (`translate`, `axis`, `angle`, `pivot = [x, y, z]`).
    pub motion3: Option<Motion3>,
    /// The feature file and what it holds (2D polylines, or a 3D feature: polylines or an
    /// STL surface), read at load.
    pub feature: Option<(PathBuf, crate::distance::feature::FeatureFile)>,
}

/// A loaded case file.
#[derive(Debug, Clone)]
pub struct Case {
    pub file: PathBuf,
    /// Global options with paths resolved against the case file's folder.
    pub options: CaseOptions,
    /// In merge order (ascending priority, stable).
    pub components: Vec<ResolvedComponent>,
}

impl Case {
    /// Reads and checks a case file. Errors name the file, and the line for TOML syntax,
    /// unknown keys and wrong types; a missing mesh file, a duplicate name, a bad criterion,
    /// fewer than two components, or hole-cutting keys on the background name the component.
    pub fn load(path: &Path) -> Result<Case> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(&text, path)
    }

    /// [`Case::load`] of `text`, as if read from `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Case> {
        let mut raw: CaseOptions = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            Error::parse(path, line, e.message().trim().to_string())
        })?;
        let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
        let bad = |msg: String| Error::parse(path, None, msg);
        let resolve = |p: &Option<PathBuf>| p.as_ref().map(|p| dir.join(p));
        let raw_components = std::mem::take(&mut raw.components);
        let mut options = raw.clone();
        options.output = resolve(&raw.output);
        options.report = resolve(&raw.report);
        options.cache = resolve(&raw.cache);
        if let Some(k) = &options.kernel {
            if k != "cgal" && k != "native" {
                return Err(bad(format!(
                    "kernel '{k}' is not one of \"cgal\", \"native\""
                )));
            }
        }
        if let Some(text) = &options.criterion {
            Criterion::expression(text).map_err(|e| bad(e.to_string()))?;
        }
        if raw_components.len() < 2 {
            return Err(bad(format!(
                "a case needs at least two [[component]] tables (a background and an \
                 overset); {} given",
                raw_components.len()
            )));
        }
        let mut components: Vec<ResolvedComponent> = Vec::with_capacity(raw_components.len());
        for (k, c) in raw_components.iter().enumerate() {
            let mesh = dir.join(&c.mesh);
            let name = match &c.name {
                Some(n) if n.trim().is_empty() => {
                    return Err(bad(format!("component {k}: the name is empty")))
                }
                Some(n) => n.clone(),
                None => mesh
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| format!("component{k}")),
            };
            if components.iter().any(|o| o.name == name) {
                return Err(bad(format!(
                    "two components are named '{name}' (names must be unique; set `name`)"
                )));
            }
            if !mesh.is_file() {
                return Err(bad(format!(
                    "component '{name}': mesh file {} not found",
                    mesh.display()
                )));
            }
            let criterion = match &c.criterion {
                Some(t) => Some(
                    Criterion::expression(t)
                        .map_err(|e| bad(format!("component '{name}': {e}")))?,
                ),
                None => None,
            };
            if c.criterion.is_some() && c.offset.is_some() {
                return Err(bad(format!(
                    "component '{name}': give `criterion` or `offset`, not both"
                )));
            }
            for (key, v) in [("offset", c.offset), ("fringe", c.fringe)] {
                if v.is_some_and(|v| !v.is_finite()) {
                    return Err(bad(format!("component '{name}': {key} must be finite")));
                }
            }
            let feature = match &c.feature {
                Some(f) => {
                    let path = dir.join(f);
                    let read = crate::distance::feature::read_feature_any(&path)?;
                    Some((path, read))
                }
                None => None,
            };
            let (motion, motion3) = match c.motion.as_ref().map(CaseMotion::kind).transpose() {
                Err(e) => return Err(bad(format!("component '{name}': {e}"))),
                Ok(None) => (None, None),
                Ok(Some(CaseMotionKind::Planar(m))) => (Some(m), None),
                Ok(Some(CaseMotionKind::Solid(m))) => (None, Some(m)),
            };
            components.push(ResolvedComponent {
                name,
                mesh,
                priority: c.priority,
                criterion,
                offset: c.offset,
                fringe: c.fringe,
                wall_priority: c.wall_priority,
                motion,
                motion3,
                feature,
            });
        }
        // Stable: equal priorities keep file order.
        components.sort_by_key(|c| c.priority);
        let bg = &components[0];
        if bg.criterion.is_some() || bg.offset.is_some() || bg.fringe.is_some() {
            return Err(bad(format!(
                "component '{}' is the background (lowest priority): criterion, offset and \
                 fringe apply to the overset of a step and have no meaning for it",
                bg.name
            )));
        }
        Ok(Case {
            file: path.to_path_buf(),
            options,
            components,
        })
    }
}

impl Case {
    /// The case's global options over `opts` (keys it does not set keep `opts`' values).
    /// The command line applies its own flags after this, so they override the case file.
    pub fn apply_options(&self, opts: &mut MergeOptions) -> Result<()> {
        let o = &self.options;
        if let Some(k) = &o.kernel {
            opts.backend = if k == "native" {
                Backend::Native
            } else {
                Backend::Cgal
            };
        }
        match (&o.criterion, o.offset) {
            (Some(text), _) => opts.cut.criterion = Criterion::expression(text)?,
            (None, Some(offset)) => opts.cut.criterion = Criterion::Difference { offset },
            (None, None) => {}
        }
        if o.fringe.is_some() {
            opts.cut.fringe = o.fringe;
        }
        if let Some(t) = o.wall_tolerance {
            if !(t.is_finite() && t > 0.0) {
                return Err(Error::parse(
                    &self.file,
                    None,
                    format!("wall_tolerance {t} must be a positive length"),
                ));
            }
            opts.shared.tolerance = Some(t);
        }
        if let Some(h) = o.wall_spacing {
            opts.prepare.grid.wall_spacing = Spacing::Fixed(h);
        }
        if let Some(a) = o.alpha {
            opts.prepare.grid.alpha_threshold = a;
        }
        if let Some(m) = o.medial {
            opts.prepare.grid.medial = m;
        }
        if let Some(a) = o.min_angle {
            opts.fill.min_angle_deg = a;
        }
        if let Some(g) = o.grading {
            opts.fill.grading = g;
        }
        if let Some(b) = o.smooth_transition {
            opts.fill.blend = b;
        }
        Ok(())
    }

    /// A merge session of the case: its components read and added in merge order, each with
    /// its motion and its hole-cutting keys over `opts.cut`.
    pub fn session(&self, mut opts: MergeOptions) -> Result<Session> {
        let global = opts.cut.clone();
        for (k, c) in self.components.iter().enumerate() {
            // A 3D feature goes to the 3D merge (`Input3::feature`), not the 2D options.
            if let Some((_, crate::distance::feature::FeatureFile::Plane(lines))) = &c.feature {
                opts.features.0.insert(k, lines.clone());
            }
            if let Some(p) = c.wall_priority {
                // Before the command line's --priority, which is pushed later and wins.
                opts.shared.priority.insert(0, (k, p));
            }
        }
        let mut s = Session::new(opts);
        for c in &self.components {
            let mesh = crate::io::read_mesh(&c.mesh)?;
            self.check_motion_dimension(c, mesh.dim)?;
            let k = s.add(c.name.clone(), mesh);
            if let Some(m) = c.motion {
                s.set_motion(k, m);
            }
            if c.criterion.is_some() || c.offset.is_some() || c.fringe.is_some() {
                let mut cut = global.clone();
                if let Some(cr) = &c.criterion {
                    cut.criterion = cr.clone();
                } else if let Some(offset) = c.offset {
                    cut.criterion = Criterion::Difference { offset };
                }
                if c.fringe.is_some() {
                    cut.fringe = c.fringe;
                }
                s.set_cut_options(k, cut);
            }
        }
        Ok(s)
    }
}

impl Case {
    /// Refuses a component's motion written for the other dimension than its mesh's, naming
    /// the keys to use instead.
    pub fn check_motion_dimension(&self, c: &ResolvedComponent, dim: usize) -> Result<()> {
        let bad = |msg: String| Error::parse(&self.file, None, msg);
        if dim == 3 && c.motion.is_some_and(|m| !m.is_none() || m.pivot.is_some()) {
            return Err(bad(format!(
                "component '{}' is a 3D mesh, but its `motion` uses the 2D keys (`dx`, `dy`, \
                 `angle` without `axis`, `pivot = [x, y]`): a 3D motion is motion = {{ \
                 translate = [dx, dy, dz], axis = [ax, ay, az], angle = DEGREES, pivot = [x, \
                 y, z] }}",
                c.name
            )));
        }
        if dim == 2 && c.motion3.is_some() {
            return Err(bad(format!(
                "component '{}' is a 2D mesh, but its `motion` uses the 3D keys (`translate`, \
                 `axis`, `pivot = [x, y, z]`): a 2D motion is motion = {{ dx = .., dy = .., \
                 angle = DEGREES, pivot = [x, y] }}",
                c.name
            )));
        }
        Ok(())
    }
}

//! Feature-driven components (thesis §3.2): a wall-less patch whose auxiliary grid and
//! distance come from a user-given flow feature (a shock outline) instead of walls.
//!
//! The feature file is plain text: one point `x y` per line (whitespace-separated numbers),
//! `#` starts a comment (anywhere on a line), and a blank line ends a polyline. Each polyline
//! is open and needs at least two points. Example:
//!
//! ```text
//! # shock outline, upstream side
//! 0.585 0.047
//! 0.590 0.200
//!
//! # downstream side
//! 0.615 0.047
//! 0.612 0.200
//! ```
//!
//! With [`Component::use_feature_distance`] the patch's distance `d_ov` in the criterion is
//! the unsigned distance to these polylines, so with the thesis's criterion
//! `(d_bg - d_ov) - 2.5*d_bg*d_ov` the patch wins near the feature and away from the
//! background's walls.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{DVec2, DVec3};

use crate::component::Component;
use crate::distance::{signed_distance, Inside};
use crate::kernels::{Backend, ClosestPrimitiveBuilder};
use crate::{Error, Result};

/// Largest feature file read (a polyline of a million points is far beyond any outline).
const MAX_BYTES: u64 = 64 << 20;

/// Reads a feature file (format in the module doc). Errors name the file and the line.
pub fn read_feature_file(path: &Path) -> Result<Vec<Vec<DVec2>>> {
    parse_feature(path, &read_text(path)?)
}

pub(super) fn read_text(path: &Path) -> Result<String> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.len() > MAX_BYTES {
        return Err(Error::parse(
            path,
            None,
            format!(
                "{} bytes: larger than the {} MiB a feature file may have",
                meta.len(),
                MAX_BYTES >> 20
            ),
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    String::from_utf8(bytes).map_err(|e| Error::parse(path, None, format!("not UTF-8 text: {e}")))
}

/// Parses feature-file text; `path` names the file in errors.
pub fn parse_feature(path: &Path, text: &str) -> Result<Vec<Vec<DVec2>>> {
    Ok(parse_points::<2>(path, text)?
        .into_iter()
        .map(|l| l.into_iter().map(DVec2::from).collect())
        .collect())
}

/// Parses a 3D feature file's text (points `x y z`, the same layout as in 2D): polylines in
/// space, e.g. a tip vortex's core line. `path` names the file in errors.
pub fn parse_feature3(path: &Path, text: &str) -> Result<Vec<Vec<DVec3>>> {
    Ok(parse_points::<3>(path, text)?
        .into_iter()
        .map(|l| l.into_iter().map(DVec3::from).collect())
        .collect())
}

/// A feature file in either dimension: 2D polylines, or a 3D feature (polylines told by
/// the number of coordinates on the first point line, or an STL surface told by its
/// extension).
#[derive(Debug, Clone, PartialEq)]
pub enum FeatureFile {
    Plane(Vec<Vec<DVec2>>),
    Space(super::feature3::Feature3),
}

/// Reads a feature file: an `.stl` surface (3D), else text of 2D (`x y`) or 3D (`x y z`)
/// points (format in the module doc); every point line must have as many coordinates as the
/// first. Errors name the file and line.
pub fn read_feature_any(path: &Path) -> Result<FeatureFile> {
    if super::feature3::is_surface_file(path) {
        return Ok(FeatureFile::Space(super::feature3::Feature3::read(path)?));
    }
    let text = read_text(path)?;
    let first = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .find(|l| !l.is_empty())
        .map_or(2, |l| l.split_whitespace().count());
    Ok(if first == 3 {
        FeatureFile::Space(super::feature3::Feature3 {
            lines: parse_feature3(path, &text)?,
            triangles: Vec::new(),
        })
    } else {
        FeatureFile::Plane(parse_feature(path, &text)?)
    })
}

fn parse_points<const D: usize>(path: &Path, text: &str) -> Result<Vec<Vec<[f64; D]>>> {
    let form = if D == 2 { "'x y'" } else { "'x y z'" };
    let count = if D == 2 { "two" } else { "three" };
    let mut lines: Vec<Vec<[f64; D]>> = Vec::new();
    // The current polyline and the line its first point was on.
    let mut cur: Vec<[f64; D]> = Vec::new();
    let mut cur_start = 0usize;
    let mut close = |cur: &mut Vec<[f64; D]>, start: usize| -> Result<()> {
        match cur.len() {
            0 => Ok(()),
            1 => Err(Error::parse(
                path,
                Some(start),
                "a polyline of one point (each polyline needs at least two; a blank line \
                 ends a polyline)",
            )),
            _ => {
                lines.push(std::mem::take(cur));
                Ok(())
            }
        }
    };
    let mut line_no = 0;
    for raw in text.lines() {
        line_no += 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            // A comment-only line does not end a polyline; a blank one does.
            if raw.trim().is_empty() {
                close(&mut cur, cur_start)?;
            }
            continue;
        }
        let fields: Vec<&str> = content.split_whitespace().collect();
        if fields.len() != D {
            return Err(Error::parse(
                path,
                Some(line_no),
                format!(
                    "expected {count} numbers {form}, found {} field(s): '{content}'",
                    fields.len()
                ),
            ));
        }
        let mut xy = [0.0; D];
        for (k, f) in fields.iter().enumerate() {
            let v: f64 = f.parse().map_err(|_| {
                Error::parse(
                    path,
                    Some(line_no),
                    format!("'{f}' is not a number (expected {form})"),
                )
            })?;
            if !v.is_finite() {
                return Err(Error::parse(
                    path,
                    Some(line_no),
                    format!("coordinate '{f}' is not finite"),
                ));
            }
            xy[k] = v;
        }
        if cur.last() == Some(&xy) {
            let shown: Vec<String> = xy.iter().map(|v| v.to_string()).collect();
            return Err(Error::parse(
                path,
                Some(line_no),
                format!("point ({}) repeats the previous point", shown.join(", ")),
            ));
        }
        if cur.is_empty() {
            cur_start = line_no;
        }
        cur.push(xy);
    }
    close(&mut cur, cur_start)?;
    if lines.is_empty() {
        return Err(Error::parse(
            path,
            None,
            format!("no polyline (a feature file holds {form} points, one per line)"),
        ));
    }
    Ok(lines)
}

/// Unsigned distance from each point to the nearest segment of the open polylines `lines`,
/// through the kernel's closest-primitive index (batched over threads; the result does not
/// depend on the split). Every distance is `+∞` when there is no segment.
pub fn polyline_distance(
    lines: &[Vec<DVec2>],
    points: &[DVec2],
    builder: &dyn ClosestPrimitiveBuilder,
) -> Result<Vec<f64>> {
    let mut pts = Vec::new();
    let mut segs = Vec::new();
    for l in lines {
        let base = pts.len() as u32;
        pts.extend_from_slice(l);
        for k in 1..l.len() as u32 {
            segs.push([base + k - 1, base + k]);
        }
    }
    if segs.is_empty() {
        return Ok(vec![f64::INFINITY; points.len()]);
    }
    let index = builder.segments_2d(&pts, &segs)?;
    let closest = crate::distance::closest_batched(&*index, points)?;
    Ok(closest.iter().map(|c| c.distance).collect())
}

/// Which components take a feature, by component index in the merge (0 is the background).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Features(pub BTreeMap<usize, Vec<Vec<DVec2>>>);

impl Features {
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The feature of component `k`.
    pub fn get(&self, k: usize) -> Option<&[Vec<DVec2>]> {
        self.0.get(&k).map(|v| v.as_slice())
    }

    /// The features of step `step` of an N-component merge as a two-component merge sees
    /// them: component `step + 1` becomes the overset, index 1.
    pub fn for_step(&self, step: usize) -> Features {
        Features(
            self.0
                .get(&(step + 1))
                .map(|l| BTreeMap::from([(1, l.clone())]))
                .unwrap_or_default(),
        )
    }

    /// Refuses a feature on the background (index 0: later steps' backgrounds are merged
    /// meshes) or on a component that does not exist.
    pub fn check(&self, names: &[String]) -> Result<()> {
        for &k in self.0.keys() {
            if k == 0 {
                return Err(Error::BadOption(format!(
                    "a feature on the background '{}': only an overset (a patch) can take \
                     its distance from a feature",
                    names.first().map(String::as_str).unwrap_or("")
                )));
            }
            if k >= names.len() {
                return Err(Error::BadOption(format!(
                    "a feature on component {k}, but there are only {} components (0-based)",
                    names.len()
                )));
            }
        }
        Ok(())
    }
}

/// The checks a feature's input passes in either dimension: no walls (`walls` of them,
/// named `what`), each polyline (point count, all points finite) of two finite points or more.
pub(super) fn check_feature_input(
    walls: usize,
    what: &str,
    lines: impl IntoIterator<Item = (usize, bool)>,
) -> std::result::Result<(), String> {
    if walls > 0 {
        return Err(format!(
            "has {walls} {what}: a feature distance replaces the wall distance, so it is for \
             wall-less patches only"
        ));
    }
    let lines: Vec<(usize, bool)> = lines.into_iter().collect();
    if let Some(&(n, _)) = lines.iter().find(|&&(n, _)| n < 2) {
        return Err(format!(
            "a feature polyline has {n} point(s); it needs at least two"
        ));
    }
    if lines.iter().any(|&(_, finite)| !finite) {
        return Err("a feature point is not finite".into());
    }
    Ok(())
}

impl Component {
    /// Makes this (wall-less) component feature-driven (thesis §3.2): its auxiliary quadtree
    /// is refined along the feature polylines to the outer boundary's cell size, and its
    /// distance at every auxiliary node becomes the unsigned distance to the polylines, so
    /// `d_ov` in the criterion is the distance to the feature. Errors: the component has
    /// walls (their distance is what a near-body mesh is cut by), a polyline has fewer than
    /// two points, or no feature point lies inside the component's domain.
    pub fn use_feature_distance(&mut self, lines: &[Vec<DVec2>], backend: Backend) -> Result<()> {
        let bad = |msg: String| Error::Component {
            component: self.name.clone(),
            msg,
        };
        check_feature_input(
            self.walls.len(),
            "wall loop(s)",
            lines
                .iter()
                .map(|l| (l.len(), l.iter().all(|p| p.is_finite()))),
        )
        .map_err(bad)?;
        let set = self.outer_set().clone();
        let outer = self.outer_polylines();
        if !lines.iter().flatten().any(|&p| set.contains(p)) {
            return Err(bad(
                "no point of the feature lies inside the component's domain".into(),
            ));
        }
        let tree = &mut self.grid.tree;
        let level = tree.level_for(self.grid.outer_spacing);
        for l in lines {
            for w in l.windows(2) {
                tree.refine_segment(w[0], w[1], level);
            }
        }
        tree.balance();
        tree.finalize();
        let nodes = tree.nodes();
        let cp = backend.closest_primitive()?;
        self.grid.inside = nodes.iter().map(|&p| set.contains(p)).collect();
        self.outer_distance = signed_distance(&outer, nodes, Inside::Positive, &*cp)?;
        self.distance = polyline_distance(lines, nodes, &*cp)?;
        Ok(())
    }
}

/// Brute-force distance to open polylines (for tests).
pub fn brute_force_polyline_distance(lines: &[Vec<DVec2>], p: DVec2) -> f64 {
    lines
        .iter()
        .flat_map(|l| l.windows(2))
        .map(|w| super::point_segment_distance(p, w[0], w[1]))
        .fold(f64::INFINITY, f64::min)
}

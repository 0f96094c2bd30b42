//! The merge report (`--report`, and the summary printed after a merge): what happened to
//! each component's cells, each step, the fill's angles, the area identity and the times.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::{MergedMany, StageTime};
use crate::gapfill::ORIGIN_FILL;
use crate::mesh::{CellKind, Mesh};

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
    /// The shared wall of the step (found, over which lengths, who won, the zipper).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shared_wall: Option<crate::sharedwall::SharedWallReport>,
    /// The step's fill triangles still under the guaranteed angle (0.8 of `--min-angle`),
    /// worst first, with their causes and places (the clean-up gave way where it could).
    pub fill_under_target: Vec<super::FillSliver>,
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
    /// Leading steps taken as they were from the session's last merge (their components,
    /// placements and options unchanged; `Session::with_step_reuse`).
    pub steps_reused: usize,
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
                shared_wall: step.outcome.shared_wall.clone(),
                fill_under_target: step.outcome.fill_slivers.clone(),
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
        // A body counts once: an overset's wall loop on an earlier component's (a shared
        // wall all round; bodies do not intersect otherwise) is that body again. Component
        // frames are taken as placed by each step.
        let mut counted: Vec<Vec<glam::DVec2>> = first.components[0]
            .walls
            .iter()
            .map(|w| first.placements[0].apply_all(&w.points))
            .collect();
        let mut bodies: f64 = first.components[0].walls.iter().map(loop_area).sum();
        for step in &m.steps {
            let rigid = step.placements.last().expect("a step has an overset");
            for w in &step.overset_component().walls {
                let pts = rigid.apply_all(&w.points);
                let c = crate::mesh::polygon_centroid(&pts);
                if !counted
                    .iter()
                    .any(|b| crate::geometry::plane::point_in_polygon(c, b))
                {
                    bodies += loop_area(w);
                    counted.push(pts);
                }
            }
        }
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
            reused: reused_names(&m.names, &m.prepare),
            time_saved_seconds: time_saved(&m.prepare),
            prepare_seconds: m.prepare.iter().map(|p| p.seconds).sum(),
            steps_reused: m.steps_reused,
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
        for w in self.steps.iter().filter_map(|st| st.shared_wall.as_ref()) {
            let tol = if w.tolerance_given {
                format!("{:.3e} (given)", w.tolerance_min)
            } else {
                format!(
                    "{:.3e}..{:.3e} (local: max({} × wall edge, {} × sagitta))",
                    w.tolerance_min,
                    w.tolerance_max,
                    crate::sharedwall::TOLERANCE_FACTOR,
                    crate::sharedwall::SAGITTA_FACTOR
                )
            };
            let _ = writeln!(
                s,
                "shared wall: {} ({:.6} long) and {} ({:.6} long), {} wins (priority {} vs {}); \
                 tolerance {tol}, largest distance {:.3e} at ({:.6}, {:.6}); kept {:.6}, \
                 degenerated {:.6}, zipper {} edges {:.3e} long, smallest zipper angle {:.1}°",
                w.background,
                w.background_length,
                w.overset,
                w.overset_length,
                w.winner,
                w.background_priority,
                w.overset_priority,
                w.max_distance,
                w.max_distance_at[0],
                w.max_distance_at[1],
                w.kept_length,
                w.degenerated_length,
                w.zipper_edges,
                w.zipper_length,
                w.zipper_min_angle_deg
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
        if self.steps_reused > 0 {
            let _ = writeln!(
                s,
                "steps: {} of {} reused from the last merge",
                self.steps_reused,
                self.steps.len()
            );
        }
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
            const SHOWN: usize = 5;
            for u in st.fill_under_target.iter().take(SHOWN) {
                let _ = writeln!(
                    s,
                    "  fill triangle under the guaranteed angle: {:.2}° at ({:.6}, {:.6}), {:?} \
                     (sharpest hull corner there {:.1}°)",
                    u.angle_deg, u.at[0], u.at[1], u.cause, u.hull_corner_deg
                );
            }
            if st.fill_under_target.len() > SHOWN {
                let _ = writeln!(
                    s,
                    "  and {} more under the guaranteed angle (see --report)",
                    st.fill_under_target.len() - SHOWN
                );
            }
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

/// The names of the components whose prepared work was reused (kept or read from the cache),
/// for the 2D and 3D reports.
pub(super) fn reused_names(names: &[String], prepare: &[PrepareInfo]) -> Vec<String> {
    names
        .iter()
        .zip(prepare)
        .filter(|(_, p)| p.reused)
        .map(|(n, _)| n.clone())
        .collect()
}

/// Prepare time the reuse saved: each reused component's prepare time less what reusing it
/// cost now (reading a cache entry), for the 2D and 3D reports.
pub(super) fn time_saved(prepare: &[PrepareInfo]) -> f64 {
    prepare
        .iter()
        .filter(|p| p.reused)
        .map(|p| (p.prepare_seconds - p.seconds).max(0.0))
        // An empty f64 sum is -0.0; the report says 0.
        .fold(0.0, |a, b| a + b)
}

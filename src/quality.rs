//! Quality report of a mesh: counts, measures, angles, aspect ratios.
//!
//! - Angles, in degrees. 2D: the corner angles of every cell, measured inside the cell for
//!   its orientation (above 180° at a reflex corner; an inverted cell shows angles near
//!   360°). 3D: the dihedral angles of every cell at each of its edges, between the outward
//!   (Newell) normals of the two faces meeting there (above 180° at a concave edge).
//! - Aspect ratio: the edge ratio, longest over shortest edge of the cell (Verdict's
//!   "edge ratio"; 1 for a square, cube or equilateral triangle). Cells with a zero-length
//!   edge have none ([`validate()`](crate::mesh::validate()) reports them).
//! - Measures are signed (area in 2D, volume in 3D): an inverted cell has a negative one.
//!
//! Cells whose kind, vertex count or points make them unmeasurable (wrong dimension, wrong
//! vertex count, an index out of range, a non-finite coordinate) are counted in
//! `cells_by_kind` but left out of every statistic; `measured_cells` says how many remain.
//! Nothing here panics on a broken mesh.

use std::collections::BTreeMap;
use std::fmt;

use glam::{DVec2, DVec3};
use rayon::prelude::*;
use serde::Serialize;

use crate::mesh::{solid_signed_volume, tet_signed_volume, CellKind, Mesh};

mod solid;
pub use solid::{
    foam_cell_centres, foam_face_centre_and_area, NonOrthogonality, Skewness, SolidQuality,
    VolumeIdentity, HIGH_SKEWNESS, SEVERE_NON_ORTHOGONALITY,
};

/// Length of each worst-cells list.
pub const WORST: usize = 10;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct KindCount {
    pub kind: CellKind,
    pub count: usize,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct MarkerCount {
    pub name: String,
    pub tag: i32,
    pub dim: usize,
    /// Cells carrying this marker.
    pub cells: usize,
    /// Boundary elements carrying this marker.
    pub boundary_elements: usize,
}

/// A per-cell value with the cell it belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CellValue {
    pub cell: usize,
    pub kind: CellKind,
    pub value: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
}

/// Smallest and largest angle over the cells of one kind.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KindAngles {
    pub kind: CellKind,
    /// Measured cells of this kind.
    pub cells: usize,
    pub min: CellValue,
    pub max: CellValue,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct WorstCells {
    /// Largest aspect ratios, worst first.
    pub aspect_ratio: Vec<CellValue>,
    /// Smallest minimum angles of a cell (degrees), worst first.
    pub min_angle: Vec<CellValue>,
    /// Largest maximum angles of a cell (degrees), worst first.
    pub max_angle: Vec<CellValue>,
    /// Smallest signed measures, worst (most negative) first.
    pub measure: Vec<CellValue>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QualityReport {
    pub dim: usize,
    pub points: usize,
    pub cells: usize,
    pub boundary_elements: usize,
    /// Cell counts per kind, in [`CellKind`] order; kinds absent from the mesh are omitted.
    pub cells_by_kind: Vec<KindCount>,
    /// Every marker with the number of cells and boundary elements carrying it.
    pub markers: Vec<MarkerCount>,
    /// Cells included in the statistics below.
    pub measured_cells: usize,
    /// Sum of the signed cell measures: the mesh's area (2D) or volume (3D).
    pub total_measure: f64,
    pub min_measure: Option<CellValue>,
    pub max_measure: Option<CellValue>,
    /// "corner" (2D) or "dihedral" (3D): which angles `min_angle` / `max_angle` are.
    pub angle_kind: &'static str,
    /// Smallest angle over all cells, degrees.
    pub min_angle: Option<CellValue>,
    /// Largest angle over all cells, degrees.
    pub max_angle: Option<CellValue>,
    /// Edge ratio over the cells that have one.
    pub aspect_ratio: Option<Stats>,
    /// The cell achieving the largest edge ratio.
    pub max_aspect_ratio: Option<CellValue>,
    pub worst: WorstCells,
    /// 3D only: dihedral angles per kind, OpenFOAM's non-orthogonality and skewness, regions,
    /// volume identity (see [`SolidQuality`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub solid: Option<SolidQuality>,
}

#[derive(Debug, Clone, Copy)]
struct Metrics {
    measure: f64,
    min_angle: f64,
    max_angle: f64,
    aspect: Option<f64>,
}

/// Edges of a solid kind as (a, b, face containing a→b, face containing b→a), local indices.
fn edge_table(kind: CellKind) -> Vec<(usize, usize, usize, usize)> {
    let faces = kind.faces();
    let mut out = Vec::new();
    for (fi, f) in faces.iter().enumerate() {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            if a < b {
                let fj = faces
                    .iter()
                    .position(|g| (0..g.len()).any(|m| g[m] == b && g[(m + 1) % g.len()] == a));
                if let Some(fj) = fj {
                    out.push((a, b, fi, fj));
                }
            }
        }
    }
    out
}

fn newell(pts: &[DVec3], face: &[usize]) -> DVec3 {
    let mut n = DVec3::ZERO;
    for k in 0..face.len() {
        let a = pts[face[k]];
        let b = pts[face[(k + 1) % face.len()]];
        n += DVec3::new(
            (a.y - b.y) * (a.z + b.z),
            (a.z - b.z) * (a.x + b.x),
            (a.x - b.x) * (a.y + b.y),
        );
    }
    n * 0.5
}

fn usable(mesh: &Mesh, i: usize) -> bool {
    let kind = mesh.cells.kind(i);
    let nodes = mesh.cells.nodes(i);
    kind.dim() == mesh.dim
        && match kind.vertex_count() {
            Some(n) => n == nodes.len(),
            None => nodes.len() >= 3,
        }
        && nodes
            .iter()
            .all(|&n| mesh.points.get(n as usize).is_some_and(|p| p.is_finite()))
}

fn ratio(min_edge: f64, max_edge: f64) -> Option<f64> {
    (min_edge > 0.0).then(|| max_edge / min_edge)
}

fn metrics_2d(pts: &[DVec2]) -> Metrics {
    let n = pts.len();
    let o = pts[0];
    let mut area = 0.0;
    for k in 1..n - 1 {
        area += (pts[k] - o).perp_dot(pts[k + 1] - o);
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut emin, mut emax) = (f64::INFINITY, 0.0f64);
    for k in 0..n {
        let p = pts[k];
        let prev = pts[(k + n - 1) % n] - p;
        let next = pts[(k + 1) % n] - p;
        // Counter-clockwise from `next` to `prev`: the angle inside a CCW cell.
        let mut a = next.perp_dot(prev).atan2(next.dot(prev));
        if a < 0.0 {
            a += std::f64::consts::TAU;
        }
        lo = lo.min(a);
        hi = hi.max(a);
        let e = next.length();
        emin = emin.min(e);
        emax = emax.max(e);
    }
    Metrics {
        measure: 0.5 * area,
        min_angle: lo.to_degrees(),
        max_angle: hi.to_degrees(),
        aspect: ratio(emin, emax),
    }
}

fn metrics_3d(
    kind: CellKind,
    nodes: &[u32],
    points: &[DVec3],
    edges: &[(usize, usize, usize, usize)],
) -> Metrics {
    let pts: Vec<DVec3> = nodes.iter().map(|&n| points[n as usize]).collect();
    let measure = if kind == CellKind::Tetra {
        tet_signed_volume(pts[0], pts[1], pts[2], pts[3])
    } else {
        solid_signed_volume(kind, nodes, points)
    };
    let normals: Vec<DVec3> = kind.faces().iter().map(|f| newell(&pts, f)).collect();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut emin, mut emax) = (f64::INFINITY, 0.0f64);
    for &(a, b, fi, fj) in edges {
        let (ni, nj) = (normals[fi], normals[fj]);
        let c = ni.cross(nj);
        let between = c.length().atan2(ni.dot(nj));
        // Face fi holds a→b: the edge is convex when (ni × nj)·(b − a) ≥ 0.
        let convex = c.dot(pts[b] - pts[a]) >= 0.0;
        let d = if convex {
            std::f64::consts::PI - between
        } else {
            std::f64::consts::PI + between
        };
        lo = lo.min(d);
        hi = hi.max(d);
        let e = (pts[b] - pts[a]).length();
        emin = emin.min(e);
        emax = emax.max(e);
    }
    Metrics {
        measure,
        min_angle: lo.to_degrees(),
        max_angle: hi.to_degrees(),
        aspect: ratio(emin, emax),
    }
}

/// Smallest and largest dihedral angle (degrees) of one solid cell, measured as [`quality`]
/// does (Newell face normals; above 180° at a concave edge).
pub fn solid_dihedral_range(kind: CellKind, nodes: &[u32], points: &[DVec3]) -> (f64, f64) {
    let m = metrics_3d(kind, nodes, points, &edge_table(kind));
    (m.min_angle, m.max_angle)
}

/// The `WORST` cells by `key`, smallest key first, ties by cell id.
fn worst(values: &[(usize, f64)], mesh: &Mesh, mut key: impl FnMut(f64) -> f64) -> Vec<CellValue> {
    let mut v: Vec<(f64, usize, f64)> = values
        .iter()
        .filter(|x| !x.1.is_nan())
        .map(|&(c, x)| (key(x), c, x))
        .collect();
    let cmp =
        |a: &(f64, usize, f64), b: &(f64, usize, f64)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    if v.len() > WORST {
        v.select_nth_unstable_by(WORST, cmp);
        v.truncate(WORST);
    }
    v.sort_by(cmp);
    v.into_iter()
        .map(|(_, cell, value)| CellValue {
            cell,
            kind: mesh.cells.kind(cell),
            value,
        })
        .collect()
}

/// Counts, measures, angles and aspect ratios of a mesh (see the module doc for definitions).
pub fn quality(mesh: &Mesh) -> QualityReport {
    let n = mesh.cells.len();
    let mut by_kind: BTreeMap<CellKind, usize> = BTreeMap::new();
    for &k in mesh.cells.kinds() {
        *by_kind.entry(k).or_default() += 1;
    }
    let mut markers: Vec<MarkerCount> = mesh
        .markers
        .iter()
        .map(|m| MarkerCount {
            name: m.name.clone(),
            tag: m.tag,
            dim: m.dim,
            cells: 0,
            boundary_elements: 0,
        })
        .collect();
    for &m in &mesh.cell_marker {
        if let Some(mc) = markers.get_mut(m as usize) {
            mc.cells += 1;
        }
    }
    for &m in &mesh.boundary_marker {
        if let Some(mc) = markers.get_mut(m as usize) {
            mc.boundary_elements += 1;
        }
    }

    let solid = [
        CellKind::Tetra,
        CellKind::Pyramid,
        CellKind::Prism,
        CellKind::Hexahedron,
    ];
    let tables: Vec<Vec<(usize, usize, usize, usize)>> =
        solid.iter().map(|&k| edge_table(k)).collect();
    let metrics: Vec<Option<Metrics>> = (0..n)
        .into_par_iter()
        .map(|i| {
            if !usable(mesh, i) {
                return None;
            }
            let kind = mesh.cells.kind(i);
            let nodes = mesh.cells.nodes(i);
            Some(if kind.dim() == 2 {
                let pts: Vec<DVec2> = nodes
                    .iter()
                    .map(|&v| mesh.points[v as usize].truncate())
                    .collect();
                metrics_2d(&pts)
            } else {
                let t = solid.iter().position(|&k| k == kind).unwrap_or(0);
                metrics_3d(kind, nodes, &mesh.points, &tables[t])
            })
        })
        .collect();

    let measured: Vec<(usize, Metrics)> = metrics
        .iter()
        .enumerate()
        .filter_map(|(i, m)| m.map(|m| (i, m)))
        .collect();
    let cv = |cell: usize, value: f64| CellValue {
        cell,
        kind: mesh.cells.kind(cell),
        value,
    };
    let pick = |vals: &[(usize, f64)], want_max: bool| -> Option<CellValue> {
        let mut best: Option<(usize, f64)> = None;
        for &(c, v) in vals {
            if v.is_nan() {
                continue;
            }
            let better = match best {
                None => true,
                Some((_, b)) => {
                    if want_max {
                        v > b
                    } else {
                        v < b
                    }
                }
            };
            if better {
                best = Some((c, v));
            }
        }
        best.map(|(c, v)| cv(c, v))
    };
    let measures: Vec<(usize, f64)> = measured.iter().map(|(i, m)| (*i, m.measure)).collect();
    let mins: Vec<(usize, f64)> = measured.iter().map(|(i, m)| (*i, m.min_angle)).collect();
    let maxs: Vec<(usize, f64)> = measured.iter().map(|(i, m)| (*i, m.max_angle)).collect();
    let aspects: Vec<(usize, f64)> = measured
        .iter()
        .filter_map(|(i, m)| m.aspect.map(|a| (*i, a)))
        .collect();
    let aspect_ratio = (!aspects.is_empty()).then(|| Stats {
        min: aspects.iter().map(|a| a.1).fold(f64::INFINITY, f64::min),
        max: aspects
            .iter()
            .map(|a| a.1)
            .fold(f64::NEG_INFINITY, f64::max),
        mean: aspects.iter().map(|a| a.1).sum::<f64>() / aspects.len() as f64,
    });

    let solid = (mesh.dim == 3).then(|| {
        let mut by_kind: BTreeMap<CellKind, KindAngles> = BTreeMap::new();
        for (i, m) in &measured {
            let kind = mesh.cells.kind(*i);
            if kind.dim() != 3 || m.min_angle.is_nan() || m.max_angle.is_nan() {
                continue;
            }
            let e = by_kind.entry(kind).or_insert(KindAngles {
                kind,
                cells: 0,
                min: cv(*i, m.min_angle),
                max: cv(*i, m.max_angle),
            });
            e.cells += 1;
            if m.min_angle < e.min.value {
                e.min = cv(*i, m.min_angle);
            }
            if m.max_angle > e.max.value {
                e.max = cv(*i, m.max_angle);
            }
        }
        solid::solid_quality(mesh, by_kind.into_values().collect())
    });

    QualityReport {
        dim: mesh.dim,
        points: mesh.points.len(),
        cells: n,
        boundary_elements: mesh.boundary.len(),
        cells_by_kind: by_kind
            .into_iter()
            .map(|(kind, count)| KindCount { kind, count })
            .collect(),
        markers,
        measured_cells: measured.len(),
        total_measure: measures.iter().map(|m| m.1).sum(),
        min_measure: pick(&measures, false),
        max_measure: pick(&measures, true),
        angle_kind: if mesh.dim == 3 { "dihedral" } else { "corner" },
        min_angle: pick(&mins, false),
        max_angle: pick(&maxs, true),
        aspect_ratio,
        max_aspect_ratio: pick(&aspects, true),
        worst: WorstCells {
            aspect_ratio: worst(&aspects, mesh, |x| -x),
            min_angle: worst(&mins, mesh, |x| x),
            max_angle: worst(&maxs, mesh, |x| -x),
            measure: worst(&measures, mesh, |x| x),
        },
        solid,
    }
}

impl fmt::Display for QualityReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kinds = self
            .cells_by_kind
            .iter()
            .map(|k| format!("{} {}", k.count, k.kind.name()))
            .collect::<Vec<_>>()
            .join(", ");
        writeln!(
            f,
            "{}D mesh: {} points, {} cells ({kinds}), {} boundary elements",
            self.dim, self.points, self.cells, self.boundary_elements
        )?;
        for m in &self.markers {
            writeln!(
                f,
                "  marker '{}' (tag {}, {}D): {} cells, {} boundary elements",
                m.name, m.tag, m.dim, m.cells, m.boundary_elements
            )?;
        }
        let what = if self.dim == 3 { "volume" } else { "area" };
        writeln!(f, "total {what}: {}", sig(self.total_measure, 10))?;
        let cell = |c: &Option<CellValue>| match c {
            Some(c) => format!("{} (cell {})", sig(c.value, 6), c.cell),
            None => "-".into(),
        };
        writeln!(
            f,
            "cell {what}: min {}, max {}",
            cell(&self.min_measure),
            cell(&self.max_measure)
        )?;
        writeln!(
            f,
            "{} angle (degrees): min {}, max {}",
            self.angle_kind,
            cell(&self.min_angle),
            cell(&self.max_angle)
        )?;
        match &self.aspect_ratio {
            Some(s) => writeln!(
                f,
                "edge ratio: min {}, mean {}, max {}",
                sig(s.min, 4),
                sig(s.mean, 4),
                cell(&self.max_aspect_ratio)
            )?,
            None => writeln!(f, "edge ratio: -")?,
        }
        if let Some(s) = &self.solid {
            write!(f, "{s}")?;
        }
        Ok(())
    }
}

impl fmt::Display for SolidQuality {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cell = |c: &CellValue| format!("{} (cell {})", sig(c.value, 6), c.cell);
        for k in &self.dihedral_by_kind {
            writeln!(
                f,
                "  {} ({} cells): dihedral min {}, max {}",
                k.kind.name(),
                k.cells,
                cell(&k.min),
                cell(&k.max)
            )?;
        }
        match &self.non_orthogonality {
            Some(o) => writeln!(
                f,
                "non-orthogonality (OpenFOAM, degrees): max {} (cells {} and {}), average {} \
                 over {} interior faces, {} above {SEVERE_NON_ORTHOGONALITY}",
                sig(o.max, 6),
                o.worst_cells[0],
                o.worst_cells[1],
                sig(o.average, 6),
                o.faces,
                o.severe
            )?,
            None => writeln!(
                f,
                "non-orthogonality (OpenFOAM, degrees): - (no interior face)"
            )?,
        }
        if let Some(s) = &self.skewness {
            let cells: Vec<String> = s.worst_cells.iter().map(|c| c.to_string()).collect();
            writeln!(
                f,
                "skewness (OpenFOAM): max {} (face of cell(s) {}), {} faces above {HIGH_SKEWNESS}",
                sig(s.max, 6),
                cells.join(" and "),
                s.high
            )?;
        }
        let v = &self.volume;
        writeln!(
            f,
            "volume identity: cells {}, outer shell(s) {} ({}) − bodies {} ({}) = {}, \
             relative difference {:.2e}",
            sig(v.cells, 12),
            sig(v.outer, 12),
            v.outer_shells,
            sig(v.bodies, 12),
            v.body_shells,
            sig(v.outer - v.bodies, 12),
            v.relative_difference
        )
    }
}

/// `x` with `digits` significant digits, in plain notation for moderate magnitudes.
fn sig(x: f64, digits: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let e = x.abs().log10().floor() as i32;
    if (-4..6).contains(&e) {
        let decimals = (digits as i32 - 1 - e).max(0) as usize;
        format!("{x:.decimals$}")
    } else {
        format!("{x:.prec$e}", prec = digits.saturating_sub(1))
    }
}

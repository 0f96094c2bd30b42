//! Resource limits: the memory a merge will need, estimated up front from the components'
//! boundaries alone (before any auxiliary grid is built), so that a spacing far too fine for
//! the domain is refused with a clear error instead of ending in an OOM kill.
//!
//! What dominates is the auxiliary quadtree of each component of each step (thesis
//! §2.1.1.1): it is refined to the pierce spacing h along every wall and 2:1 balanced, so
//! its leaves form a band along the walls whose width grows geometrically away from them:
//! about [`LEAVES_PER_WALL_CELL`] leaves per h of wall perimeter, bounded by the root box's
//! area over h². The medial-axis refinement (at the finest wall level) adds the camber lines
//! inside the bodies ([`MEDIAL_FRACTION`] of the walls' leaves) and, what can be far larger,
//! the Voronoi rays that leave a cove or the gap between two bodies and run to the root box;
//! those are found from the walls' convex hull. An N-component merge keeps every step's grids
//! (the report and the debug dump use them), so the steps add up; the background of step k is
//! the result so far and carries the walls of every component merged before it.
//!
//! Calibration on the fixtures (30P30N four components, NACA0012, cylinder, two rotors, with
//! and without the medial axis): estimated/actual leaves 0.56–2.1 per grid; estimated/peak
//! resident memory 1.2–1.4 on 30P30N (tests/limits.rs).

use glam::DVec2;

use crate::auxgrid::piercing::{loop_spacing, Spacing};
use crate::component::Component;
use crate::merge::MergeOptions;
use crate::mesh::Mesh;
use crate::{Error, Result};

/// Leaves of a 2:1 balanced quadtree per finest cell along a refined curve (0.9–1.3 of the
/// actual count on the fixtures without medial refinement).
pub const LEAVES_PER_WALL_CELL: f64 = 4.4;
/// Leaves of the medial-axis refinement inside the bodies (camber lines), as a fraction of
/// the walls' leaves.
pub const MEDIAL_FRACTION: f64 = 0.25;
/// Bytes per auxiliary leaf over the whole merge: the tree (arena, leaves, nodes with their
/// key map, leaf cycles), the per-node fields (inside, wall and outer distance, the
/// transferred distances and the criterion of the hole cutting) and the build's scratch;
/// fitted to the peak resident memory of 30P30N merges at several wall spacings.
pub const BYTES_PER_LEAF: f64 = 180.0;
/// Bytes per mesh point and per cell (coordinates, CSR connectivity, fields, the topology
/// maps of validation and gap fill), and the process's own footprint.
pub const BYTES_PER_POINT: f64 = 80.0;
pub const BYTES_PER_CELL: f64 = 120.0;
pub const BASE_BYTES: f64 = 8.0 * 1024.0 * 1024.0;

/// The estimated auxiliary grid of one component in one merge step.
#[derive(Debug, Clone, PartialEq)]
pub struct GridEstimate {
    /// The component as the merge names it (`a+b` for the result so far).
    pub component: String,
    /// 1-based merge step.
    pub step: usize,
    /// Finest wall spacing (a quadtree cell size; the outer boundary's when it has no walls).
    pub spacing: f64,
    pub leaves: f64,
    pub bytes: f64,
}

/// The estimated peak memory of a merge.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeEstimate {
    pub grids: Vec<GridEstimate>,
    pub mesh_bytes: f64,
    pub total_bytes: f64,
}

impl MergeEstimate {
    /// The grid that needs the most memory.
    pub fn largest(&self) -> Option<&GridEstimate> {
        self.grids.iter().max_by(|a, b| a.bytes.total_cmp(&b.bytes))
    }
}

/// The boundary loops of one component: outer (far field or fringe) and walls.
struct Loops {
    outer: Vec<Vec<DVec2>>,
    walls: Vec<Vec<DVec2>>,
}

/// Estimates the memory of `merge_many(components, opts)`. Errors are the ones the merge
/// itself would report for a component whose boundaries cannot be found.
pub fn estimate_merge<S: AsRef<str>, M: std::borrow::Borrow<Mesh>>(
    components: &[(S, M)],
    opts: &MergeOptions,
) -> Result<MergeEstimate> {
    let mut loops = Vec::with_capacity(components.len());
    let mut mesh_bytes = 0.0;
    for (name, mesh) in components {
        let mesh = mesh.borrow();
        let (_, walls, outer) = Component::boundaries(mesh.clone(), name.as_ref())?;
        let pts =
            |v: Vec<crate::component::BoundaryLoop>| v.into_iter().map(|l| l.points).collect();
        loops.push(Loops {
            outer: pts(outer),
            walls: pts(walls),
        });
        mesh_bytes += mesh_estimate(mesh);
    }
    let mut grids = Vec::new();
    let names: Vec<&str> = components.iter().map(|(n, _)| n.as_ref()).collect();
    let g = &opts.prepare.grid;
    for k in 1..components.len() {
        // The result so far: component 0's outer boundary, the walls of components 0..k.
        let bg_walls: Vec<Vec<DVec2>> = loops[..k].iter().flat_map(|l| l.walls.clone()).collect();
        let bg = grid_estimate(
            &loops[0].outer,
            &bg_walls,
            g.outer_spacing,
            g.wall_spacing,
            g.medial,
        );
        let ov = grid_estimate(
            &loops[k].outer,
            &loops[k].walls,
            g.outer_spacing,
            g.wall_spacing,
            g.medial,
        );
        for ((spacing, leaves), component) in
            [(bg, names[..k].join("+")), (ov, names[k].to_string())]
        {
            grids.push(GridEstimate {
                component,
                step: k,
                spacing,
                leaves,
                bytes: leaves * BYTES_PER_LEAF,
            });
        }
        // Each step's result: about the size of its inputs (kept cells plus the fill).
        let (p, c) = components[..=k]
            .iter()
            .fold((0usize, 0usize), |(p, c), (_, m)| {
                let m = m.borrow();
                (p + m.points.len(), c + m.cells.len())
            });
        mesh_bytes += p as f64 * BYTES_PER_POINT + c as f64 * BYTES_PER_CELL;
    }
    let total_bytes = BASE_BYTES + mesh_bytes + grids.iter().map(|g| g.bytes).sum::<f64>();
    Ok(MergeEstimate {
        grids,
        mesh_bytes,
        total_bytes,
    })
}

fn mesh_estimate(m: &Mesh) -> f64 {
    m.points.len() as f64 * BYTES_PER_POINT + m.cells.len() as f64 * BYTES_PER_CELL
}

/// (finest spacing, leaves) of the auxiliary quadtree over these loops, built the way
/// [`crate::auxgrid::build`] builds it: root = bounding box × 1.02, each loop's spacing
/// rounded down to the root size over a power of two.
fn grid_estimate(
    outer: &[Vec<DVec2>],
    walls: &[Vec<DVec2>],
    outer_rule: Spacing,
    wall_rule: Spacing,
    medial: bool,
) -> (f64, f64) {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for p in outer.iter().chain(walls).flatten() {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let root = (hi - lo).max_element() * 1.02;
    if !(root.is_finite() && root > 0.0) {
        return (0.0, 1.0);
    }
    let cell = |h: f64| {
        let mut s = root;
        let mut level = 0;
        while level < crate::auxgrid::quadtree::MAX_LEVEL && s > h {
            s *= 0.5;
            level += 1;
        }
        s
    };
    let mut finest = f64::INFINITY;
    let mut leaves = 1.0;
    let mut wall_leaves = 0.0;
    let mut finest_wall = f64::INFINITY;
    for (l, rule, is_wall) in outer
        .iter()
        .map(|l| (l, outer_rule, false))
        .chain(walls.iter().map(|l| (l, wall_rule, true)))
    {
        let Some(h) = loop_spacing(l, rule).map(cell) else {
            continue;
        };
        let n = l.len();
        let perimeter: f64 = (0..n).map(|k| (l[(k + 1) % n] - l[k]).length()).sum();
        // A loop shorter than h is still refined at its vertices.
        let band = LEAVES_PER_WALL_CELL * (perimeter / h).max(1.0);
        // A band cannot hold more leaves than the root box has cells of size h.
        let band = band.min((root / h).powi(2));
        leaves += band;
        if is_wall {
            wall_leaves += band;
            finest_wall = finest_wall.min(h);
        }
        finest = finest.min(h);
    }
    if medial && finest_wall.is_finite() {
        let box_lo = 0.5 * (lo + hi) - DVec2::splat(0.5 * root);
        let rays = medial_ray_length(walls, box_lo, root, finest_wall);
        leaves += MEDIAL_FRACTION * wall_leaves + LEAVES_PER_WALL_CELL * rays / finest_wall;
    }
    let spacing = if finest_wall.is_finite() {
        finest_wall
    } else {
        finest
    };
    (spacing, leaves.min(4.0 / 3.0 * (root / finest).powi(2)))
}

/// Total length, inside the root box, of the medial-axis rays that leave the walls' convex
/// hull: the Voronoi edge between the two ends of a hull edge that bridges a pocket of one
/// wall (a cove) deeper than two cells, or the gap between two walls, runs out of the hull to
/// the root box, and the whole of it is refined to the finest wall spacing `h`.
fn medial_ray_length(walls: &[Vec<DVec2>], box_lo: DVec2, size: f64, h: f64) -> f64 {
    // (point, wall, vertex) for every wall vertex, hull by Andrew's monotone chain (CCW).
    let mut pts: Vec<(DVec2, usize, usize)> = walls
        .iter()
        .enumerate()
        .flat_map(|(w, l)| l.iter().enumerate().map(move |(i, &p)| (p, w, i)))
        .filter(|(p, _, _)| p.is_finite())
        .collect();
    if pts.len() < 3 {
        return 0.0;
    }
    pts.sort_by(|a, b| a.0.x.total_cmp(&b.0.x).then(a.0.y.total_cmp(&b.0.y)));
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut hull: Vec<(DVec2, usize, usize)> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(DVec2, usize, usize)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2].0, hull[hull.len() - 1].0, q.0) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    let hi = box_lo + DVec2::splat(size);
    let mut total = 0.0;
    for k in 0..hull.len() {
        let (a, wa, ia) = hull[k];
        let (b, wb, ib) = hull[(k + 1) % hull.len()];
        let d = b - a;
        let len = d.length();
        if len <= 2.0 * h {
            continue;
        }
        if wa == wb {
            // The shallower of the two chains between the ends is the pocket.
            let l = &walls[wa];
            let n = l.len();
            let depth = |from: usize, to: usize| {
                let mut m: f64 = 0.0;
                let mut i = from;
                while i != to {
                    m = m.max(cross(a, b, l[i]).abs() / len);
                    i = (i + 1) % n;
                }
                m
            };
            if depth(ia, ib).min(depth(ib, ia)) <= 2.0 * h {
                continue;
            }
        }
        // From the bridge's midpoint outwards (the hull is CCW: outward is to the right).
        let m = 0.5 * (a + b);
        let dir = DVec2::new(d.y, -d.x) / len;
        let mut t = f64::INFINITY;
        for (c, lo_c, hi_c) in [(0, box_lo.x, hi.x), (1, box_lo.y, hi.y)] {
            let (mc, dc) = if c == 0 { (m.x, dir.x) } else { (m.y, dir.y) };
            if dc > 0.0 {
                t = t.min((hi_c - mc) / dc);
            } else if dc < 0.0 {
                t = t.min((lo_c - mc) / dc);
            }
        }
        if t.is_finite() && t > 0.0 {
            total += t;
        }
    }
    total
}

/// Parses a memory size: a number with an optional binary suffix K, M, G, T (powers of 1024;
/// `KiB`, `MB`, ... are read the same), e.g. `500M`, `8G`, `1.5G`, `1048576`.
pub fn parse_size(text: &str) -> std::result::Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let value: f64 = num
        .parse()
        .map_err(|_| format!("'{text}' is not a size (e.g. 500M, 8G)"))?;
    let mult: f64 = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 1.0,
        "K" | "KB" | "KIB" => 1024.0,
        "M" | "MB" | "MIB" => 1024.0 * 1024.0,
        "G" | "GB" | "GIB" => 1024.0 * 1024.0 * 1024.0,
        "T" | "TB" | "TIB" => 1024.0 * 1024.0 * 1024.0 * 1024.0,
        u => return Err(format!("'{text}': unknown unit '{u}' (use K, M, G or T)")),
    };
    let bytes = value * mult;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("'{text}': the size must be at least one byte"));
    }
    Ok(bytes as u64)
}

/// A byte count for messages: `512.0 MiB`, `3.2 GiB`.
pub fn format_size(bytes: f64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    format!("{v:.1} {}", UNITS[u])
}

/// Refuses a merge whose estimate exceeds `limit` bytes, naming the component with the
/// largest auxiliary grid, the estimate, the limit and what to change.
pub fn check_memory<S: AsRef<str>, M: std::borrow::Borrow<Mesh>>(
    components: &[(S, M)],
    opts: &MergeOptions,
    limit: u64,
) -> Result<()> {
    let est = estimate_merge(components, opts)?;
    if est.total_bytes <= limit as f64 {
        return Ok(());
    }
    let msg = match est.largest() {
        Some(g) => format!(
            "the merge would need about {} of memory, more than --max-memory {}; the largest \
             part is the auxiliary quadtree of '{}' in step {} (about {:.0} leaves, {}, at wall \
             spacing {:.3e}). Use a coarser --wall-spacing (the leaves follow the walls: twice \
             the spacing, about half the leaves), --no-medial, fewer components per run, or a \
             larger --max-memory",
            format_size(est.total_bytes),
            format_size(limit as f64),
            g.component,
            g.step,
            g.leaves,
            format_size(g.bytes),
            g.spacing
        ),
        None => format!(
            "the merge would need about {} of memory, more than --max-memory {}",
            format_size(est.total_bytes),
            format_size(limit as f64)
        ),
    };
    Err(Error::Component {
        component: est
            .largest()
            .map(|g| g.component.clone())
            .unwrap_or_default(),
        msg,
    })
}

/// Bytes per input cell of a 3D merge over the whole run (the inputs, their shells and
/// topologies, octrees, the step's blanking and fill, the output and its validation), and the
/// process's footprint: fitted to the peak resident memory of the sphere benchmark
/// (BENCHMARKS.md, 1e5–1.7e6 input cells: 62, 224 and 725 MiB; this model gives 0.93–1.1 of
/// them). The octrees are a small part at the default spacing (at most 9e4 leaves there) and
/// are bounded by their own leaf limit.
pub const BYTES_PER_CELL_3D: f64 = 450.0;
pub const BASE_BYTES_3D: f64 = 24.0 * 1024.0 * 1024.0;

/// Refuses a 3D merge of meshes with these cell counts whose estimated peak memory exceeds
/// `limit` bytes, naming the largest component.
pub fn check_memory3<S: AsRef<str>, M: std::borrow::Borrow<Mesh>>(
    components: &[(S, M)],
    limit: u64,
) -> Result<()> {
    let cells: Vec<usize> = components
        .iter()
        .map(|(_, m)| m.borrow().cells.len())
        .collect();
    let total = BASE_BYTES_3D + BYTES_PER_CELL_3D * cells.iter().sum::<usize>() as f64;
    if total <= limit as f64 {
        return Ok(());
    }
    let k = (0..cells.len()).max_by_key(|&k| cells[k]).unwrap_or(0);
    let name = components
        .get(k)
        .map(|(n, _)| n.as_ref().to_string())
        .unwrap_or_default();
    Err(Error::Component {
        component: name.clone(),
        msg: format!(
            "the 3D merge would need about {} of memory ({} input cells at about {} each), \
             more than --max-memory {}; the largest input is '{}' ({} cells). Merge fewer or \
             coarser components per run, or allow more memory",
            format_size(total),
            cells.iter().sum::<usize>(),
            format_size(BYTES_PER_CELL_3D),
            format_size(limit as f64),
            name,
            cells.get(k).copied().unwrap_or(0)
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_units() {
        assert_eq!(parse_size("500M"), Ok(500 * 1024 * 1024));
        assert_eq!(parse_size("8G"), Ok(8 << 30));
        assert_eq!(parse_size("8GiB"), Ok(8 << 30));
        assert_eq!(parse_size("1.5k"), Ok(1536));
        assert_eq!(parse_size("4096"), Ok(4096));
        for bad in ["", "M", "-1G", "12Q", "0", "1e3"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
        assert_eq!(format_size(1536.0 * 1024.0 * 1024.0), "1.5 GiB");
    }
}

//! Between components: the criterion field, its zero level (marching squares) and the
//! hole-cutting region D (thesis §2.1.3).
//!
//! [`hole_region`] is the between-component stage: transfer of the wall distances between
//! the two auxiliary grids, the criterion at the overset's auxiliary nodes, and region D as
//! the marching-squares region of the level function
//!
//! φ = min(c, max(d_outer − fringe, (d_outer − d_ov)/2))
//!
//! on the overset's quadtree, where c is the overset's claim ([`criterion`]) and d_outer the
//! signed distance to the overset's outer boundary (positive inside), d_ov its wall
//! distance. The second term keeps D inside the overset's domain with a margin `fringe` from
//! its outer boundary, except within the midway surface between walls and outer boundary,
//! which D always holds (see [`level_function`]): overset cells
//! with a vertex outside D are blanked, so the overset's outermost cells go, and background
//! cells with a vertex in D are blanked, so the gap left between the two meshes is about one
//! cell of each wide and never empty. Nodes inside the overset's walls have d_ov < 0, hence a
//! positive claim (unless the background's walls are even closer), so D covers the overset's
//! bodies and the background cells across them are blanked. Overset nodes whose background
//! leaf is entirely inside a background body are blanked outright (φ < 0).

pub mod criterion;
pub mod cut3;
pub mod marching;
pub mod marching3;
pub mod region;

use std::collections::{HashMap, HashSet};

use glam::{DVec2, DVec3};

pub use criterion::Criterion;
pub use region::HoleRegion;

use crate::component::{Component, Placed};
use crate::distance::{transfer, Transferred};
use crate::mesh::{CellKind, Field, Mesh};
use crate::sharedwall::plane::SharedCut;
use crate::{Error, Result};

/// Options of [`hole_region`].
#[derive(Debug, Clone, Default)]
pub struct CutOptions {
    pub criterion: Criterion,
    /// Margin of D inside the overset's outer boundary (model units). None: the median edge
    /// length of the overset's outer boundary, one fringe cell.
    pub fringe: Option<f64>,
}

/// Per-node data of one component's auxiliary grid after the cut (for the debug dump).
#[derive(Debug, Clone)]
pub struct CutFields {
    /// The other component's wall distance at this grid's nodes.
    pub distance_other: Vec<Transferred>,
    /// The overset's claim c at each node (> 0: the overset wins), clamped to ±(root size).
    pub criterion: Vec<f64>,
}

/// The result of the hole cutting between a background and an overset. Coordinates of
/// `region` and `interface` are world coordinates (the overset as placed); the per-node
/// fields are on the overset's auxiliary grid, in its own frame.
#[derive(Debug, Clone)]
pub struct HoleCut {
    /// Region D.
    pub region: HoleRegion,
    /// The zero level of φ (the boundary of D), chained into polylines, D on their left.
    pub interface: Vec<Vec<DVec2>>,
    /// The fringe margin used.
    pub fringe: f64,
    pub overset: CutFields,
    /// φ at the overset's auxiliary nodes.
    pub phi: Vec<f64>,
}

/// Hole cutting between `background` and `overset` (items 5–8 of thesis §2.1), both unmoved:
/// [`hole_region_placed`] with one background part.
pub fn hole_region(
    background: &Component,
    overset: &Component,
    opts: &CutOptions,
) -> Result<HoleCut> {
    hole_region_placed(&[Placed::fixed(background)], &Placed::fixed(overset), opts)
}

/// Hole cutting (items 5–8 of thesis §2.1): region D where the overset wins over a
/// background made of `background`, the components merged so far, each as placed.
///
/// The background is their union: its domain is the first part's (the others lie inside
/// it), and its wall distance at a point is the minimum of the parts' transferred
/// distances, each part counting where the point lies inside its own domain (a component
/// claims by its walls where it has cells; the signed minimum is the distance to the
/// nearest wall, negative inside any body since bodies do not intersect). A node is blanked
/// outright when it is blanked in any part. Query points are mapped into each part's own
/// frame through its inverse motion, so no part is re-prepared.
///
/// Errors: the components do not overlap; a wall of one crosses a wall of the other; D is
/// empty (the overset wins nowhere).
pub fn hole_region_placed(
    background: &[Placed],
    overset: &Placed,
    opts: &CutOptions,
) -> Result<HoleCut> {
    hole_region_shared(background, overset, opts, None, &[])
}

/// [`hole_region_placed`] where the overset wins a shared wall: the overset's wall and
/// outer-boundary distances and the background's transferred distance come from `shared`
/// (see [`crate::sharedwall::plane`]), so the overset's region reaches the shared wall.
/// Wall edges in `lying` (a shared wall's edges of either side, as placed) lie on the other
/// component's wall: their crossings with it are no intersection of the bodies.
pub fn hole_region_shared(
    background: &[Placed],
    overset: &Placed,
    opts: &CutOptions,
    shared: Option<&SharedCut>,
    lying: &[[DVec2; 2]],
) -> Result<HoleCut> {
    if background.is_empty() {
        return Err(Error::BadOption("hole cutting needs a background".into()));
    }
    let bg_name = background
        .iter()
        .map(|b| b.name())
        .collect::<Vec<_>>()
        .join("+");
    let pair_err = |msg: String| Error::Components {
        first: bg_name.clone(),
        second: overset.name().to_string(),
        msg,
    };
    let ov_walls = overset.wall_polylines();
    let bits = |e: &[DVec2; 2]| {
        let k = |p: DVec2| (p.x.to_bits(), p.y.to_bits());
        let (a, b) = (k(e[0]), k(e[1]));
        if a < b {
            (a, b)
        } else {
            (b, a)
        }
    };
    let lying: HashSet<_> = lying.iter().map(bits).collect();
    let excused =
        |a: &[DVec2; 2], b: &[DVec2; 2]| lying.contains(&bits(a)) || lying.contains(&bits(b));
    for part in background {
        let bg_walls = part.wall_polylines();
        if let Some(at) = walls_touch(&bg_walls, &ov_walls, &excused) {
            return Err(pair_err(format!(
                "a wall of '{}' touches a wall of '{}' at the single point ({:.6}, {:.6}) \
                 (a trailing edge on the other body, say): the merged fluid domain would \
                 pinch there, which a conformal mesh cannot hold; move one body off the \
                 other (by at least a wall cell) or mesh the two bodies as one",
                part.name(),
                overset.name(),
                at.x,
                at.y
            )));
        }
        if let Some((a, b)) = walls_cross(&bg_walls, &ov_walls, &excused) {
            let at = crossing_point(a, b);
            return Err(pair_err(format!(
                "a wall of '{}' crosses a wall of '{}' at ({:.6}, {:.6}) (edge {:?}–{:?} \
                 crosses {:?}–{:?}); bodies must not intersect",
                part.name(),
                overset.name(),
                at.x,
                at.y,
                a[0],
                a[1],
                b[0],
                b[1]
            )));
        }
    }
    let ov = overset.component;
    let ov_world = overset.rigid.apply_all(ov.grid.tree.nodes());
    let mut ov_other = transfer_union(&ov_world, background);
    if let Some(sc) = shared {
        ov_other = sc.other(ov_other);
    }
    let overlap = ov_other
        .iter()
        .zip(&ov.grid.inside)
        .any(|(t, &inside)| inside && *t != Transferred::Outside);
    if !overlap {
        return Err(pair_err("do not overlap".into()));
    }
    let fringe = opts.fringe.unwrap_or_else(|| ov.outer_edge_length());
    if !(fringe.is_finite() && fringe >= 0.0) {
        return Err(Error::BadOption(format!(
            "fringe {fringe} must be a non-negative length"
        )));
    }
    let big = background
        .iter()
        .map(|b| b.component.grid.tree.root().size)
        .fold(ov.grid.tree.root().size, f64::max);
    let (distance, outer_distance, walls) = match shared {
        Some(sc) => (&sc.distance, &sc.outer_distance, true),
        None => (&ov.distance, &ov.outer_distance, ov.has_walls()),
    };
    let (ov_claim, phi) = level_function(
        &opts.criterion,
        &ov_other,
        distance,
        outer_distance,
        fringe,
        walls,
        big,
    );
    let contour = marching::positive_region(&ov.grid.tree, &phi);
    let place = |t: [DVec2; 3]| t.map(|p| overset.rigid.apply(p));
    let region = HoleRegion::from_triangles(contour.triangles.into_iter().map(place).collect());
    if region.triangles().is_empty() {
        return Err(pair_err(format!(
            "the hole-cutting region is empty: '{}' wins nowhere over '{bg_name}'",
            overset.name()
        )));
    }
    let interface = marching::chain(&contour.segments)
        .into_iter()
        .map(|l| overset.rigid.apply_all(&l))
        .collect();
    Ok(HoleCut {
        region,
        interface,
        fringe,
        overset: CutFields {
            distance_other: ov_other,
            criterion: ov_claim,
        },
        phi,
    })
}

/// The overset's claim c and the level function φ = min(c, max(d_outer − fringe,
/// (d_outer − d)/2)) at its auxiliary nodes (2D and 3D alike), from the background's
/// transferred distance `other`, the overset's own wall distance d and its outer-boundary
/// distance. Values are clamped to ±`big` (NaN counts as −`big`); a node blanked in the
/// background never belongs to D.
///
/// `walls`: `distance` is a wall distance (not a feature's, whose line may run out to the
/// fringe, nor +∞ of a wall-less patch). The second term keeps in D every point nearer the
/// overset's walls than its fringe
/// surface: a fringe drawn closer to a wall than twice the margin (a wing tip's leading edge
/// in a tight ellipsoid) would otherwise put D's boundary inside the boundary layer, and the
/// fill would replace prisms. Where wall and fringe are more than twice the margin apart
/// (d + d_outer ≥ 2·fringe everywhere, by the triangle inequality) it changes nothing.
pub(crate) fn level_function(
    criterion: &Criterion,
    other: &[Transferred],
    distance: &[f64],
    outer_distance: &[f64],
    fringe: f64,
    walls: bool,
    big: f64,
) -> (Vec<f64>, Vec<f64>) {
    let clamp = |v: f64| if v.is_nan() { -big } else { v.clamp(-big, big) };
    let claim: Vec<f64> = other
        .iter()
        .zip(distance)
        .map(|(t, &d_ov)| match *t {
            Transferred::Blanked => -big,
            Transferred::Outside => clamp(criterion.claim(None, d_ov)),
            Transferred::Value(d_bg) => clamp(criterion.claim(Some(d_bg), d_ov)),
        })
        .collect();
    let phi: Vec<f64> = claim
        .iter()
        .zip(outer_distance)
        .zip(distance)
        .map(|((&c, &d_out), &d_wall)| {
            let margin = if walls {
                fringe_term(d_wall, d_out, fringe)
            } else {
                d_out - fringe
            };
            c.min(clamp(margin))
        })
        .collect();
    (claim, phi)
}

/// The fringe side of φ at a node with wall distance `d_wall` and outer-boundary distance
/// `d_out` (see [`level_function`]).
fn fringe_term(d_wall: f64, d_out: f64, fringe: f64) -> f64 {
    let margin = d_out - fringe;
    // NaN or infinite wall distance (no walls): the plain margin.
    let midway = 0.5 * (d_out - d_wall);
    if midway.is_nan() {
        margin
    } else {
        margin.max(midway)
    }
}

/// The wall distance of the union of `parts` (placed components) at world points `world`:
/// outside the first part's domain `Outside`; blanked where any part blanks; else the
/// minimum of the values of the parts whose domain holds the point.
pub fn transfer_union(world: &[DVec2], parts: &[Placed]) -> Vec<Transferred> {
    let mut out: Vec<Transferred> = Vec::new();
    for (k, part) in parts.iter().enumerate() {
        let c = part.component;
        let own: Vec<DVec2>;
        let q = if part.rigid.is_identity() {
            world
        } else {
            own = world.iter().map(|&p| part.rigid.inverse_apply(p)).collect();
            &own
        };
        let t = transfer(q, &c.grid.tree, &c.distance, c.outer_set());
        if k == 0 {
            out = t;
            continue;
        }
        for (o, t) in out.iter_mut().zip(t) {
            *o = match (*o, t) {
                (Transferred::Outside, _) => Transferred::Outside,
                (Transferred::Blanked, _) | (_, Transferred::Blanked) => Transferred::Blanked,
                (v, Transferred::Outside) => v,
                (Transferred::Value(a), Transferred::Value(b)) => Transferred::Value(a.min(b)),
            };
        }
    }
    out
}

/// The debug fields of one background part against the overset (the overset's wall
/// distance transferred to the part's nodes, and the overset's claim there).
pub fn background_fields(part: &Placed, overset: &Placed, opts: &CutOptions) -> CutFields {
    let c = part.component;
    let world = part.rigid.apply_all(c.grid.tree.nodes());
    let other = transfer_union(&world, &[*overset]);
    let big = c
        .grid
        .tree
        .root()
        .size
        .max(overset.component.grid.tree.root().size);
    let clamp = |v: f64| if v.is_nan() { -big } else { v.clamp(-big, big) };
    let criterion = other
        .iter()
        .zip(&c.distance)
        .map(|(t, &d_bg)| match *t {
            Transferred::Blanked => big,
            Transferred::Outside => -big,
            Transferred::Value(d_ov) => clamp(opts.criterion.claim(Some(d_bg), d_ov)),
        })
        .collect();
    CutFields {
        distance_other: other,
        criterion,
    }
}

/// A point common to crossing segments `a` and `b` (their intersection, or for collinear
/// touching segments the touching end).
fn crossing_point(a: [DVec2; 2], b: [DVec2; 2]) -> DVec2 {
    let (r, q) = (a[1] - a[0], b[1] - b[0]);
    let den = r.perp_dot(q);
    if den != 0.0 {
        let t = ((b[0] - a[0]).perp_dot(q) / den).clamp(0.0, 1.0);
        return a[0] + t * r;
    }
    [a[0], a[1], b[0], b[1]]
        .into_iter()
        .find(|&p| {
            let on = |s: [DVec2; 2]| segments_intersect(p, p, s[0], s[1]);
            on(a) && on(b)
        })
        .unwrap_or(a[0])
}

/// The first pair of crossing wall edges (an edge of `a`, an edge of `b`) that `excused`
/// does not excuse, if any. Walls that only touch at a point also count: a wall may not run
/// into another body.
/// The point where the walls `a` and `b` touch, when they meet at one point only (a wall
/// vertex of one lying on the other) and neither body enters the other there (the edges at
/// the point lie outside the other's loops). None when they do not meet or truly cross.
fn walls_touch(
    a: &[Vec<DVec2>],
    b: &[Vec<DVec2>],
    excused: &dyn Fn(&[DVec2; 2], &[DVec2; 2]) -> bool,
) -> Option<DVec2> {
    let pairs = wall_crossings(a, b, excused, usize::MAX);
    let (ea, eb) = pairs.first()?;
    let at = [ea[0], ea[1], eb[0], eb[1]].into_iter().find(|&p| {
        // p is an end of one edge of each pair and on the other, and no other end of
        // either lies on the other edge: the pair meets at p only.
        let on = |q: DVec2, s: &[DVec2; 2]| segments_intersect(q, q, s[0], s[1]);
        let only_p = |s: &[DVec2; 2], o: &[DVec2; 2]| s.iter().all(|&q| q == p || !on(q, o));
        pairs.iter().all(|(x, y)| {
            (x.contains(&p) || y.contains(&p))
                && on(p, x)
                && on(p, y)
                && only_p(x, y)
                && only_p(y, x)
        })
    })?;
    // Each side's edges at the point: their midpoints outside the other's bodies.
    let outside = |walls: &[Vec<DVec2>], others: &[Vec<DVec2>]| {
        walls.iter().all(|w| {
            let n = w.len();
            (0..n).all(|k| {
                let (u, v) = (w[k], w[(k + 1) % n]);
                if u != at && v != at {
                    return true;
                }
                let m = 0.5 * (u + v);
                !others
                    .iter()
                    .any(|o| crate::geometry::plane::point_in_closed_polygon(m, o))
            })
        })
    };
    (outside(a, b) && outside(b, a)).then_some(at)
}

/// The first pair of edges of `a` and `b` that intersect (not excused).
fn walls_cross(
    a: &[Vec<DVec2>],
    b: &[Vec<DVec2>],
    excused: &dyn Fn(&[DVec2; 2], &[DVec2; 2]) -> bool,
) -> Option<([DVec2; 2], [DVec2; 2])> {
    wall_crossings(a, b, excused, 1).into_iter().next()
}

/// Up to `most` pairs of edges of `a` and `b` that intersect (not excused).
fn wall_crossings(
    a: &[Vec<DVec2>],
    b: &[Vec<DVec2>],
    excused: &dyn Fn(&[DVec2; 2], &[DVec2; 2]) -> bool,
    most: usize,
) -> Vec<([DVec2; 2], [DVec2; 2])> {
    let mut out = Vec::new();
    let edges = |c: &[Vec<DVec2>]| -> Vec<[DVec2; 2]> {
        c.iter()
            .flat_map(|w| {
                let n = w.len();
                (0..n).map(move |k| [w[k], w[(k + 1) % n]])
            })
            .collect()
    };
    let (ea, eb) = (edges(a), edges(b));
    if ea.is_empty() || eb.is_empty() {
        return out;
    }
    // Bucket b's edges on a grid sized by a's edge count.
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for e in &eb {
        lo = lo.min(e[0].min(e[1]));
        hi = hi.max(e[0].max(e[1]));
    }
    let n = (eb.len() as f64).sqrt().ceil().max(1.0) as usize;
    let cell = ((hi - lo) / n as f64).max(DVec2::splat(1e-300));
    let idx = |p: DVec2| -> (usize, usize) {
        let q = ((p - lo) / cell).max(DVec2::ZERO);
        ((q.x as usize).min(n - 1), (q.y as usize).min(n - 1))
    };
    let mut grid: HashMap<(usize, usize), Vec<usize>> = HashMap::new();
    for (i, e) in eb.iter().enumerate() {
        let (x0, y0) = idx(e[0].min(e[1]));
        let (x1, y1) = idx(e[0].max(e[1]));
        for x in x0..=x1 {
            for y in y0..=y1 {
                grid.entry((x, y)).or_default().push(i);
            }
        }
    }
    for e in &ea {
        let (l, h) = (e[0].min(e[1]), e[0].max(e[1]));
        if h.x < lo.x || h.y < lo.y || l.x > hi.x || l.y > hi.y {
            continue;
        }
        let (x0, y0) = idx(l);
        let (x1, y1) = idx(h);
        let mut seen = HashSet::new();
        for x in x0..=x1 {
            for y in y0..=y1 {
                for &j in grid.get(&(x, y)).map(|v| v.as_slice()).unwrap_or(&[]) {
                    if seen.insert(j)
                        && segments_intersect(e[0], e[1], eb[j][0], eb[j][1])
                        && !excused(e, &eb[j])
                    {
                        out.push((*e, eb[j]));
                        if out.len() >= most {
                            return out;
                        }
                    }
                }
            }
        }
    }
    out
}

/// Closed segments a–b and c–d share a point.
pub fn segments_intersect(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let o = |p: DVec2, q: DVec2, r: DVec2| (q - p).perp_dot(r - p);
    let on = |p: DVec2, q: DVec2, r: DVec2| {
        r.x >= p.x.min(q.x) && r.x <= p.x.max(q.x) && r.y >= p.y.min(q.y) && r.y <= p.y.max(q.y)
    };
    let (d1, d2, d3, d4) = (o(c, d, a), o(c, d, b), o(a, b, c), o(a, b, d));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on(c, d, a))
        || (d2 == 0.0 && on(c, d, b))
        || (d3 == 0.0 && on(a, b, c))
        || (d4 == 0.0 && on(a, b, d))
}

/// A component's auxiliary quadtree as a quad mesh for ParaView (hanging nodes are points of
/// the mesh but not vertices of the coarse quads, so `validate` reports them: this is a
/// picture, not a CFD mesh). Point fields: `distance` (own walls; +∞ written as NaN),
/// `distance_other` (transferred; NaN outside the other's domain), `blanked` (1 where the
/// node is inside the other's body outright), `criterion` (the overset's claim), `inside`
/// (1 inside the component's outer boundary), `outer_distance`. Cell field `level`.
pub fn aux_debug_mesh(component: &Component, fields: Option<&CutFields>) -> Mesh {
    let tree = &component.grid.tree;
    let mut mesh = Mesh::new(2);
    mesh.points = tree.nodes().iter().map(|p| p.extend(0.0)).collect();
    let m = mesh.marker_index("auxiliary", 2);
    for l in 0..tree.leaf_count() {
        mesh.push_cell(CellKind::Quad, &tree.leaf_corners(l), m);
    }
    let fin = |v: f64| if v.is_finite() { v } else { f64::NAN };
    let mut push = |name: &str, data: Vec<f64>| {
        mesh.point_fields.push(Field {
            name: name.into(),
            components: 1,
            data,
        })
    };
    push(
        "distance",
        component.distance.iter().map(|&d| fin(d)).collect(),
    );
    push(
        "outer_distance",
        component.outer_distance.iter().map(|&d| fin(d)).collect(),
    );
    push(
        "inside",
        component
            .grid
            .inside
            .iter()
            .map(|&b| b as u8 as f64)
            .collect(),
    );
    if let Some(f) = fields {
        push(
            "distance_other",
            f.distance_other
                .iter()
                .map(|t| t.value().map(fin).unwrap_or(f64::NAN))
                .collect(),
        );
        push(
            "blanked",
            f.distance_other
                .iter()
                .map(|t| (*t == Transferred::Blanked) as u8 as f64)
                .collect(),
        );
        push("criterion", f.criterion.clone());
    }
    mesh.cell_fields.push(Field {
        name: "level".into(),
        components: 1,
        data: (0..tree.leaf_count())
            .map(|l| tree.leaf_level(l) as f64)
            .collect(),
    });
    mesh
}

/// Region D as a triangle mesh (points merged where bit-identical) with its boundary edges
/// as line elements, marker `interface` on the zero level of φ, `region_boundary`
/// elsewhere (where D reaches an edge of the quadtree without a crossing).
pub fn region_mesh(cut: &HoleCut) -> Mesh {
    let mut mesh = Mesh::new(2);
    let mut ids: HashMap<(u64, u64), u32> = HashMap::new();
    let mut id = |mesh: &mut Mesh, p: DVec2| -> u32 {
        *ids.entry((p.x.to_bits(), p.y.to_bits()))
            .or_insert_with(|| {
                mesh.points.push(DVec3::new(p.x, p.y, 0.0));
                (mesh.points.len() - 1) as u32
            })
    };
    let m = mesh.marker_index("region_D", 2);
    let mut edge_count: HashMap<(u32, u32), (u32, u32, usize)> = HashMap::new();
    for t in cut.region.triangles() {
        let v = [
            id(&mut mesh, t[0]),
            id(&mut mesh, t[1]),
            id(&mut mesh, t[2]),
        ];
        mesh.push_cell(CellKind::Triangle, &v, m);
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            edge_count
                .entry((a.min(b), a.max(b)))
                .and_modify(|e| e.2 += 1)
                .or_insert((a, b, 1));
        }
    }
    let mut chord = HashSet::new();
    for line in &cut.interface {
        for w in line.windows(2) {
            if let (Some(&a), Some(&b)) = (
                ids.get(&(w[0].x.to_bits(), w[0].y.to_bits())),
                ids.get(&(w[1].x.to_bits(), w[1].y.to_bits())),
            ) {
                chord.insert((a.min(b), a.max(b)));
            }
        }
    }
    let mi = mesh.marker_index("interface", 1);
    let mr = mesh.marker_index("region_boundary", 1);
    let mut bnd: Vec<_> = edge_count.into_iter().filter(|(_, e)| e.2 == 1).collect();
    bnd.sort_unstable_by_key(|(k, _)| *k);
    for (k, (a, b, _)) in bnd {
        let mk = if chord.contains(&k) { mi } else { mr };
        mesh.push_boundary(CellKind::Line, &[a, b], mk);
    }
    mesh
}

//! Connectivity and boundary roles of one component ([`Topo`]): the cell across every cell
//! edge, which edges stay boundary (walls, far field), cell sizes and boxes, and the cells
//! around each vertex with the fans they form ([`Fans`]), computed once per mesh and read by
//! blanking, the clean-up sweeps, the hull and the assembly.

use glam::DVec2;

use super::EdgeRole;
use crate::geometry::plane::bbox;
use crate::geometry::{key, EdgeKey, FastMap};
use crate::mesh::validate::BoundaryLoop;
use crate::mesh::{validate, Mesh};

/// Connectivity and boundary roles of one component.
#[derive(Debug)]
pub(crate) struct Topo {
    pub pts: Vec<DVec2>,
    /// Role of every input boundary edge.
    pub roles: FastMap<EdgeKey, EdgeRole>,
    /// Per cell edge (edge k of cell i, from vertex k to k + 1, at index `off[i] + k`):
    /// the other cell on that edge, `u32::MAX` for none. The clean-up's sweeps read these
    /// instead of hashing every edge again.
    pub nbr: Vec<u32>,
    /// Per cell edge: the edge is on a wall or far field ([`EdgeRole::stays`]).
    pub stays: Vec<bool>,
    /// Start of each cell's entries in `nbr` and `stays` (the mesh's cell offsets).
    pub off: Vec<usize>,
    /// Boundary loops: (points in order, role).
    pub loops: Vec<(Vec<u32>, EdgeRole)>,
    /// Mean edge length per cell.
    pub h: Vec<f64>,
    /// Cell has an edge on a wall or far field of its own mesh.
    pub protected: Vec<bool>,
    /// Bounding box (lo, hi) per cell.
    pub bbox: Vec<(DVec2, DVec2)>,
    /// The cells around each vertex in cell order, as compressed rows: vertex v's are
    /// `star_cells[star_start[v]..star_start[v + 1]]` (a cell once per time it lists v).
    pub star_start: Vec<u32>,
    pub star_cells: Vec<u32>,
    /// Per vertex: all its cells form at most one fan (edge-connected around it), so the
    /// pinch pass has nothing to do there while they are all kept.
    pub one_fan: Vec<bool>,
    /// Per vertex: on a shared wall this mesh wins ([`Topo::share_walls`]); empty when none.
    pub on_shared: Vec<bool>,
}

impl Topo {
    pub fn new(mesh: &Mesh, background: bool) -> Self {
        Topo::with_loops(mesh, background, &validate(mesh).loops)
    }

    /// [`Topo::new`] with the boundary loops of `mesh` already known (from its
    /// [`validate`] report), so the mesh is not validated again.
    pub fn with_loops(mesh: &Mesh, background: bool, boundary_loops: &[BoundaryLoop]) -> Self {
        let pts = mesh.points_2d();
        let off = mesh.cells.offsets().to_vec();
        let total = off.last().copied().unwrap_or(0);
        // Edge → the first and last cell using it (`cells`, `u32::MAX` for none), the cell
        // edges (index `off[i] + k`) of those two uses, and the number of uses.
        let mut edge_cells: FastMap<EdgeKey, EdgeUse> = FastMap::default();
        edge_cells.reserve(total / 2 + 16);
        let mut h = Vec::with_capacity(mesh.cells.len());
        for (i, (_, nodes)) in mesh.cells.iter().enumerate() {
            let n = nodes.len();
            let mut len = 0.0;
            for k in 0..n {
                let (a, b) = (nodes[k], nodes[(k + 1) % n]);
                len += (pts[a as usize] - pts[b as usize]).length();
                let e = edge_cells.entry(key(a, b)).or_insert(EdgeUse {
                    cells: [u32::MAX; 2],
                    slots: [u32::MAX; 2],
                    uses: 0,
                });
                let u = usize::from(e.cells[0] != u32::MAX);
                e.cells[u] = i as u32;
                e.slots[u] = (off[i] + k) as u32;
                e.uses += 1;
            }
            h.push(len / n.max(1) as f64);
        }
        let mut roles = FastMap::default();
        let mut loops = Vec::new();
        for l in boundary_loops {
            let role = match (l.outer, background) {
                (false, _) => EdgeRole::Wall,
                (true, true) => EdgeRole::FarField,
                (true, false) => EdgeRole::Fringe,
            };
            let p: Vec<u32> = l.points.iter().map(|&p| p as u32).collect();
            for k in 0..p.len() {
                roles.insert(key(p[k], p[(k + 1) % p.len()]), role);
            }
            loops.push((p, role));
        }
        // Boundary edges the loops missed (an invalid input) stay boundary: the safe side.
        for (e, c) in &edge_cells {
            if c.cells[1] == u32::MAX {
                roles.entry(*e).or_insert(EdgeRole::Wall);
            }
        }
        // Per cell edge: the cell across it and whether it stays boundary. With at most two
        // uses per edge, both come from the edge's own entry (each cell edge is set once, so
        // the maps' order does not matter); an edge of three or more cells takes the general
        // rule ([`other_cell`] of the first and last user) for every cell edge.
        let mut nbr = vec![u32::MAX; total];
        let mut stays = vec![false; total];
        let manifold = edge_cells.values().all(|u| u.uses <= 2);
        if manifold {
            for u in edge_cells.values() {
                let [c0, c1] = u.cells;
                if u.uses == 2 && c0 != c1 {
                    nbr[u.slots[0] as usize] = c1;
                    nbr[u.slots[1] as usize] = c0;
                }
            }
            for (e, r) in &roles {
                if let Some(u) = edge_cells.get(e).filter(|_| r.stays()) {
                    for s in u.slots.into_iter().filter(|&s| s != u32::MAX) {
                        stays[s as usize] = true;
                    }
                }
            }
        } else {
            for (i, (_, nodes)) in mesh.cells.iter().enumerate() {
                let n = nodes.len();
                for k in 0..n {
                    let e = key(nodes[k], nodes[(k + 1) % n]);
                    stays[off[i] + k] = roles.get(&e).is_some_and(|r| r.stays());
                    nbr[off[i] + k] = edge_cells
                        .get(&e)
                        .map_or(u32::MAX, |c| other_cell(&c.cells, i));
                }
            }
        }
        let protected: Vec<bool> = (0..mesh.cells.len())
            .map(|i| stays[off[i]..off[i + 1]].iter().any(|&s| s))
            .collect();
        let nv = pts.len();
        let mut star_start = vec![0u32; nv + 1];
        for &v in mesh.cells.flat_nodes() {
            star_start[v as usize + 1] += 1;
        }
        for v in 0..nv {
            star_start[v + 1] += star_start[v];
        }
        let mut fill = star_start.clone();
        let mut star_cells = vec![0u32; star_start[nv] as usize];
        for (i, (_, nodes)) in mesh.cells.iter().enumerate() {
            for &v in nodes {
                star_cells[fill[v as usize] as usize] = i as u32;
                fill[v as usize] += 1;
            }
        }
        let mut corners = Vec::new();
        let bbox = (0..mesh.cells.len())
            .map(|i| {
                corners.clear();
                corners.extend(mesh.cells.nodes(i).iter().map(|&n| pts[n as usize]));
                bbox(&corners)
            })
            .collect();
        let mut t = Topo {
            pts,
            roles,
            nbr,
            stays,
            off,
            loops,
            h,
            protected,
            bbox,
            star_start,
            star_cells,
            one_fan: Vec::new(),
            on_shared: Vec::new(),
        };
        let mut fans = Fans::default();
        let mut cells = Vec::new();
        t.one_fan = (0..nv as u32)
            .map(|v| {
                cells.clear();
                cells.extend(t.star(v).iter().map(|&i| i as usize));
                cells.len() < 2
                    || fans.walk_covers(mesh, &t, v, &cells)
                    || fans.count(mesh, &t, v, &cells) < 2
            })
            .collect();
        t
    }

    /// Marks `edges` (boundary edges of `mesh`) as a shared wall. The winner's edges become
    /// wall (they stay boundary, their cells are protected, and its cells on them are not
    /// tested against the other mesh's bodies, which their wall crosses between the two
    /// discretizations); the loser's cells standing only on shared edges lose their
    /// protection, so the clean-up removes them against the winner's cells.
    pub fn share_walls(&mut self, mesh: &Mesh, edges: &[[u32; 2]], wins: bool) {
        let set: crate::geometry::FastSet<EdgeKey> =
            edges.iter().map(|e| key(e[0], e[1])).collect();
        if wins {
            self.on_shared = vec![false; self.pts.len()];
            for e in edges {
                self.roles.insert(key(e[0], e[1]), EdgeRole::Wall);
                self.on_shared[e[0] as usize] = true;
                self.on_shared[e[1] as usize] = true;
            }
        }
        for (i, (_, nodes)) in mesh.cells.iter().enumerate() {
            let n = nodes.len();
            let base = self.off[i];
            let mut own = false;
            for k in 0..n {
                let shared = set.contains(&key(nodes[k], nodes[(k + 1) % n]));
                if shared && wins {
                    self.stays[base + k] = true;
                }
                own |= self.stays[base + k] && (wins || !shared);
            }
            self.protected[i] = own;
        }
    }

    /// The vertex is on a shared wall this mesh wins.
    #[inline]
    pub fn is_on_shared(&self, v: u32) -> bool {
        self.on_shared.get(v as usize).copied().unwrap_or(false)
    }

    /// The cells around vertex v (see [`Topo::star_cells`]).
    #[inline]
    pub fn star(&self, v: u32) -> &[u32] {
        let v = v as usize;
        &self.star_cells[self.star_start[v] as usize..self.star_start[v + 1] as usize]
    }

    /// The other cell across edge k of `cell` (see [`Topo::nbr`]).
    #[inline]
    pub fn across_edge(&self, cell: usize, k: usize) -> Option<usize> {
        let o = self.nbr[self.off[cell] + k];
        (o != u32::MAX).then_some(o as usize)
    }
}

/// How the cells use one edge (see [`Topo::with_loops`]).
#[derive(Clone, Copy)]
struct EdgeUse {
    cells: [u32; 2],
    slots: [u32; 2],
    uses: u32,
}

/// The cell of an edge's pair that is not `cell`, or `u32::MAX`.
fn other_cell(c: &[u32; 2], cell: usize) -> u32 {
    let o = if c[0] as usize == cell { c[1] } else { c[0] };
    if o as usize == cell {
        u32::MAX
    } else {
        o
    }
}

/// Scratch space for grouping the cells at a vertex into fans.
#[derive(Default)]
pub(super) struct Fans {
    parent: Vec<usize>,
    /// Per cell of the last [`Fans::count`]: its fan's root.
    pub(super) roots: Vec<usize>,
    /// The distinct roots, ascending.
    pub(super) fans: Vec<usize>,
    /// Per mesh cell: `epoch` when it is in the current `cells`, and then `pos` is its first
    /// index there (what `cells.iter().position` would return, without the search).
    stamp: Vec<u32>,
    pos: Vec<u32>,
    /// Per mesh cell: `epoch` when [`Fans::walk_covers`] reached it.
    seen: Vec<u32>,
    epoch: u32,
}

impl Fans {
    /// Starts a new `cells` set: marks its cells (`stamp`, `pos`).
    fn mark(&mut self, ncells: usize, cells: &[usize]) -> u32 {
        if self.stamp.len() < ncells || self.epoch == u32::MAX {
            self.stamp.clear();
            self.stamp.resize(ncells, 0);
            self.seen.clear();
            self.seen.resize(ncells, 0);
            self.pos.resize(ncells, 0);
            self.epoch = 0;
        }
        self.epoch += 1;
        for (a, &ca) in cells.iter().enumerate().rev() {
            self.stamp[ca] = self.epoch;
            self.pos[ca] = a as u32;
        }
        self.epoch
    }

    /// A quick sufficient test for one fan: walking from the first cell across its edges at
    /// v, forward then backward, reaches every cell of `cells` (distinct cells, all at v).
    /// Each step is a link [`Fans::count`] would also join, so `true` means one fan; on
    /// `false` the caller counts.
    pub(super) fn walk_covers(&mut self, m: &Mesh, t: &Topo, v: u32, cells: &[usize]) -> bool {
        let epoch = self.mark(m.cells.len(), cells);
        let start = cells[0];
        self.seen[start] = epoch;
        let mut reached = 1;
        for forward in [true, false] {
            let mut cur = start;
            loop {
                let nodes = m.cells.nodes(cur);
                let n = nodes.len();
                let Some(k) = nodes.iter().position(|&x| x == v) else {
                    break;
                };
                let e = if forward { k } else { (k + n - 1) % n };
                let Some(o) = t.across_edge(cur, e) else {
                    break;
                };
                if self.stamp[o] != epoch || self.seen[o] == epoch {
                    break;
                }
                self.seen[o] = epoch;
                reached += 1;
                cur = o;
            }
        }
        reached == cells.len()
    }

    /// Union-find over `cells` (all at vertex v) through their edges containing v; returns
    /// the number of fans, and when there are several, fills `roots` and `fans`.
    pub(super) fn count(&mut self, m: &Mesh, t: &Topo, v: u32, cells: &[usize]) -> usize {
        fn find(p: &mut [usize], x: usize) -> usize {
            let mut r = x;
            while p[r] != r {
                r = p[r];
            }
            let mut y = x;
            while p[y] != r {
                let n = p[y];
                p[y] = r;
                y = n;
            }
            r
        }
        let epoch = self.mark(m.cells.len(), cells);
        let parent = &mut self.parent;
        parent.clear();
        parent.extend(0..cells.len());
        for (a, &ca) in cells.iter().enumerate() {
            let nodes = m.cells.nodes(ca);
            let n = nodes.len();
            let k = nodes.iter().position(|&x| x == v).unwrap_or(0);
            for e in [k, (k + n - 1) % n] {
                if let Some(o) = t.across_edge(ca, e) {
                    if self.stamp[o] == epoch {
                        let b = self.pos[o] as usize;
                        let (ra, rb) = (find(parent, a), find(parent, b));
                        parent[ra] = rb;
                    }
                }
            }
        }
        // The roots are the cells that are their own parent.
        let count = (0..cells.len()).filter(|&a| parent[a] == a).count();
        if count >= 2 {
            self.roots.clear();
            for a in 0..cells.len() {
                let r = find(parent, a);
                self.roots.push(r);
            }
            self.fans.clear();
            self.fans.extend_from_slice(&self.roots);
            self.fans.sort_unstable();
            self.fans.dedup();
        }
        count
    }
}

//! 3D blanking by the hole-cutting region D and the clean-up that leaves two kept cell sets a
//! gap filler (TetGen) can mesh between (thesis §2.2, issue 10).
//!
//! **Regions.** For the overset, R_o = its kept cells ∪ its bodies (the volumes inside its
//! walls). For the background, K_b = its kept cells ∪ its bodies ∪ everything beyond its far
//! field. The gap to fill is what lies outside both. The *hull* of a mesh is the set of faces
//! with its region on exactly one side: faces between a kept and a removed cell, the
//! overset's fringe faces of kept cells, and the wall (or far-field) faces of removed cells.
//! When every wall cell and far-field cell is kept, that is "the kept cells' faces not shared
//! by another kept cell, minus walls and the background's far field". Hull faces are
//! oriented towards the gap ([`hull_faces3`]).
//!
//! **Rules**, each removal recorded with its [`Reason`]:
//! 1. **D rule** (once): a background cell with any vertex in D, an overset cell with any
//!    vertex outside D, are removed (counted in [`ComponentCut::blanked`]).
//! 2. **Overlap and narrow gap** ([`Reason::Overlap`], [`Reason::NarrowGap`]): a kept
//!    background cell b conflicts with an overset hull face f when b's closed solid
//!    (its faces triangulated, quads on the 0–2 diagonal) comes closer to f than
//!    `gap_factor · max(h_b, h_f)` (h: mean edge length of the cell or face), or contains a
//!    vertex of f. Distances are exact-predicate segment–triangle tests and closest-point
//!    distances, candidates from a uniform grid of the hull faces' inflated boxes. The
//!    background gives way; a background cell on a background wall does not, and the
//!    overset cells owning its conflicting faces are removed instead (both on walls: error).
//!    *Guarantee*: every kept background cell is at least `gap_factor · max(h_b, h_f)` from
//!    every overset hull face f (up to f64 rounding of the distance), hence disjoint from R_o
//!    once rule 4 has run (below).
//! 3. **Manifold hulls** ([`Reason::Pinch`]): at every hull edge, the region's elements
//!    around it (cells, and the body / exterior as fixed elements) must form one wedge; at
//!    every hull vertex, the region's elements around it must form one face-connected group
//!    and so must the elements outside it. Otherwise the cells of all in-groups but one are
//!    removed (kept: the group holding a wall cell or fixed element, then the one with more
//!    cells, then the finer one), or, when the outside is split at a vertex, the region's
//!    cells at that vertex are removed. Cells with a wall face are never removed here.
//!    *Guarantee* (when the loop ends without error): every hull edge lies in exactly two
//!    hull faces and every hull vertex's faces form one disk, i.e. each hull is a closed
//!    2-manifold.
//! 4. **Isolated bits** ([`Reason::Isolated`]): kept cells not face-connected to the main
//!    part of their mesh are removed; the main part is every component touching a wall or
//!    (background) the far field, or the largest component when none does. *Guarantee*: a
//!    kept background cell is joined to the far field by a chain of face-sharing kept cells,
//!    none meeting the overset hull (rule 2), so it lies outside R_o: no kept background
//!    vertex is inside the overset's hull, and the two kept sets do not overlap.
//!
//! 5. **Notches** ([`Reason::Notch`], once rules 2–4 are satisfied): two hull faces of one
//!    mesh meeting at a hull edge with less than [`Cleanup3Options::notch_angle_deg`] of gap
//!    between them would force a sliver of that angle into the fill (TetGen keeps hull faces):
//!    the coarser of their kept owners that is neither a wall cell nor a prism is removed.
//!
//! Rules 2–5 are swept until nothing changes (rule 2 again only after the overset changed);
//! at `max_passes`, or when protected cells block a fix, an error names what still fails.
//! Removals only widen gaps, so no sweep undoes another's guarantee.
//!
//! Cost: face matching by sorting, per-vertex groups over vertex stars, hull-face grid:
//! linear in cells up to the sorts.

use glam::DVec3;
use rayon::prelude::*;

use crate::geometry::space::closest_on_triangle;
use crate::geometry::{FastMap, FastSet};
use crate::holecut::{Blanked, ComponentCut, Reason, Removal};
use crate::mesh::facesort::sort_by_lead;
use crate::mesh::shells::{add_face_volume, outer_shell};
use crate::mesh::Mesh;

/// Clean-up parameters of [`blank3`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cleanup3Options {
    /// A kept background cell and an overset hull face closer than
    /// `gap_factor · max(h_cell, h_face)` conflict (h: mean edge length). Default 0.75, as in
    /// 2D: the gap is then at least three quarters of the coarser neighbouring size, enough
    /// for the fill to grade across it. Values ≤ 0 are taken as a tiny positive factor, so
    /// touching is still a conflict.
    pub gap_factor: f64,
    /// Most clean-up passes (default 100); more is an error naming what still fails.
    pub max_passes: usize,
    /// Two hull faces of one mesh meeting at a hull edge with less gap than this between
    /// them (degrees; default 20) are a notch the fill could only mesh with slivers: a
    /// removable cell owning one of them is removed ([`Reason::Notch`]). 0 turns it off.
    pub notch_angle_deg: f64,
}

impl Default for Cleanup3Options {
    fn default() -> Self {
        Cleanup3Options {
            gap_factor: 0.75,
            max_passes: 100,
            notch_angle_deg: 20.0,
        }
    }
}

/// Marks a face-slot neighbour as a fixed element (a boundary shell), not a cell.
const VIRT: u32 = 1 << 31;
const NONE: u32 = u32::MAX;

/// Face connectivity of one 3D mesh and its boundary shells, built once per step and used by
/// both the blanking here and the fill ([`crate::gapfill::fill3::merge_pair3_with`]).
pub struct Topo3<'a> {
    mesh: &'a Mesh,
    /// First face slot of each cell (`len + 1` entries).
    face_off: Vec<u32>,
    /// Per face slot: the cell across it, or `VIRT | shell` on the mesh boundary.
    across: Vec<u32>,
    /// Per shell: is its far side inside the mesh's region (bodies: yes; exterior: only for
    /// the background)?
    shell_in: Vec<bool>,
    /// Per shell: the outermost one (far field or fringe).
    shell_outer: Vec<bool>,
    /// Per shell: a shared wall this mesh wins ([`Topo3::share_walls`]): outside the
    /// region for the blanking, like a fringe, but a boundary that stays in the merge.
    shell_shared: Vec<bool>,
    /// Mean edge length per cell.
    h: Vec<f64>,
    /// Cell with a wall face.
    wall_cell: Vec<bool>,
    /// Cell with a face on the outer shell.
    outer_cell: Vec<bool>,
    star_start: Vec<u32>,
    star_cells: Vec<u32>,
    /// The background (its exterior belongs to its region).
    background: bool,
}

fn check_mesh(m: &Mesh, what: &str) -> Result<(), String> {
    if m.cells.len() >= (VIRT as usize) {
        return Err(format!("{what}: {} cells, too many", m.cells.len()));
    }
    let np = m.points.len();
    for (i, (kind, nodes)) in m.cells.iter().enumerate() {
        if kind.dim() != 3 || kind.vertex_count() != Some(nodes.len()) {
            return Err(format!(
                "{what}: cell {i} is a {} with {} vertices, not a 3D cell",
                kind.name(),
                nodes.len()
            ));
        }
        if let Some(&n) = nodes.iter().find(|&&n| n as usize >= np) {
            return Err(format!(
                "{what}: cell {i} uses vertex {n}, beyond the {np} points"
            ));
        }
    }
    if let Some(p) = m.points.iter().position(|p| !p.is_finite()) {
        return Err(format!("{what}: point {p} = {} is not finite", m.points[p]));
    }
    Ok(())
}

/// The cell across each face slot of `mesh` (`NONE` on the boundary), by sorting the faces'
/// vertex keys; a face in more than two cells is an error naming `what`.
fn match_faces(
    mesh: &Mesh,
    face_off: &[u32],
    slot_cell: &[u32],
    what: &str,
) -> Result<Vec<u32>, String> {
    // Face matching by sorting (key: sorted vertices, padded), slot as tie-break.
    let keys: Vec<([u32; 4], u32)> = (0..slot_cell.len() as u32)
        .into_par_iter()
        .map(|s| {
            let c = slot_cell[s as usize] as usize;
            let f = face_of(mesh, c, (s - face_off[c]) as usize);
            let mut k = [NONE; 4];
            k[..f.len()].copy_from_slice(f.as_slice());
            k[..f.len()].sort_unstable();
            (k, s)
        })
        .collect();
    let keys = sort_by_lead(&[keys], mesh.points.len(), |k| k.0[0]);
    let mut across = vec![NONE; slot_cell.len()];
    let mut i = 0;
    while i < keys.len() {
        let mut j = i + 1;
        while j < keys.len() && keys[j].0 == keys[i].0 {
            j += 1;
        }
        match j - i {
            1 => {}
            2 => {
                let (a, b) = (keys[i].1, keys[i + 1].1);
                across[a as usize] = slot_cell[b as usize];
                across[b as usize] = slot_cell[a as usize];
            }
            _ => {
                let cells: Vec<u32> = keys[i..j].iter().map(|k| slot_cell[k.1 as usize]).collect();
                return Err(format!(
                    "{what}: face {:?} is shared by {} cells {cells:?} (non-manifold)",
                    &keys[i].0,
                    j - i
                ));
            }
        }
        i = j;
    }
    Ok(across)
}

/// Union-find root with path halving.
fn find(p: &mut [u32], mut x: u32) -> u32 {
    while p[x as usize] != x {
        p[x as usize] = p[p[x as usize] as usize];
        x = p[x as usize];
    }
    x
}

fn union(p: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(p, a), find(p, b));
    if ra != rb {
        // The lower root wins: the result does not depend on the order of unions.
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        p[hi as usize] = lo;
    }
}

impl std::fmt::Debug for Topo3<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Topo3")
            .field("cells", &self.mesh.cells.len())
            .field("face_slots", &self.across.len())
            .field("shells", &self.shell_in.len())
            .field("background", &self.background)
            .finish()
    }
}

impl<'a> Topo3<'a> {
    /// The topology of `mesh` (3D cells only, no face in more than two cells), `what` naming
    /// it in errors. `background`: the exterior beyond its outer shell belongs to its region
    /// (the far field stays a boundary), as opposed to an overset's fringe.
    pub fn new(mesh: &'a Mesh, background: bool, what: &str) -> Result<Self, String> {
        Self::with_faces(mesh, None, background, what)
    }

    /// [`Topo3::new`] reusing a face matching of the same connectivity (`across`: per face
    /// slot the cell across it, `u32::MAX` on the boundary: what the prepare's validation
    /// matched, `mesh::validate::MatchedFaces`); one of another length is not used.
    pub fn with_faces(
        mesh: &'a Mesh,
        across: Option<&[u32]>,
        background: bool,
        what: &str,
    ) -> Result<Self, String> {
        check_mesh(mesh, what)?;
        let n = mesh.cells.len();
        let mut face_off = Vec::with_capacity(n + 1);
        face_off.push(0u32);
        for (kind, _) in mesh.cells.iter() {
            let last = *face_off.last().unwrap_or(&0);
            face_off.push(last + kind.faces().len() as u32);
        }
        let nslots = *face_off.last().unwrap_or(&0) as usize;
        let mut slot_cell = vec![0u32; nslots];
        for i in 0..n {
            for s in face_off[i]..face_off[i + 1] {
                slot_cell[s as usize] = i as u32;
            }
        }
        let mut across = match across {
            Some(a) if a.len() == nslots => a.to_vec(),
            _ => match_faces(mesh, &face_off, &slot_cell, what)?,
        };
        // Shells: boundary faces joined through shared edges.
        let bslots: Vec<u32> = (0..nslots as u32)
            .filter(|&s| across[s as usize] == NONE)
            .collect();
        let mut edges: Vec<((u32, u32), u32)> = Vec::with_capacity(bslots.len() * 4);
        for (bi, &s) in bslots.iter().enumerate() {
            let c = slot_cell[s as usize] as usize;
            let f = face_of(mesh, c, (s - face_off[c]) as usize);
            for k in 0..f.len() {
                let (a, b) = (f[k], f[(k + 1) % f.len()]);
                edges.push(((a.min(b), a.max(b)), bi as u32));
            }
        }
        edges.sort_unstable();
        let mut parent: Vec<u32> = (0..bslots.len() as u32).collect();
        for w in edges.windows(2) {
            if w[0].0 == w[1].0 {
                union(&mut parent, w[0].1, w[1].1);
            }
        }
        let mut shell_of_root: FastMap<u32, u32> = FastMap::default();
        let mut shell_of = vec![0u32; bslots.len()];
        for bi in 0..bslots.len() {
            let r = find(&mut parent, bi as u32);
            let next = shell_of_root.len() as u32;
            shell_of[bi] = *shell_of_root.entry(r).or_insert(next);
        }
        let nshells = shell_of_root.len();
        // Outer shell: the one rule of `mesh::shells` (largest enclosed volume), so a step
        // tells the outer shell from the walls as the prepare does.
        let mut volume = vec![0.0f64; nshells];
        if let Some(&v0) = mesh.cells.flat_nodes().first() {
            let o = mesh.points[v0 as usize];
            for (bi, &s) in bslots.iter().enumerate() {
                let c = slot_cell[s as usize] as usize;
                let f = face_of(mesh, c, (s - face_off[c]) as usize);
                add_face_volume(
                    &mut volume[shell_of[bi] as usize],
                    &mesh.points,
                    o,
                    f.as_slice(),
                );
            }
        }
        let outer = outer_shell(&volume).map(|o| o as u32);
        let mut shell_outer = vec![false; nshells];
        if let Some(o) = outer {
            shell_outer[o as usize] = true;
        }
        let shell_in: Vec<bool> = shell_outer.iter().map(|&o| !o || background).collect();
        let mut wall_cell = vec![false; n];
        let mut outer_cell = vec![false; n];
        for (bi, &s) in bslots.iter().enumerate() {
            let sh = shell_of[bi];
            across[s as usize] = VIRT | sh;
            let c = slot_cell[s as usize] as usize;
            if shell_outer[sh as usize] {
                outer_cell[c] = true;
            } else {
                wall_cell[c] = true;
            }
        }
        let h: Vec<f64> = (0..n)
            .into_par_iter()
            .map(|i| {
                let kind = mesh.cells.kind(i);
                let (mut len, mut cnt) = (0.0, 0usize);
                for k in 0..kind.faces().len() {
                    let f = face_of(mesh, i, k);
                    len += face_perimeter(mesh, f.as_slice());
                    cnt += f.len();
                }
                len / cnt.max(1) as f64
            })
            .collect();
        let nv = mesh.points.len();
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
        Ok(Topo3 {
            mesh,
            face_off,
            across,
            shell_shared: vec![false; shell_in.len()],
            shell_in,
            shell_outer,
            h,
            wall_cell,
            outer_cell,
            star_start,
            star_cells,
            background,
        })
    }

    /// The mesh it describes.
    pub fn mesh(&self) -> &'a Mesh {
        self.mesh
    }

    /// The face slot of local face `lf` (in [`crate::mesh::CellKind::faces`] order) of `cell`.
    pub fn face_slot(&self, cell: usize, lf: usize) -> usize {
        self.face_off[cell] as usize + lf
    }

    /// The cell across face slot `slot`, `None` on the mesh boundary.
    pub fn across_cell(&self, slot: usize) -> Option<u32> {
        let o = self.across[slot];
        (o & VIRT == 0).then_some(o)
    }

    /// Face slot `slot` is on the mesh boundary and stays one in a merge (a wall, or the
    /// background's far field), as opposed to an overset's fringe.
    pub fn boundary_stays(&self, slot: usize) -> bool {
        let o = self.across[slot];
        o & VIRT != 0 && {
            let sh = (o & !VIRT) as usize;
            self.shell_in[sh] || self.shell_shared[sh]
        }
    }

    /// Cell `c` has a wall face (the clean-up never removes it).
    pub fn is_wall_cell(&self, c: usize) -> bool {
        self.wall_cell[c]
    }

    /// Every boundary face: its slot, cell, vertices (as the cell runs them, normal out of
    /// the cell) and whether it lies on a wall (an inner shell) rather than the outer shell.
    pub fn boundary_faces(&self) -> Vec<BoundaryFace3> {
        let mut out = Vec::new();
        for c in 0..self.mesh.cells.len() {
            for s in self.slots(c) {
                let o = self.across[s];
                if o & VIRT != 0 {
                    let f = face_of(self.mesh, c, s - self.face_off[c] as usize);
                    out.push(BoundaryFace3 {
                        slot: s,
                        cell: c,
                        nodes: f.as_slice().to_vec(),
                        wall: !self.shell_outer[(o & !VIRT) as usize],
                    });
                }
            }
        }
        out
    }

    /// The cell of face slot `slot`.
    pub fn cell_of_slot(&self, slot: usize) -> usize {
        self.slot_cell(slot)
    }

    /// Shared walls (thesis §2.2.1): the winner's faces `slots` lying on the other mesh's
    /// wall become wall for the merge ([`Topo3::boundary_stays`], their cells protected like
    /// wall cells) while the blanking sees them as the region's boundary, as a fringe: a kept
    /// cell's shared face is a hull face there, a removed one's is not (the zipper replaces
    /// it), so the hull stays closed where the shared wall meets the fringe. The loser's
    /// cells in `unprotect` lose their wall-cell protection, so the clean-up may remove them
    /// where the winner's region reaches its wall.
    pub fn share_walls(&mut self, slots: &[usize], unprotect: &[usize]) {
        if !slots.is_empty() {
            let sh = self.shell_in.len() as u32;
            self.shell_in.push(false);
            self.shell_outer.push(false);
            self.shell_shared.push(true);
            for &s in slots {
                self.across[s] = VIRT | sh;
                let c = self.slot_cell(s);
                self.wall_cell[c] = true;
            }
        }
        for &c in unprotect {
            self.wall_cell[c] = false;
        }
    }

    fn star(&self, v: u32) -> &[u32] {
        &self.star_cells
            [self.star_start[v as usize] as usize..self.star_start[v as usize + 1] as usize]
    }

    fn slots(&self, c: usize) -> std::ops::Range<usize> {
        self.face_off[c] as usize..self.face_off[c + 1] as usize
    }

    /// Hull face slots: region on exactly one side; interior faces from the kept side.
    /// In ascending order; a pass over every face slot, which the clean-up repeats after
    /// each of its sweeps, so it runs in fixed blocks of cells over the thread pool.
    fn hull_slots(&self, keep: &[bool]) -> Vec<u32> {
        const CELLS_PER_BLOCK: usize = 16_384;
        let n = self.mesh.cells.len();
        let blocks = crate::par::in_blocks(n, CELLS_PER_BLOCK, |cells| {
            let mut out = Vec::new();
            for c in cells {
                for s in self.slots(c) {
                    let o = self.across[s];
                    let hull = if o & VIRT != 0 {
                        keep[c] != self.shell_in[(o & !VIRT) as usize]
                    } else {
                        keep[c] && !keep[o as usize]
                    };
                    if hull {
                        out.push(s as u32);
                    }
                }
            }
            out
        });
        blocks.concat()
    }

    fn slot_cell(&self, s: usize) -> usize {
        self.face_off.partition_point(|&o| o as usize <= s) - 1
    }

    /// Hull face `s`'s vertices, oriented away from the region.
    fn hull_face(&self, keep: &[bool], s: usize) -> Face {
        let c = self.slot_cell(s);
        let mut f = face_of(self.mesh, c, s - self.face_off[c] as usize);
        if !keep[c] {
            f.reverse();
        }
        f
    }
}

/// A boundary face of a mesh ([`Topo3::boundary_faces`]).
#[derive(Debug, Clone, PartialEq)]
pub struct BoundaryFace3 {
    pub slot: usize,
    pub cell: usize,
    pub nodes: Vec<u32>,
    pub wall: bool,
}

/// A face's vertices (3 or 4).
#[derive(Clone, Copy, Debug)]
struct Face {
    v: [u32; 4],
    n: u8,
}

impl Face {
    fn as_slice(&self) -> &[u32] {
        &self.v[..self.n as usize]
    }
    fn len(&self) -> usize {
        self.n as usize
    }
    fn reverse(&mut self) {
        self.v[..self.n as usize].reverse();
    }
    fn contains(&self, x: u32) -> bool {
        self.as_slice().contains(&x)
    }
}

impl std::ops::Index<usize> for Face {
    type Output = u32;
    fn index(&self, i: usize) -> &u32 {
        &self.v[i]
    }
}

fn face_of(m: &Mesh, c: usize, k: usize) -> Face {
    let nodes = m.cells.nodes(c);
    let loc = m.cells.kind(c).faces()[k];
    let mut v = [NONE; 4];
    for (d, &l) in v.iter_mut().zip(loc) {
        *d = nodes[l];
    }
    Face {
        v,
        n: loc.len() as u8,
    }
}

fn face_perimeter(m: &Mesh, f: &[u32]) -> f64 {
    (0..f.len())
        .map(|k| (m.points[f[k] as usize] - m.points[f[(k + 1) % f.len()] as usize]).length())
        .sum()
}

/// A face as triangles (quads on the 0–2 diagonal).
fn face_triangles(m: &Mesh, f: &[u32], out: &mut Vec<[DVec3; 3]>) {
    let p = |i: usize| m.points[f[i] as usize];
    out.push([p(0), p(1), p(2)]);
    if f.len() == 4 {
        out.push([p(0), p(2), p(3)]);
    }
}

/// The hull faces of `keep` on `mesh` (see the module doc), oriented towards the gap, each
/// a list of 3 or 4 vertices. `background` says whether the exterior beyond the outer shell
/// belongs to the region (the background's far field) or not (the overset's fringe).
pub fn hull_faces3(mesh: &Mesh, keep: &[bool], background: bool) -> Result<Vec<Vec<u32>>, String> {
    let t = Topo3::new(mesh, background, "hull")?;
    if keep.len() != mesh.cells.len() {
        return Err(format!(
            "hull: {} keep flags for {} cells",
            keep.len(),
            mesh.cells.len()
        ));
    }
    Ok(t.hull_slots(keep)
        .iter()
        .map(|&s| t.hull_face(keep, s as usize).as_slice().to_vec())
        .collect())
}

fn remove(c: &mut ComponentCut, cell: usize, reason: Reason) -> bool {
    if c.keep[cell] {
        c.keep[cell] = false;
        c.removed.push(Removal { cell, reason });
        true
    } else {
        false
    }
}

/// Blanking by D and the clean-up of the module doc. Both meshes 3D (tets, pyramids, prisms,
/// hexahedra), positively oriented, in the same coordinates; `in_d(p)`: p is in D (the
/// overset wins there). Component 0 of the result is the background, 1 the overset.
pub fn blank3(
    background: &Mesh,
    overset: &Mesh,
    in_d: &(dyn Fn(DVec3) -> bool + Sync),
    opts: &Cleanup3Options,
) -> Result<Blanked, String> {
    let tb = Topo3::new(background, true, "background")?;
    let to = Topo3::new(overset, false, "overset")?;
    blank3_with(&tb, &to, in_d, opts).map(|(b, _)| b)
}

/// [`blank3`] on topologies already built (the 3D driver builds them once for the blanking
/// and the fill), with what the narrow-gap sweep tested (for [`blank3_remove`]).
pub fn blank3_with(
    tb: &Topo3,
    to: &Topo3,
    in_d: &(dyn Fn(DVec3) -> bool + Sync),
    opts: &Cleanup3Options,
) -> Result<(Blanked, CleanupMemo), String> {
    let (background, overset) = (tb.mesh, to.mesh);
    let gap = if opts.gap_factor > 0.0 {
        opts.gap_factor
    } else {
        1e-9
    };
    // D once per vertex.
    let db: Vec<bool> = background.points.par_iter().map(|&p| in_d(p)).collect();
    let dov: Vec<bool> = overset.points.par_iter().map(|&p| in_d(p)).collect();
    let keep_b: Vec<bool> = (0..background.cells.len())
        .map(|i| !background.cells.nodes(i).iter().any(|&v| db[v as usize]))
        .collect();
    let keep_o: Vec<bool> = (0..overset.cells.len())
        .map(|i| overset.cells.nodes(i).iter().all(|&v| dov[v as usize]))
        .collect();
    let cut = |keep: Vec<bool>| ComponentCut {
        cells_in: keep.len(),
        blanked: keep.iter().filter(|&&k| !k).count(),
        removed: Vec::new(),
        keep,
    };
    let mut blanked = Blanked {
        background: cut(keep_b),
        overset: cut(keep_o),
        passes: 0,
    };
    let mut memo = CleanupMemo::default();
    sweep(tb, to, &mut blanked, gap, opts, &mut memo)?;
    Ok((blanked, memo))
}

/// Removes `cells` (0 background / 1 overset, cell) from a [`blank3_with`] result for the
/// fill's quality ([`Reason::FillQuality`]: the hull there forces a sliver or a concave
/// pyramid) and runs the clean-up again so the hulls stay separated and manifold. Returns
/// how many of `cells` were still kept.
pub fn blank3_remove(
    tb: &Topo3,
    to: &Topo3,
    blanked: &mut Blanked,
    memo: &mut CleanupMemo,
    cells: &[(usize, u32)],
    opts: &Cleanup3Options,
) -> Result<usize, String> {
    blank3_remove_for(tb, to, blanked, memo, cells, opts, Reason::FillQuality)
}

/// [`blank3_remove`] for another `reason` (a shared wall's degeneration).
pub fn blank3_remove_for(
    tb: &Topo3,
    to: &Topo3,
    blanked: &mut Blanked,
    memo: &mut CleanupMemo,
    cells: &[(usize, u32)],
    opts: &Cleanup3Options,
    reason: Reason,
) -> Result<usize, String> {
    let gap = if opts.gap_factor > 0.0 {
        opts.gap_factor
    } else {
        1e-9
    };
    let mut n = 0;
    for &(k, c) in cells {
        let cut = if k == 0 {
            &mut blanked.background
        } else {
            &mut blanked.overset
        };
        n += usize::from(remove(cut, c as usize, reason));
    }
    if n > 0 {
        let before = blanked.passes;
        sweep(tb, to, blanked, gap, opts, memo)?;
        blanked.passes += before;
    }
    Ok(n)
}

/// Rules 2–5 swept until nothing changes (module doc), from the keep flags in `blanked`.
fn sweep(
    tb: &Topo3,
    to: &Topo3,
    blanked: &mut Blanked,
    gap: f64,
    opts: &Cleanup3Options,
    memo: &mut CleanupMemo,
) -> Result<(), String> {
    let max_passes = opts.max_passes;
    let (cb, co) = (&mut blanked.background, &mut blanked.overset);
    let mut passes = 0;
    let mut gap_due = true;
    // Removal counts at which a sweep is known to find nothing: a manifold sweep that
    // changed nothing, or any isolated sweep (it is idempotent: what it keeps is connected
    // and anchored, or one piece). Keep flags change only by removals, so with the count
    // unchanged the sweep would find nothing again.
    let (mut manifold_b, mut manifold_o) = (None, None);
    let (mut isolated_b, mut isolated_o) = (None, None);
    loop {
        passes += 1;
        let mut changed = false;
        if gap_due {
            let (b, o, fails) = gap_sweep(tb, to, cb, co, gap, &mut memo.gap);
            if !fails.is_empty() {
                return Err(format!(
                    "blank3: background wall cells conflict with overset wall cells (the \
                     bodies are closer than the gap allows): {}",
                    fails.join("; ")
                ));
            }
            changed |= b || o;
            gap_due = o;
        }
        let ob = co.removed.len();
        // The two meshes' manifold, isolated and notch sweeps each read and change only
        // their own keep flags: run side by side.
        let manifold =
            |t: &Topo3, c: &mut ComponentCut, done: &mut Option<usize>, k: &mut KnownDisks| {
                if *done == Some(c.removed.len()) {
                    return false;
                }
                let ch = manifold_sweep(t, c, k);
                *done = (!ch).then_some(c.removed.len());
                ch
            };
        let [kb, ko] = &mut memo.disks;
        let (b, o) = rayon::join(
            || manifold(tb, cb, &mut manifold_b, kb),
            || manifold(to, co, &mut manifold_o, ko),
        );
        changed |= b || o;
        let isolated =
            |t: &Topo3, c: &mut ComponentCut, done: &mut Option<usize>, one: &mut Option<usize>| {
                if *done == Some(c.removed.len()) {
                    return false;
                }
                let (ch, single) = if still_one_piece(t, c, *one) {
                    (false, true)
                } else {
                    isolated_sweep(t, c)
                };
                *done = Some(c.removed.len());
                *one = single.then_some(c.removed.len());
                ch
            };
        let [ob_, oo_] = &mut memo.one_piece;
        let (b, o) = rayon::join(
            || isolated(tb, cb, &mut isolated_b, ob_),
            || isolated(to, co, &mut isolated_o, oo_),
        );
        changed |= b || o;
        if !changed && opts.notch_angle_deg > 0.0 {
            // Only on manifold, anchored hulls (nothing else changed this pass), so every
            // hull edge has its two faces.
            let angle = opts.notch_angle_deg.to_radians();
            let (b, o) = rayon::join(|| notch_sweep(tb, cb, angle), || notch_sweep(to, co, angle));
            changed |= b || o;
        }
        gap_due |= co.removed.len() != ob;
        if !changed {
            break;
        }
        if passes >= max_passes {
            let [kb, ko] = &mut memo.disks;
            let mut what = manifold_failures(tb, cb, kb, "background");
            what.extend(manifold_failures(to, co, ko, "overset"));
            return Err(format!(
                "blank3: clean-up still changing after {passes} passes; {}",
                if what.is_empty() {
                    "last pass removed cells".to_string()
                } else {
                    what.join("; ")
                }
            ));
        }
    }
    // What the sweeps could not fix (protected cells in the way).
    let [kb, ko] = &mut memo.disks;
    let (mut what, o) = rayon::join(
        || manifold_failures(tb, cb, kb, "background"),
        || manifold_failures(to, co, ko, "overset"),
    );
    what.extend(o);
    if !what.is_empty() {
        return Err(format!(
            "blank3: hull not a closed 2-manifold after {passes} passes (wall cells block \
             the fix): {}",
            what.join("; ")
        ));
    }
    blanked.passes = passes;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Overlap and narrow gap

/// Removes the background cells in conflict with the overset hull (or, for background wall
/// cells, the overset cells owning the hull faces). Returns (background changed, overset
/// changed, unfixable conflicts).
///
/// Only the hull faces `checked` does not hold are tested: a face checked before that is
/// still on the hull with its owner unchanged conflicts with no kept cell any more (each
/// conflict of a sweep removes the background cell or the face's owner, or fails), and
/// removals move no face, so the result is that of testing every face.
fn gap_sweep(
    tb: &Topo3,
    to: &Topo3,
    cb: &mut ComponentCut,
    co: &mut ComponentCut,
    gap: f64,
    checked: &mut CheckedHull,
) -> (bool, bool, Vec<String>) {
    let (bg, ov) = (tb.mesh, to.mesh);
    let all = to.hull_slots(&co.keep);
    if checked.slot.is_empty() {
        checked.slot = vec![false; to.across.len()];
        checked.owner_kept = vec![false; to.across.len()];
    }
    // A face is its slot and its owner's keep flag (which also fixes its orientation).
    let slots: Vec<u32> = all
        .into_iter()
        .filter(|&s| {
            let s = s as usize;
            !(checked.slot[s] && checked.owner_kept[s] == co.keep[to.slot_cell(s)])
        })
        .collect();
    for &s in &slots {
        let s = s as usize;
        checked.slot[s] = true;
        checked.owner_kept[s] = co.keep[to.slot_cell(s)];
    }
    if slots.is_empty() {
        return (false, false, Vec::new());
    }
    struct HullFace {
        tris: [[DVec3; 3]; 2],
        ntri: usize,
        h: f64,
        lo: DVec3,
        hi: DVec3,
        /// The overset cell that may give way for it: its kept cell, or none (a body).
        owner: u32,
        /// Bounding sphere.
        centre: DVec3,
        radius: f64,
    }
    let faces: Vec<HullFace> = slots
        .par_iter()
        .map(|&s| {
            let s = s as usize;
            let c = to.slot_cell(s);
            let f = to.hull_face(&co.keep, s);
            let mut t = Vec::with_capacity(2);
            face_triangles(ov, f.as_slice(), &mut t);
            let h = face_perimeter(ov, f.as_slice()) / f.len() as f64;
            let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
            for &v in f.as_slice() {
                lo = lo.min(ov.points[v as usize]);
                hi = hi.max(ov.points[v as usize]);
            }
            let r = DVec3::splat(gap * h);
            let centre = f
                .as_slice()
                .iter()
                .map(|&v| ov.points[v as usize])
                .sum::<DVec3>()
                / f.len() as f64;
            let radius = f
                .as_slice()
                .iter()
                .map(|&v| (ov.points[v as usize] - centre).length())
                .fold(0.0, f64::max);
            HullFace {
                centre,
                radius,
                tris: [t[0], *t.get(1).unwrap_or(&t[0])],
                ntri: t.len(),
                h,
                lo: lo - r,
                hi: hi + r,
                owner: if co.keep[c] { c as u32 } else { NONE },
            }
        })
        .collect();
    let mut hs: Vec<f64> = faces.iter().map(|f| f.h).collect();
    hs.sort_by(f64::total_cmp);
    let bucket = (2.0 * hs[hs.len() / 2]).max(1e-300);
    let (mut glo, mut ghi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
    for f in &faces {
        glo = glo.min(f.lo);
        ghi = ghi.max(f.hi);
    }
    let ijk = |p: DVec3| -> [i64; 3] {
        let q = ((p - glo) / bucket).floor();
        [q.x as i64, q.y as i64, q.z as i64]
    };
    // Faces spanning more than BIG buckets (much larger than the median) are not bucketed
    // but checked against every query, and a query spanning more than BIG buckets scans
    // all faces: graded hulls cannot blow the grid up.
    const BIG: i64 = 1 << 15;
    let span = |a: [i64; 3], b: [i64; 3]| -> i64 {
        (0..3)
            .map(|i| (b[i] - a[i] + 1).max(1))
            .fold(1i64, |acc, n| acc.saturating_mul(n))
    };
    let mut grid: FastMap<[i64; 3], Vec<u32>> = FastMap::default();
    let mut big: Vec<u32> = Vec::new();
    // Per bucketed face, its first bucket: a query meets a face in every bucket of both
    // ranges and takes it only in the first of them, so candidates come without repeats.
    let mut first = vec![[i64::MIN; 3]; faces.len()];
    for (k, f) in faces.iter().enumerate() {
        let (a, b) = (ijk(f.lo), ijk(f.hi));
        if span(a, b) > BIG {
            big.push(k as u32);
            continue;
        }
        first[k] = a;
        for x in a[0]..=b[0] {
            for y in a[1]..=b[1] {
                for z in a[2]..=b[2] {
                    grid.entry([x, y, z]).or_default().push(k as u32);
                }
            }
        }
    }
    // Conflicts per background cell, in cell order: (cell, distance, owners of the
    // conflicting faces).
    let nb = bg.cells.len();
    let found: Vec<(usize, f64, Vec<u32>)> = (0..nb)
        .collect::<Vec<_>>()
        .par_chunks(4096)
        .flat_map_iter(|chunk| {
            let mut out = Vec::new();
            let mut cand: Vec<u32> = Vec::new();
            let mut ctris: Vec<[DVec3; 3]> = Vec::new();
            let mut cbox: Vec<(DVec3, DVec3)> = Vec::new();
            for &c in chunk {
                if !cb.keep[c] {
                    continue;
                }
                let nodes = bg.cells.nodes(c);
                let (mut lo, mut hi) = (DVec3::INFINITY, DVec3::NEG_INFINITY);
                for &v in nodes {
                    lo = lo.min(bg.points[v as usize]);
                    hi = hi.max(bg.points[v as usize]);
                }
                let r = DVec3::splat(gap * tb.h[c]);
                let (lo, hi) = (lo - r, hi + r);
                if lo.cmpgt(ghi).any() || hi.cmplt(glo).any() {
                    continue;
                }
                let (a, b) = (ijk(lo.max(glo)), ijk(hi.min(ghi)));
                cand.clear();
                if span(a, b) > BIG {
                    cand.extend(0..faces.len() as u32);
                } else {
                    cand.extend_from_slice(&big);
                    for x in a[0]..=b[0] {
                        for y in a[1]..=b[1] {
                            for z in a[2]..=b[2] {
                                let Some(v) = grid.get(&[x, y, z]) else {
                                    continue;
                                };
                                cand.extend(v.iter().copied().filter(|&k| {
                                    let f = first[k as usize];
                                    f[0].max(a[0]) == x
                                        && f[1].max(a[1]) == y
                                        && f[2].max(a[2]) == z
                                }));
                            }
                        }
                    }
                }
                if cand.is_empty() {
                    continue;
                }
                // In face order, as the owners of a wall cell's conflicts are listed.
                cand.sort_unstable();
                ctris.clear();
                let kind = bg.cells.kind(c);
                for k in 0..kind.faces().len() {
                    face_triangles(bg, face_of(bg, c, k).as_slice(), &mut ctris);
                }
                let centre = nodes.iter().map(|&v| bg.points[v as usize]).sum::<DVec3>()
                    / nodes.len() as f64;
                let rc = nodes
                    .iter()
                    .map(|&v| (bg.points[v as usize] - centre).length())
                    .fold(0.0, f64::max);
                let (clo, chi) = (lo + r, hi - r);
                cbox.clear();
                cbox.extend(ctris.iter().map(tri_box));
                let mut dmin = f64::INFINITY;
                let mut owners = Vec::new();
                for &k in &cand {
                    let f = &faces[k as usize];
                    if f.lo.cmpgt(hi).any() || f.hi.cmplt(lo).any() {
                        continue;
                    }
                    // A cell that is not a wall cell goes once one face is too close; then
                    // only an overlap (distance 0) still changes what is said (the reason),
                    // so the other faces are measured only where they may touch the cell.
                    let settled = !owners.is_empty() && !tb.wall_cell[c];
                    let limit = if settled {
                        f64::MIN_POSITIVE
                    } else {
                        gap * tb.h[c].max(f.h)
                    };
                    // Bounding spheres farther apart than the limit: no conflict.
                    if (centre - f.centre).length() - rc - f.radius >= limit {
                        continue;
                    }
                    let ft = &f.tris[..f.ntri];
                    let inside = ft.iter().any(|t| {
                        t.iter().any(|&p| {
                            p.cmpge(clo).all()
                                && p.cmple(chi).all()
                                && in_star_cell(centre, &ctris, p)
                        })
                    });
                    let d = if inside {
                        0.0
                    } else {
                        let mut d = f64::INFINITY;
                        'outer: for b in ft {
                            let (blo, bhi) = tri_box(b);
                            for (a, (alo, ahi)) in ctris.iter().zip(&cbox) {
                                // Box distance: a lower bound of the triangles' distance.
                                let gapv = (*alo - bhi).max(blo - *ahi).max(DVec3::ZERO);
                                let reach = limit.min(d);
                                if gapv.length() >= reach {
                                    continue;
                                }
                                // The planes' bound is tighter for tilted triangles; its
                                // margin is far beyond both its round-off and the
                                // distance's, so a pair it skips is one whose distance
                                // would not be under `reach` either: nothing else
                                // changes.
                                let scale = alo.abs().max(ahi.abs()).max_element();
                                if plane_gap(a, b) >= reach + 1e-9 * scale {
                                    continue;
                                }
                                d = d.min(tri_tri_distance(a, b));
                                if d == 0.0 {
                                    break 'outer;
                                }
                            }
                        }
                        d
                    };
                    if settled {
                        if d == 0.0 {
                            dmin = 0.0;
                            break;
                        }
                    } else if d < limit {
                        dmin = dmin.min(d);
                        owners.push(f.owner);
                        // An overlap settles an unprotected cell; a wall cell needs every
                        // owner.
                        if d == 0.0 && !tb.wall_cell[c] {
                            break;
                        }
                    }
                }
                if !owners.is_empty() {
                    out.push((c, dmin, owners));
                }
            }
            out
        })
        .collect();
    let (mut chb, mut cho) = (false, false);
    let mut fails = Vec::new();
    for (c, d, owners) in found {
        let reason = if d == 0.0 {
            Reason::Overlap
        } else {
            Reason::NarrowGap
        };
        if !tb.wall_cell[c] {
            chb |= remove(cb, c, reason);
            continue;
        }
        for o in owners {
            if o == NONE || to.wall_cell[o as usize] {
                if fails.len() < 8 {
                    fails.push(format!(
                        "background cell {c} at {} vs overset {}",
                        bg.points[bg.cells.nodes(c)[0] as usize],
                        if o == NONE {
                            "body".to_string()
                        } else {
                            format!("cell {o}")
                        }
                    ));
                }
            } else {
                cho |= remove(co, o as usize, reason);
            }
        }
    }
    (chb, cho, fails)
}

/// What the clean-up sweeps found settled, kept from [`blank3_with`] for [`blank3_remove`]
/// so a clean-up that gives way for the fill looks again only where its removals changed
/// something: the overset hull faces the narrow-gap sweep tested (removals never make a
/// tested face conflict: see [`gap_sweep`]), and per mesh the hull vertices whose
/// neighbourhood was a disk (it stays one until a cell around the vertex is removed).
#[derive(Debug, Clone, Default)]
pub struct CleanupMemo {
    gap: CheckedHull,
    disks: [KnownDisks; 2],
    /// Per mesh, the removal count at which its kept cells were one face-connected piece.
    one_piece: [Option<usize>; 2],
}

/// The overset hull faces a [`gap_sweep`] has tested, per slot: tested, and whether the
/// slot's cell was kept then.
#[derive(Debug, Clone, Default)]
struct CheckedHull {
    slot: Vec<bool>,
    owner_kept: Vec<bool>,
}

/// Per vertex of one mesh: its neighbourhood was found a disk (the manifold rule has
/// nothing to do there), valid for the keep flags after the first `seen` removals.
#[derive(Debug, Clone, Default)]
struct KnownDisks {
    disk: Vec<bool>,
    seen: usize,
}

impl KnownDisks {
    /// Forgets the vertices of the cells removed since the last call.
    fn sync(&mut self, t: &Topo3, cut: &ComponentCut) {
        if self.disk.len() != t.mesh.points.len() {
            self.disk = vec![false; t.mesh.points.len()];
        }
        for r in &cut.removed[self.seen.min(cut.removed.len())..] {
            for &w in t.mesh.cells.nodes(r.cell) {
                self.disk[w as usize] = false;
            }
        }
        self.seen = cut.removed.len();
    }
}

fn tri_box(t: &[DVec3; 3]) -> (DVec3, DVec3) {
    (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))
}

fn orient(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    let k = |p: DVec3| robust::Coord3D {
        x: p.x,
        y: p.y,
        z: p.z,
    };
    robust::orient3d(k(a), k(b), k(c), k(d))
}

/// p in the cell given by its face triangles, taken as the union of the tetrahedra from its
/// centre to each triangle (exact for a cell star-shaped from its centre; on the boundary
/// counts as in).
fn in_star_cell(centre: DVec3, tris: &[[DVec3; 3]], p: DVec3) -> bool {
    tris.iter().any(|t| {
        let s = orient(t[0], t[1], t[2], centre);
        if s == 0.0 {
            return false;
        }
        let o = [
            orient(p, t[1], t[2], centre),
            orient(t[0], p, t[2], centre),
            orient(t[0], t[1], p, centre),
            orient(t[0], t[1], t[2], p),
        ];
        o.iter().all(|&x| x * s >= 0.0)
    })
}

/// Closed segment pq meets the closed triangle t (exact predicates; coplanar cases answer
/// false: the distance terms catch them).
fn segment_hits_triangle(p: DVec3, q: DVec3, t: &[DVec3; 3]) -> bool {
    let (sp, sq) = (orient(t[0], t[1], t[2], p), orient(t[0], t[1], t[2], q));
    if (sp > 0.0 && sq > 0.0) || (sp < 0.0 && sq < 0.0) || (sp == 0.0 && sq == 0.0) {
        return false;
    }
    let a = orient(p, q, t[0], t[1]);
    let b = orient(p, q, t[1], t[2]);
    let c = orient(p, q, t[2], t[0]);
    (a >= 0.0 && b >= 0.0 && c >= 0.0) || (a <= 0.0 && b <= 0.0 && c <= 0.0)
}

/// Distance between segments p1q1 and p2q2 (Ericson 5.1.9).
fn segment_segment_distance(p1: DVec3, q1: DVec3, p2: DVec3, q2: DVec3) -> f64 {
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.length_squared(), d2.length_squared(), d2.dot(r));
    let eps = 1e-300;
    let (s, t);
    if a <= eps && e <= eps {
        return (p1 - p2).length();
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    ((p1 + d1 * s) - (p2 + d2 * t)).length()
}

/// A lower bound of the distance between triangles a and b: how far one lies wholly on one
/// side of the other's plane (0 when neither does, or when a plane is ill-defined: a
/// triangle whose doubled area is under 1e-3 of its longest edge squared, whose normal
/// carries more than round-off).
fn plane_gap(a: &[DVec3; 3], b: &[DVec3; 3]) -> f64 {
    let side = |t: &[DVec3; 3], o: &[DVec3; 3]| -> f64 {
        let n = (t[1] - t[0]).cross(t[2] - t[0]);
        let longest = (t[1] - t[0])
            .length_squared()
            .max((t[2] - t[1]).length_squared())
            .max((t[0] - t[2]).length_squared());
        let len = n.length();
        if !(len >= 1e-3 * longest && len > 0.0) {
            return 0.0;
        }
        let n = n / len;
        let s = o.map(|p| n.dot(p - t[0]));
        let (lo, hi) = (s[0].min(s[1]).min(s[2]), s[0].max(s[1]).max(s[2]));
        if lo > 0.0 {
            lo
        } else if hi < 0.0 {
            -hi
        } else {
            0.0
        }
    };
    side(a, b).max(side(b, a))
}

/// Distance between two closed triangles (0 when they meet): an edge of one through the
/// other, else the least of the vertex–triangle and edge–edge distances (the terms of the
/// six edge–triangle distances, each taken once).
pub(crate) fn tri_tri_distance(a: &[DVec3; 3], b: &[DVec3; 3]) -> f64 {
    for k in 0..3 {
        if segment_hits_triangle(a[k], a[(k + 1) % 3], b)
            || segment_hits_triangle(b[k], b[(k + 1) % 3], a)
        {
            return 0.0;
        }
    }
    let mut d = f64::INFINITY;
    for k in 0..3 {
        d = d.min((closest_on_triangle(a[k], b[0], b[1], b[2]) - a[k]).length());
        d = d.min((closest_on_triangle(b[k], a[0], a[1], a[2]) - b[k]).length());
    }
    for k in 0..3 {
        for m in 0..3 {
            d = d.min(segment_segment_distance(
                a[k],
                a[(k + 1) % 3],
                b[m],
                b[(m + 1) % 3],
            ));
        }
    }
    d
}

// ---------------------------------------------------------------------------------------------
// Manifold hulls

/// One face-connected group of elements around a vertex or edge.
struct Group {
    inside: bool,
    /// Cells of the group (ascending).
    cells: Vec<u32>,
    /// Holds a fixed element (body / exterior) or a wall cell.
    fixed: bool,
    mean_h: f64,
}

/// Groups the elements around a vertex (`b == NONE`) or the edge ab: the cells of `cells`
/// (ascending: those containing a, and b) and the shells touching there, joined through the
/// faces containing a (and b) when both sides have the same status.
fn groups(t: &Topo3, keep: &[bool], cells: &[u32], a: u32, b: u32) -> Vec<Group> {
    let n = cells.len();
    let mut virt: Vec<u32> = Vec::new();
    let mut links: Vec<(u32, u32)> = Vec::new();
    for (i, &c) in cells.iter().enumerate() {
        let c = c as usize;
        for s in t.slots(c) {
            let f = face_of(t.mesh, c, s - t.face_off[c] as usize);
            if !f.contains(a) || (b != NONE && !f.contains(b)) {
                continue;
            }
            let o = t.across[s];
            let j = if o & VIRT != 0 {
                let pos = virt.iter().position(|&x| x == o).unwrap_or_else(|| {
                    virt.push(o);
                    virt.len() - 1
                });
                n + pos
            } else {
                match cells.binary_search(&o) {
                    Ok(j) => j,
                    Err(_) => continue,
                }
            };
            if keep[c] == elem_in(t, keep, cells, &virt, j) {
                links.push((i as u32, j as u32));
            }
        }
    }
    let total = n + virt.len();
    let mut parent: Vec<u32> = (0..total as u32).collect();
    for (x, y) in links {
        union(&mut parent, x, y);
    }
    let mut out: Vec<Group> = Vec::new();
    let mut root_group: Vec<u32> = vec![NONE; total];
    for e in 0..total {
        let r = find(&mut parent, e as u32) as usize;
        if root_group[r] == NONE {
            root_group[r] = out.len() as u32;
            out.push(Group {
                inside: elem_in(t, keep, cells, &virt, e),
                cells: Vec::new(),
                fixed: false,
                mean_h: 0.0,
            });
        }
        let g = &mut out[root_group[r] as usize];
        if e < n {
            g.cells.push(cells[e]);
            g.fixed |= t.wall_cell[cells[e] as usize];
            g.mean_h += t.h[cells[e] as usize];
        } else {
            g.fixed = true;
        }
    }
    for g in &mut out {
        g.mean_h /= g.cells.len().max(1) as f64;
    }
    out
}

fn elem_in(t: &Topo3, keep: &[bool], cells: &[u32], virt: &[u32], e: usize) -> bool {
    if e < cells.len() {
        keep[cells[e] as usize]
    } else {
        t.shell_in[(virt[e - cells.len()] & !VIRT) as usize]
    }
}

/// The group kept when the region is split: fixed first, then more cells, then finer cells,
/// then the lowest cell.
fn best_group(gs: &[&Group]) -> usize {
    let mut best = 0;
    for (i, g) in gs.iter().enumerate().skip(1) {
        let b = gs[best];
        let better = (g.fixed, g.cells.len()) > (b.fixed, b.cells.len())
            || ((g.fixed, g.cells.len()) == (b.fixed, b.cells.len()) && g.mean_h < b.mean_h);
        if better {
            best = i;
        }
    }
    best
}

/// Hull edges with their hull-face counts, and hull vertices, of the current keep flags.
/// A hull edge (vertex pair, ascending) and the number of hull faces using it.
type EdgeCount = ((u32, u32), u32);

fn hull_edges_vertices(t: &Topo3, keep: &[bool]) -> (Vec<EdgeCount>, Vec<u32>) {
    let slots = t.hull_slots(keep);
    let mut edges: Vec<(u32, u32)> = Vec::with_capacity(slots.len() * 4);
    let mut verts: Vec<u32> = Vec::with_capacity(slots.len() * 4);
    for &s in &slots {
        let c = t.slot_cell(s as usize);
        let f = face_of(t.mesh, c, s as usize - t.face_off[c] as usize);
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            edges.push((a.min(b), a.max(b)));
            verts.push(a);
        }
    }
    edges.par_sort_unstable();
    verts.par_sort_unstable();
    verts.dedup();
    let mut counted = Vec::new();
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j] == edges[i] {
            j += 1;
        }
        counted.push((edges[i], (j - i) as u32));
        i = j;
    }
    (counted, verts)
}

fn edge_cells(t: &Topo3, a: u32, b: u32) -> Vec<u32> {
    t.star(a)
        .iter()
        .copied()
        .filter(|&c| t.mesh.cells.nodes(c as usize).contains(&b))
        .collect()
}

/// Cells the notch rule may remove: not on a wall and not a prism (boundary layers stay).
fn may_open_notch(t: &Topo3, c: usize) -> bool {
    !t.wall_cell[c] && t.mesh.cells.kind(c) != crate::mesh::CellKind::Prism
}

/// Angle (radians, in (0, 2π)) of gap between two hull faces around their common edge
/// (a, b), swept from `f1` on the side its normal (into the gap) points to.
fn face_gap_angle(m: &Mesh, f1: &[u32], f2: &[u32], a: u32, b: u32) -> f64 {
    let p = |v: u32| m.points[v as usize];
    let (pa, pb) = (p(a), p(b));
    let e = (pb - pa).normalize_or_zero();
    let perp = |d: DVec3| d - e * d.dot(e);
    let centre = |f: &[u32]| f.iter().map(|&v| p(v)).sum::<DVec3>() / f.len() as f64;
    // Newell normal: right for a warped quad too.
    let mut n1 = DVec3::ZERO;
    for k in 0..f1.len() {
        let (u, w) = (p(f1[k]), p(f1[(k + 1) % f1.len()]));
        n1 += u.cross(w);
    }
    crate::geometry::space::swept_angle(perp(centre(f1) - pa), perp(centre(f2) - pa), perp(n1))
}

/// One sweep of the notch rule over one mesh (a manifold hull): at every hull edge whose two
/// faces leave less than `min_gap` radians of gap between them, the coarser removable kept
/// cell owning one of them is removed ([`may_open_notch`]; none: left to the fill's
/// report). True when it removed cells.
fn notch_sweep(t: &Topo3, cut: &mut ComponentCut, min_gap: f64) -> bool {
    let slots = t.hull_slots(&cut.keep);
    let mut by_edge: FastMap<(u32, u32), Vec<u32>> = FastMap::default();
    let faces: Vec<Face> = slots
        .iter()
        .map(|&s| t.hull_face(&cut.keep, s as usize))
        .collect();
    for (i, f) in faces.iter().enumerate() {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            by_edge
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push(i as u32);
        }
    }
    let mut edges: Vec<((u32, u32), [u32; 2])> = by_edge
        .into_iter()
        .filter(|(_, v)| v.len() == 2)
        .map(|(e, v)| (e, [v[0], v[1]]))
        .collect();
    edges.sort_unstable();
    let mut doomed: Vec<usize> = Vec::new();
    for ((a, b), [i, j]) in edges {
        let (f1, f2) = (faces[i as usize], faces[j as usize]);
        if face_gap_angle(t.mesh, f1.as_slice(), f2.as_slice(), a, b) >= min_gap {
            continue;
        }
        let owners: Vec<usize> = [slots[i as usize], slots[j as usize]]
            .iter()
            .map(|&s| t.slot_cell(s as usize))
            .filter(|&c| cut.keep[c] && may_open_notch(t, c))
            .collect();
        if let Some(&c) = owners
            .iter()
            .max_by(|&&x, &&y| t.h[x].total_cmp(&t.h[y]).then(y.cmp(&x)))
        {
            doomed.push(c);
        }
    }
    doomed.sort_unstable();
    let mut changed = false;
    for c in doomed {
        changed |= remove(cut, c, Reason::Notch);
    }
    changed
}

/// One sweep of the manifold rule over one mesh; true when it removed cells.
fn manifold_sweep(t: &Topo3, cut: &mut ComponentCut, known: &mut KnownDisks) -> bool {
    let (edges, verts) = hull_edges_vertices(t, &cut.keep);
    let mut changed = false;
    for &((a, b), count) in &edges {
        if count == 2 {
            continue;
        }
        let cells = edge_cells(t, a, b);
        let gs = groups(t, &cut.keep, &cells, a, b);
        changed |= split_fix(t, cut, &gs, false);
    }
    // The vertex rule, in vertex order as before, but a vertex is looked at only when it
    // was not a disk before the loop ([`vertex_needs_fix`], tested in parallel where not
    // known from an earlier sweep) or when a cell of its star was removed since: its
    // groups depend only on its star's keep flags, so any other vertex would be left as
    // it is.
    known.sync(t, cut);
    let snapshot: Vec<(bool, bool)> = verts
        .par_iter()
        .map(|&v| {
            if known.disk[v as usize] {
                return (false, true);
            }
            let (ins, outs) = in_out_groups(&groups(t, &cut.keep, &vertex_star(t, v), v, NONE));
            (ins >= 2 || (ins == 1 && outs >= 2), ins == 1 && outs == 1)
        })
        .collect();
    for (&v, &(_, disk)) in verts.iter().zip(&snapshot) {
        known.disk[v as usize] = disk;
    }
    let snapshot = snapshot.iter().map(|&(needs, _)| needs);
    let mut dirty = vec![false; t.mesh.points.len()];
    for (&v, needs) in verts.iter().zip(snapshot) {
        if !needs && !dirty[v as usize] {
            continue;
        }
        let gs = groups(t, &cut.keep, &vertex_star(t, v), v, NONE);
        let before = cut.removed.len();
        changed |= split_fix(t, cut, &gs, true);
        for r in &cut.removed[before..] {
            for &w in t.mesh.cells.nodes(r.cell) {
                dirty[w as usize] = true;
            }
        }
    }
    changed
}

/// The cells around vertex `v`, ascending, without repeats.
fn vertex_star(t: &Topo3, v: u32) -> Vec<u32> {
    let mut cells = t.star(v).to_vec();
    cells.dedup();
    cells
}

/// Inside and outside groups around a vertex: one of each is a disk; [`split_fix`] acts on
/// two or more inside groups, or one inside group between two or more outside ones.
fn in_out_groups(gs: &[Group]) -> (usize, usize) {
    let ins = gs.iter().filter(|g| g.inside).count();
    (ins, gs.len() - ins)
}

/// Removes in-cells so that one in-group remains; at a vertex whose outside is split, the
/// in-cells there. Wall cells stay.
fn split_fix(t: &Topo3, cut: &mut ComponentCut, gs: &[Group], vertex: bool) -> bool {
    let ins: Vec<&Group> = gs.iter().filter(|g| g.inside).collect();
    let outs = gs.iter().filter(|g| !g.inside).count();
    let mut changed = false;
    if ins.len() >= 2 {
        let keep_g = best_group(&ins);
        for (i, g) in ins.iter().enumerate() {
            if i == keep_g {
                continue;
            }
            for &c in &g.cells {
                if !t.wall_cell[c as usize] {
                    changed |= remove(cut, c as usize, Reason::Pinch);
                }
            }
        }
    } else if vertex && ins.len() == 1 && outs >= 2 {
        for &c in &ins[0].cells {
            if !t.wall_cell[c as usize] {
                changed |= remove(cut, c as usize, Reason::Pinch);
            }
        }
    }
    changed
}

/// Hull edges not in exactly two hull faces and hull vertices whose neighbourhood is not a
/// disk, named (at most 6).
fn manifold_failures(
    t: &Topo3,
    cut: &ComponentCut,
    known: &mut KnownDisks,
    what: &str,
) -> Vec<String> {
    let keep = &cut.keep;
    known.sync(t, cut);
    let (edges, verts) = hull_edges_vertices(t, keep);
    let mut out = Vec::new();
    for &((a, b), count) in &edges {
        if count != 2 && out.len() < 6 {
            out.push(format!(
                "{what} hull edge {a}-{b} at {} in {count} hull faces",
                t.mesh.points[a as usize]
            ));
        }
    }
    let pinched: Vec<(u32, usize, usize)> = verts
        .par_iter()
        .filter(|&&v| !known.disk[v as usize])
        .filter_map(|&v| {
            let (ins, outs) = in_out_groups(&groups(t, keep, &vertex_star(t, v), v, NONE));
            (ins != 1 || outs != 1).then_some((v, ins, outs))
        })
        .collect();
    for &(v, ins, outs) in pinched.iter().take(6usize.saturating_sub(out.len())) {
        out.push(format!(
            "{what} hull vertex {v} at {} pinched ({ins} inside and {outs} outside groups)",
            t.mesh.points[v as usize]
        ));
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Isolated bits

/// Cells a local connectivity search visits around one cluster of removed cells before
/// the global sweep takes over.
const LOCAL_PIECE_BUDGET: usize = 50_000;

/// Whether the kept cells are still one face-connected piece, known without a global
/// search: they were one piece after the first `one` removals, and around each cluster of
/// the cells removed since (face-connected), a search through the kept cells from one of
/// the cluster's kept face neighbours reaches all the others. Removing the clusters one
/// by one then never splits the set: every piece a removal leaves touches the removed
/// cluster, its neighbours are not in another cluster, and they stay connected. False
/// when unknown (no earlier piece, or a search ran over [`LOCAL_PIECE_BUDGET`]): the
/// caller then sweeps globally.
fn still_one_piece(t: &Topo3, cut: &ComponentCut, one: Option<usize>) -> bool {
    let Some(since) = one else {
        return false;
    };
    let Some(fresh) = cut.removed.get(since..) else {
        return false;
    };
    if fresh.is_empty() {
        return true;
    }
    if !cut.keep.iter().any(|&k| k) {
        return false;
    }
    let index: FastMap<u32, u32> = fresh
        .iter()
        .enumerate()
        .map(|(i, r)| (r.cell as u32, i as u32))
        .collect();
    let mut parent: Vec<u32> = (0..fresh.len() as u32).collect();
    for (i, r) in fresh.iter().enumerate() {
        for s in t.slots(r.cell) {
            let o = t.across[s];
            if let Some(&j) = (o & VIRT == 0).then(|| index.get(&o)).flatten() {
                union(&mut parent, i as u32, j);
            }
        }
    }
    let mut clusters: FastMap<u32, Vec<u32>> = FastMap::default();
    for (i, r) in fresh.iter().enumerate() {
        let root = find(&mut parent, i as u32);
        let targets = clusters.entry(root).or_default();
        for s in t.slots(r.cell) {
            let o = t.across[s];
            if o & VIRT == 0 && cut.keep[o as usize] {
                targets.push(o);
            }
        }
    }
    let mut roots: Vec<u32> = clusters.keys().copied().collect();
    roots.sort_unstable();
    roots.iter().all(|r| {
        let mut targets = clusters[r].clone();
        targets.sort_unstable();
        targets.dedup();
        let Some(&start) = targets.first() else {
            // A cluster with no kept neighbour took a whole piece away (or had none).
            return false;
        };
        let wanted: FastSet<u32> = targets.iter().copied().collect();
        let mut seen: FastSet<u32> = FastSet::default();
        seen.insert(start);
        // Breadth first, so the search stays near the cluster.
        let mut queue = std::collections::VecDeque::from([start]);
        let mut found = 1;
        while let Some(c) = queue.pop_front() {
            if found == wanted.len() {
                return true;
            }
            if seen.len() > LOCAL_PIECE_BUDGET {
                return false;
            }
            for s in t.slots(c as usize) {
                let o = t.across[s];
                if o & VIRT == 0 && cut.keep[o as usize] && seen.insert(o) {
                    found += usize::from(wanted.contains(&o));
                    queue.push_back(o);
                }
            }
        }
        found == wanted.len()
    })
}

/// Removes kept cells outside the main part (see the module doc); true when it removed some,
/// and whether what it keeps is one face-connected piece.
fn isolated_sweep(t: &Topo3, cut: &mut ComponentCut) -> (bool, bool) {
    let n = t.mesh.cells.len();
    let (comp, comps) = kept_pieces(t, &cut.keep);
    if comps.len() <= 1 {
        return (false, comps.len() == 1);
    }
    let main: Vec<bool> = if comps.iter().any(|c| c.1) {
        comps.iter().map(|c| c.1).collect()
    } else {
        let mut best = 0;
        for (i, c) in comps.iter().enumerate() {
            if c.0 > comps[best].0 {
                best = i;
            }
        }
        (0..comps.len()).map(|i| i == best).collect()
    };
    let mut changed = false;
    for c in 0..n {
        if cut.keep[c] && !main[comp[c] as usize] {
            changed |= remove(cut, c, Reason::Isolated);
        }
    }
    (changed, main.iter().filter(|&&m| m).count() == 1)
}

/// The face-connected pieces of the kept cells: per cell its piece (`NONE` when not kept),
/// per piece (size, anchored: it holds a wall cell, or an outer cell of the background).
/// Pieces are numbered by their smallest cell, the order a sweep in cell order meets them.
///
/// A lock-free union–find over the kept faces, in parallel: every link points a root to a
/// smaller one, so whatever the interleaving each piece ends with its smallest cell as the
/// root, and the result is that of the serial search.
fn kept_pieces(t: &Topo3, keep: &[bool]) -> (Vec<u32>, Vec<(usize, bool)>) {
    use std::sync::atomic::{AtomicU32, Ordering};
    let n = t.mesh.cells.len();
    let parent: Vec<AtomicU32> = (0..n as u32).map(AtomicU32::new).collect();
    let find = |mut x: u32| -> u32 {
        loop {
            let p = parent[x as usize].load(Ordering::Acquire);
            if p == x {
                return x;
            }
            let g = parent[p as usize].load(Ordering::Acquire);
            // Path halving; a lost race only leaves a longer path.
            let _ =
                parent[x as usize].compare_exchange_weak(p, g, Ordering::AcqRel, Ordering::Relaxed);
            x = g;
        }
    };
    (0..n).into_par_iter().with_min_len(4096).for_each(|c| {
        if !keep[c] {
            return;
        }
        for s in t.slots(c) {
            let o = t.across[s];
            if o & VIRT != 0 || (o as usize) < c || !keep[o as usize] {
                continue;
            }
            let (mut a, mut b) = (find(c as u32), find(o));
            while a != b {
                let (hi, lo) = if a > b { (a, b) } else { (b, a) };
                match parent[hi as usize].compare_exchange(
                    hi,
                    lo,
                    Ordering::AcqRel,
                    Ordering::Acquire,
                ) {
                    Ok(_) => break,
                    Err(_) => (a, b) = (find(hi), find(lo)),
                }
            }
        }
    });
    let root: Vec<u32> = (0..n as u32)
        .into_par_iter()
        .with_min_len(4096)
        .map(|c| if keep[c as usize] { find(c) } else { NONE })
        .collect();
    let mut comp = vec![NONE; n];
    let mut comps: Vec<(usize, bool)> = Vec::new();
    for c in 0..n {
        let r = root[c];
        if r == NONE {
            continue;
        }
        if r as usize == c {
            comp[c] = comps.len() as u32;
            comps.push((0, false));
        } else {
            comp[c] = comp[r as usize];
        }
        let piece = &mut comps[comp[c] as usize];
        piece.0 += 1;
        piece.1 |= t.wall_cell[c] || (t.background && t.outer_cell[c]);
    }
    (comp, comps)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block of n³ unit hexahedra, all kept.
    fn block(n: usize) -> (Mesh, ComponentCut) {
        let mut m = Mesh::new(3);
        for k in 0..=n {
            for j in 0..=n {
                for i in 0..=n {
                    m.points.push(DVec3::new(i as f64, j as f64, k as f64));
                }
            }
        }
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let h = crate::mesh::structured_hex(n, n, i, j, k);
                    m.push_cell(crate::mesh::CellKind::Hexahedron, &h, 0);
                }
            }
        }
        let cells = m.cells.len();
        let cut = ComponentCut {
            cells_in: cells,
            blanked: 0,
            removed: Vec::new(),
            keep: vec![true; cells],
        };
        (m, cut)
    }

    /// The local connectivity check agrees with the global sweep: scattered and clustered
    /// removals leave one piece; a slab removed across the block splits it (the check must
    /// not say one piece); removals in two clusters that together cut out a corner too.
    #[test]
    fn local_piece_check_agrees_with_the_global_sweep() {
        let n = 8;
        let (m, cut0) = block(n);
        let t = Topo3::new(&m, true, "block").unwrap();
        let at = |i: usize, j: usize, k: usize| i + n * (j + n * k);
        let cases: Vec<(Vec<usize>, bool)> = vec![
            (
                vec![at(3, 3, 3), at(3, 3, 4), at(6, 1, 2), at(0, 0, 0)],
                true,
            ),
            ((0..n * n).map(|q| at(q % n, q / n, 4)).collect(), false),
            // Corner cell (0,0,0) cut off by two clusters: its three face neighbours.
            (vec![at(1, 0, 0), at(0, 1, 0), at(0, 0, 1)], false),
            (vec![], true),
        ];
        for (removed, one) in cases {
            let mut cut = cut0.clone();
            for &c in &removed {
                remove(&mut cut, c, Reason::Pinch);
            }
            let local = still_one_piece(&t, &cut, Some(0));
            let (_, single) = isolated_sweep(&t, &mut cut.clone());
            assert_eq!(single, one, "{removed:?}");
            // The local check may only say one piece when there is one.
            assert!(!local || single, "{removed:?}");
            assert_eq!(local, one, "{removed:?}");
        }
    }

    /// The validation's face matching gives the topology its own matching gives, on a block
    /// with a cavity (two shells); one of another length is ignored.
    #[test]
    fn the_validations_face_matching_gives_the_same_topology() {
        let (full, _) = block(5);
        // A cavity: the centre cell goes, so the block has a wall shell.
        let mut m = Mesh::new(3);
        m.points = full.points.clone();
        for (i, (kind, nodes)) in full.cells.iter().enumerate() {
            if i != 62 {
                m.push_cell(kind, nodes, crate::mesh::NO_MARKER);
            }
        }
        let (report, faces) = crate::mesh::validate::validate_with_faces(&m, true);
        assert!(report.findings.is_empty(), "{:?}", report.findings);
        let across = faces.unwrap().across;
        for background in [true, false] {
            let own = Topo3::new(&m, background, "block").unwrap();
            let reused = Topo3::with_faces(&m, Some(&across), background, "block").unwrap();
            let short = Topo3::with_faces(&m, Some(&across[1..]), background, "block").unwrap();
            assert_eq!(own.across, reused.across);
            assert_eq!(own.across, short.across);
            assert_eq!(own.wall_cell, reused.wall_cell);
            assert_eq!(own.outer_cell, reused.outer_cell);
            assert!(own.wall_cell.iter().any(|&w| w));
        }
    }

    /// The parallel union–find numbers the kept pieces exactly as a depth-first search in
    /// cell order does: seeded random removals (sparse to dense, so one piece to hundreds),
    /// on 1 and 2 threads.
    #[test]
    fn kept_pieces_equal_a_serial_search() {
        let n = 12;
        let (m, cut0) = block(n);
        let t = Topo3::new(&m, true, "block").unwrap();
        let serial = |keep: &[bool]| {
            let mut comp = vec![NONE; keep.len()];
            let mut comps: Vec<(usize, bool)> = Vec::new();
            for start in 0..keep.len() {
                if !keep[start] || comp[start] != NONE {
                    continue;
                }
                let id = comps.len() as u32;
                comp[start] = id;
                let (mut stack, mut size, mut anchored) = (vec![start], 0, false);
                while let Some(c) = stack.pop() {
                    size += 1;
                    anchored |= t.wall_cell[c] || (t.background && t.outer_cell[c]);
                    for s in t.slots(c) {
                        let o = t.across[s];
                        if o & VIRT == 0 && keep[o as usize] && comp[o as usize] == NONE {
                            comp[o as usize] = id;
                            stack.push(o as usize);
                        }
                    }
                }
                comps.push((size, anchored));
            }
            (comp, comps)
        };
        let mut x: u64 = 12345;
        for density in [0.0, 0.1, 0.3, 0.5, 0.7, 0.9] {
            let keep: Vec<bool> = cut0
                .keep
                .iter()
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    (x % 1000) as f64 >= density * 1000.0
                })
                .collect();
            let want = serial(&keep);
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let got = pool.install(|| kept_pieces(&t, &keep));
                assert_eq!(got, want, "density {density}, {threads} threads");
            }
            if density == 0.7 {
                assert!(want.1.len() > 20, "{} pieces", want.1.len());
            }
        }
    }

    /// The notch rule's gap angle: the second face turned from the first towards its normal
    /// (the gap side) by θ leaves θ of gap, for a quad first face too.
    #[test]
    fn face_gap_angle_is_the_turn_towards_the_first_face_normal() {
        for deg in [5.0f64, 15.0, 90.0, 180.0, 300.0] {
            let t = deg.to_radians();
            let mut m = Mesh::new(3);
            m.points = vec![
                DVec3::ZERO,
                DVec3::X,
                DVec3::new(0.5, 1.0, 0.0),
                DVec3::new(0.5, t.cos(), t.sin()),
                DVec3::new(1.0, 1.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
            ];
            let got = face_gap_angle(&m, &[0, 1, 2], &[1, 0, 3], 0, 1).to_degrees();
            assert!((got - deg).abs() < 1e-9, "{deg}: {got}");
            let quad = face_gap_angle(&m, &[0, 1, 4, 5], &[1, 0, 3], 0, 1).to_degrees();
            assert!((quad - deg).abs() < 1e-9, "quad {deg}: {quad}");
        }
    }

    #[test]
    fn triangle_distances_agree_with_known_configurations() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::Y];
        // Parallel, 0.5 above.
        let u = [
            DVec3::new(0.0, 0.0, 0.5),
            DVec3::new(1.0, 0.0, 0.5),
            DVec3::new(0.0, 1.0, 0.5),
        ];
        assert!((tri_tri_distance(&t, &u) - 0.5).abs() < 1e-15);
        // Piercing through the interior: vertices far, edges far, distance 0.
        let v = [
            DVec3::new(0.2, 0.2, -1.0),
            DVec3::new(0.3, 0.2, 1.0),
            DVec3::new(0.2, 0.3, 1.0),
        ];
        assert_eq!(tri_tri_distance(&t, &v), 0.0);
        // An edge of w passing 0.25 above t's edge on y = 0 and its interior.
        let w = [
            DVec3::new(0.5, -1.0, 0.25),
            DVec3::new(0.5, 1.0, 0.25),
            DVec3::new(0.5, 0.0, 2.0),
        ];
        let d = tri_tri_distance(&t, &w);
        assert!((d - 0.25).abs() < 1e-12, "{d}");
        // Skew edges only: w's edge crosses over t's hypotenuse corner region.
        let e = [
            DVec3::new(1.0, 1.0, 0.5),
            DVec3::new(0.0, 0.0, 0.5),
            DVec3::new(0.5, 0.5, 3.0),
        ];
        // Its lowest edge runs 0.5 above the hypotenuse midpoint (0.5, 0.5) outside... the
        // segment passes over t's interior too (x = y ≤ 0.5): distance 0.5.
        assert!((tri_tri_distance(&t, &e) - 0.5).abs() < 1e-12);
        assert!(in_star_cell(
            DVec3::splat(0.25),
            &[
                [DVec3::ZERO, DVec3::Y, DVec3::X],
                [DVec3::ZERO, DVec3::X, DVec3::Z],
                [DVec3::X, DVec3::Y, DVec3::Z],
                [DVec3::ZERO, DVec3::Z, DVec3::Y]
            ],
            DVec3::splat(0.2)
        ));
        let unit_tet = [
            [DVec3::ZERO, DVec3::Y, DVec3::X],
            [DVec3::ZERO, DVec3::X, DVec3::Z],
            [DVec3::X, DVec3::Y, DVec3::Z],
            [DVec3::ZERO, DVec3::Z, DVec3::Y],
        ];
        assert!(!in_star_cell(
            DVec3::splat(0.25),
            &unit_tet,
            DVec3::splat(0.4)
        ));
        assert!(!in_star_cell(
            DVec3::splat(0.25),
            &unit_tet,
            DVec3::new(-0.01, 0.1, 0.1)
        ));
    }
}

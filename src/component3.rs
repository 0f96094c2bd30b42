//! A 3D component ready for hole cutting (thesis §2.2.1.2): the 3D sibling of
//! [`crate::component`]. Boundary shells found in the mesh itself (the outermost is the far
//! field or the overset's fringe, the inner ones are walls), wall piercing by x/y/z rays, an
//! auxiliary octree refined to the pierce spacing along the walls, to the outer shell's cell
//! size along the outer shell and along the bodies' medial surface, and the signed distances
//! to the walls and to the outer shell at its nodes.
//!
//! Everything here is in the component's own frame and depends on nothing but its mesh and
//! the options, so a component is prepared once per session.

use glam::DVec3;

use crate::auxgrid::medial3::{medial_targets, MedialOptions3};
use crate::auxgrid::octree::Octree;
use crate::auxgrid::piercing::Spacing;
use crate::auxgrid::piercing3::{pierce3, PiercePoint3};
use crate::auxgrid::GridOptions;
use crate::distance::signed3::signed_distance_3d;
use crate::distance::Inside;
use crate::kernels::Backend;
use crate::mesh::shells::{shells, Shell};
use crate::mesh::validate::{validate, FindingKind};
use crate::mesh::Mesh;
use crate::{Error, Result};

/// A closed boundary surface of a component, as triangles (quads split) over the mesh points.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// Triangles into the component mesh's points, oriented out of the fluid.
    pub triangles: Vec<[u32; 3]>,
    /// Marker names on the shell's boundary elements.
    pub markers: Vec<String>,
    /// Area of the shell.
    pub area: f64,
    /// Median edge length of the shell's faces.
    pub edge_length: f64,
}

/// A 3D component ready for hole cutting.
#[derive(Debug, Clone)]
pub struct Component3 {
    pub name: String,
    pub mesh: Mesh,
    /// The walls: every inner shell, each a body (a background may have none).
    pub walls: Vec<Surface>,
    /// The outer shell: far field (background) or fringe (overset).
    pub outer: Surface,
    /// Wall pierce points (facet ids index the concatenated wall triangles).
    pub pierce: Vec<PiercePoint3>,
    /// Pierce spacing used.
    pub spacing: f64,
    /// The auxiliary octree.
    pub tree: Octree,
    /// Per octree node: signed distance to the walls (negative inside a body; `+∞` when the
    /// component has no walls).
    pub distance: Vec<f64>,
    /// Per octree node: signed distance to the outer shell (positive inside the domain).
    pub outer_distance: Vec<f64>,
    /// How many refinement targets came from the medial surface.
    pub medial_targets: usize,
}

impl Component3 {
    /// Checks the mesh and finds its shells. Errors name the component: not 3D, an invalid
    /// mesh (the first `validate` finding: an inverted cell, a non-manifold face, ...), an
    /// open or non-manifold boundary shell.
    pub fn boundaries(mesh: Mesh, name: &str) -> Result<(Mesh, Surface, Vec<Surface>)> {
        let bad = |msg: String| Error::Component {
            component: name.to_string(),
            msg,
        };
        if mesh.dim != 3 {
            return Err(bad(format!(
                "is a {}D mesh; the 3D merge needs 3D meshes",
                mesh.dim
            )));
        }
        mesh.check_consistency().map_err(bad)?;
        if mesh.cells.is_empty() {
            return Err(bad("has no cells".into()));
        }
        let report = validate(&mesh);
        if let Some(f) = report.of_kind(FindingKind::Inverted).next() {
            return Err(bad(format!("has an inverted cell: {}", f.message)));
        }
        if let Some(f) = report.findings.first() {
            return Err(bad(format!(
                "is not a valid mesh ({:?}): {}",
                f.kind, f.message
            )));
        }
        let found = shells(&mesh).map_err(|e| bad(format!("boundary: {e}")))?;
        let mut outer = None;
        let mut walls = Vec::new();
        for s in &found {
            let surface = surface_of(&mesh, s);
            if s.outer {
                outer = Some(surface);
            } else {
                walls.push(surface);
            }
        }
        let outer = outer.ok_or_else(|| bad("has no outer boundary shell".into()))?;
        Ok((mesh, outer, walls))
    }

    /// Shells, pierce points, octree and distances (items 1–4 of thesis §2.1, in 3D).
    pub fn prepare(
        mesh: Mesh,
        name: &str,
        opts: &GridOptions,
        backend: Backend,
    ) -> Result<Component3> {
        let (mesh, outer, walls) = Self::boundaries(mesh, name)?;
        let bad = |msg: String| Error::Component {
            component: name.to_string(),
            msg,
        };
        let wall_tris: Vec<[u32; 3]> = walls.iter().flat_map(|w| w.triangles.clone()).collect();
        let spacing = |rule: Spacing, surfaces: &[&Surface]| -> f64 {
            match rule {
                Spacing::Fixed(h) => h,
                // Per-shell medians; the finest shell sets the spacing, as in 2D.
                Spacing::Median | Spacing::Min => surfaces
                    .iter()
                    .map(|s| s.edge_length)
                    .fold(f64::INFINITY, f64::min),
            }
        };
        let h_outer = spacing(opts.outer_spacing, &[&outer]);
        let h = if walls.is_empty() {
            h_outer
        } else {
            spacing(opts.wall_spacing, &walls.iter().collect::<Vec<_>>())
        };
        if !(h.is_finite() && h > 0.0 && h_outer.is_finite() && h_outer > 0.0) {
            return Err(bad(format!(
                "cannot choose an auxiliary-grid spacing (wall {h}, outer {h_outer})"
            )));
        }
        let points = &mesh.points;
        let pierce = if wall_tris.is_empty() {
            Vec::new()
        } else {
            pierce3(points, &wall_tris, h).map_err(|e| bad(format!("wall piercing: {e}")))?
        };
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for t in &outer.triangles {
            for &v in t {
                lo = lo.min(points[v as usize]);
                hi = hi.max(points[v as usize]);
            }
        }
        // Refinement targets: the walls at the pierce spacing, the outer shell at its own
        // cell size (it bounds D through the fringe term), the medial surface.
        let mut targets: Vec<(DVec3, f64)> = pierce.iter().map(|p| (p.point, h)).collect();
        for t in &outer.triangles {
            let c = (points[t[0] as usize] + points[t[1] as usize] + points[t[2] as usize]) / 3.0;
            targets.push((c, h_outer));
        }
        let mut medial_count = 0;
        if opts.medial && !pierce.is_empty() {
            let dt = backend.delaunay3().map_err(|e| {
                Error::from(e).in_stage(name, "medial-surface Delaunay (use --no-medial)")
            })?;
            let pts: Vec<DVec3> = pierce.iter().map(|p| p.point).collect();
            // Shell faces run outward from the cells, so a wall's normal points into its
            // body; the medial filter takes them out of the body.
            let normals: Vec<DVec3> = pierce.iter().map(|p| -p.normal).collect();
            let mopts = MedialOptions3 {
                threshold: opts.alpha_threshold,
                ..Default::default()
            };
            let m = medial_targets(&pts, &normals, h, lo, hi, &mopts, &*dt)
                .map_err(|e| Error::from(e).in_stage(name, "medial-surface Delaunay"))?;
            medial_count = m.len();
            targets.extend(m);
        }
        let tree = Octree::build(lo, hi, &targets, opts.max_leaves)
            .map_err(|e| bad(format!("auxiliary octree: {e}")))?;
        let cp = backend.closest_primitive()?;
        let distance = if wall_tris.is_empty() {
            vec![f64::INFINITY; tree.node_count()]
        } else {
            signed_distance_3d(points, &wall_tris, tree.nodes(), Inside::Negative, &*cp)
                .map_err(|e| Error::from(e).in_stage(name, "wall distance (closest primitive)"))?
        };
        let outer_distance = signed_distance_3d(
            points,
            &outer.triangles,
            tree.nodes(),
            Inside::Positive,
            &*cp,
        )
        .map_err(|e| Error::from(e).in_stage(name, "outer-shell distance (closest primitive)"))?;
        Ok(Component3 {
            name: name.to_string(),
            mesh,
            walls,
            outer,
            pierce,
            spacing: h,
            tree,
            distance,
            outer_distance,
            medial_targets: medial_count,
        })
    }

    pub fn has_walls(&self) -> bool {
        !self.walls.is_empty()
    }

    /// Every wall triangle, concatenated in wall order.
    pub fn wall_triangles(&self) -> Vec<[u32; 3]> {
        self.walls
            .iter()
            .flat_map(|w| w.triangles.iter().copied())
            .collect()
    }

    /// The centre of the bounding box of the component's bodies (of its outer shell when it
    /// has no walls): where a picture's default slice goes.
    pub fn body_centre(&self) -> DVec3 {
        let tris = if self.walls.is_empty() {
            self.outer.triangles.clone()
        } else {
            self.wall_triangles()
        };
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for t in &tris {
            for &v in t {
                lo = lo.min(self.mesh.points[v as usize]);
                hi = hi.max(self.mesh.points[v as usize]);
            }
        }
        (lo + hi) / 2.0
    }

    /// Whether the point (own frame) lies inside the outer shell, by the interpolated outer
    /// distance: the transfer's domain test, resolved to the outer shell's cell size.
    pub fn in_outer(&self, p: DVec3) -> bool {
        self.tree
            .trilinear(&self.outer_distance, p)
            .is_some_and(|d| d > 0.0)
    }
}

fn surface_of(mesh: &Mesh, s: &Shell) -> Surface {
    Surface {
        triangles: s.triangles(),
        markers: s.marker_names(mesh),
        area: s.area(&mesh.points),
        edge_length: s.median_edge_length(&mesh.points),
    }
}

//! The debug dump (`--debug-dir`): auxiliary quadtrees, region D and the blanked inputs of
//! each step as `.vtu` files for ParaView, in world coordinates.

use std::path::Path;

use super::{Merged, MergedMany};
use crate::component::{transform_mesh, Component, Placed, Rigid};
use crate::interface::{aux_debug_mesh, background_fields, region_mesh};
use crate::io::write_mesh;
use crate::mesh::{Field, Mesh};
use crate::Result;

/// An auxiliary grid for ParaView, in world coordinates.
fn placed_aux(c: &Component, r: &Rigid, fields: Option<&crate::interface::CutFields>) -> Mesh {
    transform_mesh(&aux_debug_mesh(c, fields), r)
}

/// Writes what ParaView users want to look at into `dir` (created if missing): each
/// auxiliary quadtree with its distance and criterion fields (`aux_background.vtu` for the
/// background's first part, `aux_background_NAME.vtu` for the components merged after it,
/// `aux_overset.vtu`), region D with the interface, and each input with a cell field `kept`
/// (1 kept, 0 removed), all in world coordinates; with a shared wall won by the overset,
/// `shared_wall.vtu` (the kept, degenerated and zipper edges). Every file name starts with
/// `prefix` (e.g. `step1_`).
pub fn write_debug(dir: &Path, prefix: &str, merged: &Merged) -> Result<()> {
    let cut_opts = &merged.cut_options;
    std::fs::create_dir_all(dir).map_err(|e| crate::Error::io(dir, e))?;
    let file = |name: &str| dir.join(format!("{prefix}{name}"));
    let cut = &merged.cut;
    let n = merged.components.len();
    let ov = Placed::new(&merged.components[n - 1], merged.placements[n - 1]);
    for j in 0..n - 1 {
        let (c, r) = (&merged.components[j], merged.placements[j]);
        let fields = background_fields(&Placed::new(c, r), &ov, cut_opts);
        let name = if j == 0 {
            "aux_background.vtu".to_string()
        } else {
            format!("aux_background_{}.vtu", c.name)
        };
        write_mesh(&placed_aux(c, &r, Some(&fields)), &file(&name))?;
    }
    write_mesh(
        &placed_aux(ov.component, &ov.rigid, Some(&cut.overset)),
        &file("aux_overset.vtu"),
    )?;
    write_mesh(&region_mesh(cut), &file("region_d.vtu"))?;
    let lines = &merged.outcome.shared_wall_lines;
    if !lines.is_empty() {
        write_mesh(&shared_wall_mesh(lines), &file("shared_wall.vtu"))?;
    }
    let blanked = &merged.outcome.blanked;
    for (mesh, keep, name) in [
        (
            &merged.background,
            &blanked.background.keep,
            "blanked_background.vtu",
        ),
        (
            &merged.overset,
            &blanked.overset.keep,
            "blanked_overset.vtu",
        ),
    ] {
        let mut m = crate::mesh::polysplit::split_polygons(mesh)?.0;
        m.cell_fields.push(Field {
            name: "kept".into(),
            components: 1,
            data: keep.iter().map(|&k| f64::from(u8::from(k))).collect(),
        });
        write_mesh(&m, &file(name))?;
    }
    Ok(())
}

/// A shared wall's pieces as line elements marked `kept`, `degenerated` and `zipper`.
fn shared_wall_mesh(lines: &[(&'static str, [glam::DVec2; 2])]) -> Mesh {
    let mut m = Mesh::new(2);
    for (what, [a, b]) in lines {
        let mk = m.marker_index(what, 1);
        let n = m.points.len() as u32;
        m.points.push(a.extend(0.0));
        m.points.push(b.extend(0.0));
        m.push_boundary(crate::mesh::CellKind::Line, &[n, n + 1], mk);
    }
    m
}

/// [`write_debug`] for every step of an N-component merge: `step1_*`, `step2_*`, ...
pub fn write_debug_many(dir: &Path, merged: &MergedMany) -> Result<()> {
    for (k, step) in merged.steps.iter().enumerate() {
        write_debug(dir, &format!("step{}_", k + 1), step)?;
    }
    Ok(())
}

// The 2D merge on small mutated meshes: the tiny real pair in tests/fixtures/fuzz/merge_base
// (a coarse background square and a cylinder's overset annulus), altered by the input's
// bytes, 4 per edit: [op, index (2 bytes), amount]. Edits move a point (x or y, by up to
// ±2 local spacings: cells fold, walls cross, points coincide), delete a cell, or shift or
// scale a whole component. A merge may fail, with an error; it must not panic or hang, and
// a mesh it returns must be consistent.
#![no_main]
use std::path::Path;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use overmend::io::read_mesh;
use overmend::kernels::Backend;
use overmend::merge::{merge_many, MergeOptions};
use overmend::mesh::{Cells, Mesh};

fn base() -> &'static [Mesh; 2] {
    static BASE: OnceLock<[Mesh; 2]> = OnceLock::new();
    BASE.get_or_init(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/fuzz/merge_base");
        [
            read_mesh(&dir.join("background.msh")).expect("fixture"),
            read_mesh(&dir.join("overset.msh")).expect("fixture"),
        ]
    })
}

fn delete_cell(m: &mut Mesh, victim: usize) {
    let mut cells = Cells::new();
    let mut marker = Vec::new();
    for (i, (k, n)) in m.cells.iter().enumerate() {
        if i != victim {
            cells.push(k, n);
            marker.push(m.cell_marker[i]);
        }
    }
    m.cells = cells;
    m.cell_marker = marker;
    m.cell_fields.clear();
}

fuzz_target!(|data: &[u8]| {
    let mut meshes = base().clone();
    // Spacing of each mesh: edits are relative to it.
    let h = [0.5, 0.15];
    for e in data.chunks_exact(4).take(16) {
        let which = (e[0] & 1) as usize;
        let idx = u16::from_le_bytes([e[1], e[2]]) as usize;
        let amount = e[3] as i8 as f64 / 64.0; // in [-2, 2)
        let m = &mut meshes[which];
        let np = m.points.len();
        match (e[0] >> 1) % 5 {
            0 => m.points[idx % np].x += amount * h[which],
            1 => m.points[idx % np].y += amount * h[which],
            2 => {
                let nc = m.cells.len();
                if nc > 1 {
                    delete_cell(m, idx % nc);
                }
            }
            3 => m.points.iter_mut().for_each(|p| p.x += amount * 2.0),
            _ => {
                let f = 2f64.powf(amount * 4.0);
                m.points.iter_mut().for_each(|p| *p *= f);
            }
        }
    }
    if meshes.iter().any(|m| m.check_consistency().is_err()) {
        return;
    }
    let [bg, ov] = meshes;
    let opts = MergeOptions {
        backend: Backend::Native,
        ..MergeOptions::default()
    };
    if let Ok(merged) = merge_many(vec![("bg".into(), bg), ("ov".into(), ov)], &opts) {
        merged
            .mesh()
            .check_consistency()
            .expect("a merged mesh is consistent");
    }
});

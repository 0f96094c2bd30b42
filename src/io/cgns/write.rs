//! CGNS writing (see the module doc of `io::cgns`).

use std::ffi::CString;
use std::os::raw::c_int;
use std::path::Path;

use super::{cgns_name, check, element_type, ffi, File, LOCK};
use crate::error::{Error, Result};
use crate::mesh::{CellKind, Mesh, NO_MARKER};

/// Writes `mesh` as a CGNS file of one zone, atomically (see the module doc): HDF5, or ADF
/// when the name ends in `.adf.cgns`.
pub fn write(mesh: &Mesh, path: &Path) -> Result<()> {
    write_zones(&[("Zone", mesh)], path)
}

/// Writes several meshes of one dimension as the zones of one CGNS file (an overset system:
/// background and near-body zones), atomically. Families are shared by name across zones.
pub fn write_zones(zones: &[(&str, &Mesh)], path: &Path) -> Result<()> {
    let Some(&(_, first)) = zones.first() else {
        return Err(Error::Unsupported(format!(
            "{}: no zone to write",
            path.display()
        )));
    };
    if let Some((name, m)) = zones.iter().find(|(_, m)| m.dim != first.dim) {
        return Err(Error::Unsupported(format!(
            "{}: zone '{name}' is {}D, the first is {}D: one base holds one dimension",
            path.display(),
            m.dim,
            first.dim
        )));
    }
    let mut names: Vec<String> = Vec::new();
    for (name, _) in zones {
        let n = cgns_name(name).to_string_lossy().into_owned();
        if names.contains(&n) {
            return Err(Error::Unsupported(format!(
                "{}: two zones named '{n}'",
                path.display()
            )));
        }
        names.push(n);
    }
    super::super::atomic_write_path(path, |tmp| {
        let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
        // `NAME.adf.cgns` asks for the older ADF layout, every other name for HDF5.
        let adf = path.file_name().is_some_and(|n| {
            n.to_string_lossy()
                .to_ascii_lowercase()
                .ends_with(".adf.cgns")
        });
        let kind = if adf {
            ffi::CG_FILE_ADF
        } else {
            ffi::CG_FILE_HDF5
        };
        // SAFETY: a plain setting of the library, before the file is opened.
        check(path, "set the file type", unsafe {
            ffi::cg_set_file_type(kind as c_int)
        })?;
        let file = File::open(tmp, ffi::CG_MODE_WRITE, path)?;
        let f = file.index;
        let dim = first.dim as c_int;
        let base = cgns_name("Base");
        let mut b = 0;
        // SAFETY (here and in write_zone): the file is open for writing; every array passed
        // holds as many values as the call's sizes say, and every name is NUL-terminated.
        check(path, "write base", unsafe {
            ffi::cg_base_write(f, base.as_ptr(), dim, dim, &mut b)
        })?;
        let mut families: Vec<String> = Vec::new();
        for ((_, mesh), zname) in zones.iter().zip(&names) {
            write_zone(path, f, b, zname, mesh, &mut families)?;
        }
        drop(file);
        Ok(())
    })
}

/// One zone of an open file.
fn write_zone(
    path: &Path,
    f: c_int,
    b: c_int,
    zname: &str,
    mesh: &Mesh,
    families: &mut Vec<String>,
) -> Result<()> {
    mesh.check_consistency().map_err(Error::InvalidMesh)?;
    if let Some(i) = mesh
        .cells
        .kinds()
        .iter()
        .position(|&k| k == CellKind::Polygon)
    {
        return Err(Error::Unsupported(format!(
            "{}: cell {i} is a polygon, which CGNS's fixed element types cannot hold (split \
             polygons first, e.g. write .msh and convert)",
            path.display()
        )));
    }
    let walls = super::super::wall_markers(mesh)?;
    let n_cells = mesh.cells.len();
    // Cell order in the file: by kind, each kind in mesh order (sections are contiguous).
    let mut order: Vec<usize> = (0..n_cells).collect();
    order.sort_by_key(|&c| (rank(mesh.cells.kind(c)), c));
    let mut by_marker: Vec<Vec<usize>> = vec![Vec::new(); mesh.markers.len() + 1];
    for (j, &m) in mesh.boundary_marker.iter().enumerate() {
        let slot = if m == NO_MARKER {
            mesh.markers.len()
        } else {
            m as usize
        };
        by_marker[slot].push(j);
    }
    {
        let zone = cgns_name(zname);
        let mut z = 0;
        let size = [mesh.points.len() as c_int, n_cells as c_int, 0];
        check(path, "write zone", unsafe {
            ffi::cg_zone_write(
                f,
                b,
                zone.as_ptr(),
                size.as_ptr(),
                ffi::ZoneType_t_Unstructured,
                &mut z,
            )
        })?;
        for (k, axis) in ["CoordinateX", "CoordinateY", "CoordinateZ"]
            .iter()
            .enumerate()
            .take(mesh.dim)
        {
            let data: Vec<f64> = mesh.points.iter().map(|p| p[k]).collect();
            let name = CString::new(*axis).expect("no NUL");
            let mut c = 0;
            check(path, &format!("write {axis}"), unsafe {
                ffi::cg_coord_write(
                    f,
                    b,
                    z,
                    ffi::DataType_t_RealDouble,
                    name.as_ptr(),
                    data.as_ptr().cast(),
                    &mut c,
                )
            })?;
        }
        let mut next = 1 as c_int;
        let mut section = |name: &str,
                           kind: CellKind,
                           elems: &mut dyn Iterator<Item = &[u32]>|
         -> Result<(c_int, c_int)> {
            let et = element_type(kind).expect("no polygon here");
            let mut conn: Vec<c_int> = Vec::new();
            let mut count = 0;
            for nodes in elems {
                conn.extend(nodes.iter().map(|&v| v as c_int + 1));
                count += 1;
            }
            let (start, end) = (next, next + count - 1);
            let sname = cgns_name(name);
            let mut s = 0;
            check(path, &format!("write section '{name}'"), unsafe {
                ffi::cg_section_write(
                    f,
                    b,
                    z,
                    sname.as_ptr(),
                    et,
                    start,
                    end,
                    0,
                    conn.as_ptr(),
                    &mut s,
                )
            })?;
            next = end + 1;
            Ok((start, end))
        };
        for kind in CELL_ORDER {
            let cells: Vec<usize> = order
                .iter()
                .copied()
                .filter(|&c| mesh.cells.kind(c) == kind)
                .collect();
            if !cells.is_empty() {
                section(
                    &format!("{} cells", kind.name()),
                    kind,
                    &mut cells.iter().map(|&c| mesh.cells.nodes(c)),
                )?;
            }
        }
        let location = if mesh.dim == 3 {
            ffi::GridLocation_t_FaceCenter
        } else {
            ffi::GridLocation_t_EdgeCenter
        };
        for (slot, faces) in by_marker.iter().enumerate() {
            if faces.is_empty() {
                continue;
            }
            let name = mesh
                .markers
                .get(slot)
                .map_or("unnamed", |m| m.name.as_str());
            let mut range: Option<(c_int, c_int)> = None;
            for kind in [CellKind::Line, CellKind::Triangle, CellKind::Quad] {
                let of_kind: Vec<usize> = faces
                    .iter()
                    .copied()
                    .filter(|&j| mesh.boundary.kind(j) == kind)
                    .collect();
                if of_kind.is_empty() {
                    continue;
                }
                let label = format!("{name} {}", kind.name());
                let (s, e) = section(
                    &label,
                    kind,
                    &mut of_kind.iter().map(|&j| mesh.boundary.nodes(j)),
                )?;
                range = Some(range.map_or((s, e), |(s0, _)| (s0, e)));
            }
            let Some((s, e)) = range else { continue };
            let wall = walls.get(slot).copied().unwrap_or(false);
            let bctype = if wall {
                ffi::BCType_t_BCWall
            } else {
                ffi::BCType_t_BCFarfield
            };
            let fam = cgns_name(name);
            let fam_text = fam.to_string_lossy().into_owned();
            if !families.contains(&fam_text) {
                let mut fi = 0;
                check(path, &format!("write family '{name}'"), unsafe {
                    ffi::cg_family_write(f, b, fam.as_ptr(), &mut fi)
                })?;
                let mut fb = 0;
                let fbname = CString::new("FamBC").expect("no NUL");
                check(path, &format!("write family BC of '{name}'"), unsafe {
                    ffi::cg_fambc_write(f, b, fi, fbname.as_ptr(), bctype, &mut fb)
                })?;
                families.push(fam_text);
            }
            let pts = [s, e];
            let mut bc = 0;
            check(path, &format!("write BC '{name}'"), unsafe {
                ffi::cg_boco_write(
                    f,
                    b,
                    z,
                    fam.as_ptr(),
                    ffi::BCType_t_FamilySpecified,
                    ffi::PointSetType_t_PointRange,
                    2,
                    pts.as_ptr(),
                    &mut bc,
                )
            })?;
            check(path, &format!("BC '{name}' location"), unsafe {
                ffi::cg_boco_gridlocation_write(f, b, z, bc, location)
            })?;
            let bc_path = CString::new(format!("/Base/{zname}/ZoneBC/{}", fam.to_string_lossy()))
                .expect("no NUL");
            check(path, &format!("BC '{name}' family"), unsafe {
                ffi::cg_gopath(f, bc_path.as_ptr())
            })?;
            check(path, &format!("BC '{name}' family name"), unsafe {
                ffi::cg_famname_write(fam.as_ptr())
            })?;
        }
        if !mesh.cell_fields.is_empty() {
            let sol = CString::new("FlowSolution").expect("no NUL");
            let mut s = 0;
            check(path, "write solution", unsafe {
                ffi::cg_sol_write(
                    f,
                    b,
                    z,
                    sol.as_ptr(),
                    ffi::GridLocation_t_CellCenter,
                    &mut s,
                )
            })?;
            for field in &mesh.cell_fields {
                for comp in 0..field.components {
                    let data: Vec<f64> = order
                        .iter()
                        .map(|&c| field.data[c * field.components + comp])
                        .collect();
                    let fname = if field.components == 1 {
                        cgns_name(&field.name)
                    } else {
                        cgns_name(&format!("{}_{comp}", field.name))
                    };
                    let mut fi = 0;
                    check(path, &format!("write field '{}'", field.name), unsafe {
                        ffi::cg_field_write(
                            f,
                            b,
                            z,
                            s,
                            ffi::DataType_t_RealDouble,
                            fname.as_ptr(),
                            data.as_ptr().cast(),
                            &mut fi,
                        )
                    })?;
                }
            }
        }
    }
    Ok(())
}

/// The order of the cell sections (and so of the cells in the file).
const CELL_ORDER: [CellKind; 6] = [
    CellKind::Triangle,
    CellKind::Quad,
    CellKind::Tetra,
    CellKind::Pyramid,
    CellKind::Prism,
    CellKind::Hexahedron,
];

fn rank(kind: CellKind) -> usize {
    CELL_ORDER
        .iter()
        .position(|&k| k == kind)
        .unwrap_or(CELL_ORDER.len())
}

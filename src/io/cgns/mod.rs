//! CGNS (`.cgns`, HDF5 or ADF) through Debian's CGNS 3.4 C library, bound by bindgen
//! ([`ffi`], private): the safe reader ([`read`], [`read_zones`]) and writer ([`write`]).
//!
//! - **Read**: the first base; unstructured zones with element sections of every fixed type
//!   overmend holds (BAR_2, TRI_3, QUAD_4, TETRA_4, PYRA_5, PENTA_6, HEXA_8) and MIXED ones;
//!   structured zones as quadrilaterals (2D) or hexahedra (3D), their six sides as boundary
//!   faces. Cells are the elements of the base's cell dimension; elements one dimension
//!   lower are boundary elements, marked by the boundary condition that names them (its
//!   family name when it has one, else its own name; element- or face-centred point sets,
//!   or vertex point sets that cover all of an element's nodes; structured BCs by their ijk
//!   range), else by their section's (zone side's) name. Cell-centred and vertex
//!   `FlowSolution` fields become cell and point fields. Several zones read as one mesh
//!   weld their coincident points (bit-equal coordinates, as zone interfaces are written)
//!   and drop the boundary faces that become interior; [`read_zones`] keeps one mesh per
//!   zone (`merge --zones-as-components`).
//! - **Write**: one base and one unstructured zone, HDF5 (ADF for a name ending in
//!   `.adf.cgns`); one section per cell kind (volume
//!   elements first, so element numbers 1..N are the cells in that order), then per marker
//!   one section per face kind, each marker a family (`FamilyBC` wall for walls, the markers
//!   on the boundary around a body, else far field) and a face-centred BC over its element
//!   range naming the family; every cell field (`origin`) as cell-centred `FlowSolution`
//!   data. Written to a temporary file and renamed, like every output.
//!
//! Node order is CGNS's, which is overmend's for every kind (CGNS's PENTA_6 is gmsh's prism,
//! not VTK's wedge). NGON_n/NFACE_n (polyhedral) sections are refused by name. The library
//! keeps global state and is not thread-safe: every call holds one process-wide lock.

mod ffi;
mod read;
mod write;

use std::ffi::{CStr, CString};
use std::os::raw::c_int;
use std::path::Path;
use std::sync::Mutex;

use crate::error::{Error, Result};
use crate::mesh::CellKind;

pub use read::{read, read_zones};
pub use write::{write, write_zones};

/// Serializes the library's use (it has process-wide state: open files, the error text).
static LOCK: Mutex<()> = Mutex::new(());

/// The library's last error message.
fn last_error() -> String {
    // SAFETY: cg_get_error returns a pointer to a static NUL-terminated buffer.
    unsafe {
        let p = ffi::cg_get_error();
        if p.is_null() {
            String::new()
        } else {
            CStr::from_ptr(p).to_string_lossy().into_owned()
        }
    }
}

/// A call's status as a named error: the file, what was being done, the library's text.
fn check(path: &Path, what: &str, status: c_int) -> Result<()> {
    if status == ffi::CG_OK as c_int {
        Ok(())
    } else {
        Err(Error::parse(
            path,
            None,
            format!("CGNS: {what}: {}", last_error()),
        ))
    }
}

/// HDF5 (1.10, under CGNS) `flock`s every file it opens, and its descriptors are inherited by
/// child processes that any thread forks meanwhile (HDF5 does not open with close-on-exec):
/// such a child, e.g. a checker started by a test, keeps the lock for its whole life, and a
/// later open of the same file then fails ("cgio_open_file: File-open error"). overmend opens
/// each file once, under [`LOCK`], and renames its outputs into place itself, so HDF5's
/// locks protect nothing here: they are switched off (HDF5's own `HDF5_USE_FILE_LOCKING`),
/// unless the environment already says otherwise.
fn avoid_hdf5_file_locks() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("HDF5_USE_FILE_LOCKING").is_none() {
            std::env::set_var("HDF5_USE_FILE_LOCKING", "FALSE");
        }
    });
}

/// An open file, closed when dropped.
struct File {
    index: c_int,
}

impl File {
    fn open(path: &Path, mode: u32, shown: &Path) -> Result<File> {
        avoid_hdf5_file_locks();
        let name = CString::new(path.as_os_str().as_encoded_bytes())
            .map_err(|_| Error::parse(shown, None, "CGNS: the file name holds a NUL byte"))?;
        let mut index = 0;
        // SAFETY: name is NUL-terminated; index is written by the call.
        let status = unsafe { ffi::cg_open(name.as_ptr(), mode as c_int, &mut index) };
        check(shown, "open", status)?;
        Ok(File { index })
    }
}

impl Drop for File {
    fn drop(&mut self) {
        // SAFETY: index came from cg_open and is closed once.
        unsafe {
            ffi::cg_close(self.index);
        }
    }
}

/// A NUL-terminated name buffer as the library fills it (names are at most 32 characters).
fn name_buf() -> [std::os::raw::c_char; 64] {
    [0; 64]
}

fn name_of(buf: &[std::os::raw::c_char]) -> String {
    // SAFETY: the library NUL-terminates the names it writes; the buffer is zeroed first.
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .trim()
        .to_string()
}

/// A CGNS name: at most 32 bytes, no '/'.
fn cgns_name(s: &str) -> CString {
    let mut n: String = s.chars().map(|c| if c == '/' { '_' } else { c }).collect();
    while n.len() > 32 {
        n.pop();
    }
    if n.is_empty() {
        n = "unnamed".into();
    }
    CString::new(n.replace('\0', "_")).expect("no NUL left")
}

/// The CGNS element type of a kind, and back.
fn element_type(kind: CellKind) -> Option<ffi::ElementType_t> {
    Some(match kind {
        CellKind::Line => ffi::ElementType_t_BAR_2,
        CellKind::Triangle => ffi::ElementType_t_TRI_3,
        CellKind::Quad => ffi::ElementType_t_QUAD_4,
        CellKind::Tetra => ffi::ElementType_t_TETRA_4,
        CellKind::Pyramid => ffi::ElementType_t_PYRA_5,
        CellKind::Prism => ffi::ElementType_t_PENTA_6,
        CellKind::Hexahedron => ffi::ElementType_t_HEXA_8,
        CellKind::Polygon => return None,
    })
}

fn kind_of(t: ffi::ElementType_t) -> Option<CellKind> {
    Some(match t {
        ffi::ElementType_t_BAR_2 => CellKind::Line,
        ffi::ElementType_t_TRI_3 => CellKind::Triangle,
        ffi::ElementType_t_QUAD_4 => CellKind::Quad,
        ffi::ElementType_t_TETRA_4 => CellKind::Tetra,
        ffi::ElementType_t_PYRA_5 => CellKind::Pyramid,
        ffi::ElementType_t_PENTA_6 => CellKind::Prism,
        ffi::ElementType_t_HEXA_8 => CellKind::Hexahedron,
        _ => return None,
    })
}

/// The library's name of an element type (for errors).
fn type_name(t: ffi::ElementType_t) -> String {
    // SAFETY: cg_ElementTypeName returns a static string for any value.
    unsafe {
        let p = ffi::cg_ElementTypeName(t);
        if p.is_null() {
            format!("element type {t}")
        } else {
            CStr::from_ptr(p).to_string_lossy().into_owned()
        }
    }
}

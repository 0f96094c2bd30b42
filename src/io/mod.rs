//! Mesh formats: gmsh `.msh` (2.2 and 4.1), VTK legacy `.vtk` and XML `.vtu`, SU2 `.su2`,
//! AFLR3 `.ugrid` (3D, with `.mapbc`), and OpenFOAM polyMesh case folders. Formats are picked by extension (a folder is a
//! polyMesh). Writes go to a temporary file in the target folder that
//! is renamed on success, so a failed run never leaves a half-written mesh; an
//! [`OutputBatch`] makes several outputs all-or-nothing, and [`crate::signals`] removes the
//! temporary files of a run interrupted by SIGINT/SIGTERM.

use std::cell::RefCell;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::error::{Error, Result};
pub use crate::mesh::Mesh;
use crate::signals;

#[cfg(feature = "cgns")]
pub mod cgns;
pub mod foam;
pub mod gmsh;
pub mod stl;
pub mod su2;
pub mod ugrid;
pub mod vtk;

/// A mesh format, chosen by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// gmsh 4.1 (ASCII when written).
    Gmsh41,
    /// gmsh 2.2 (ASCII when written).
    Gmsh22,
    VtkLegacy,
    Vtu,
    Su2,
    /// OpenFOAM `constant/polyMesh` (or its case folder): a directory, read only.
    FoamPolyMesh,
    /// AFLR3 `.ugrid` (with its `.mapbc`) in the variant the name gives (`.b8.ugrid`, ...).
    Ugrid(ugrid::UgridKind),
    /// CGNS (HDF5 written; HDF5 or ADF read), through the CGNS library (feature `cgns`).
    Cgns,
}

impl Format {
    /// `.msh` means gmsh 4.1 for writing; reading detects the version from the file. An
    /// OpenFOAM case is a folder: an existing one, a path ending in `/`, or one ending in
    /// `constant/polyMesh`.
    pub fn from_path(path: &Path) -> Result<Self> {
        let slash = path.as_os_str().to_string_lossy().ends_with('/');
        if path.is_dir() || slash || path.file_name().is_some_and(|n| n == "polyMesh") {
            return Ok(Format::FoamPolyMesh);
        }
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("msh") => Ok(Format::Gmsh41),
            Some("vtk") => Ok(Format::VtkLegacy),
            Some("vtu") => Ok(Format::Vtu),
            Some("su2") => Ok(Format::Su2),
            Some("ugrid") => Ok(Format::Ugrid(ugrid::kind_of(path)?)),
            Some("cgns") => Ok(Format::Cgns),
            _ => Err(Error::UnknownFormat {
                file: path.to_path_buf(),
            }),
        }
    }
}

/// Reads a mesh, format by extension (gmsh version and ASCII/binary from the file itself).
/// The result has passed [`Mesh::check_consistency`].
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    let mesh = match Format::from_path(path)? {
        Format::Gmsh41 | Format::Gmsh22 => gmsh::read(path)?,
        Format::VtkLegacy => vtk::read_legacy(path)?,
        Format::Vtu => vtk::read_vtu(path)?,
        Format::Su2 => su2::read(path)?,
        Format::FoamPolyMesh => foam::read(path)?,
        Format::Ugrid(_) => ugrid::read(path)?,
        Format::Cgns => read_cgns(path)?,
    };
    mesh.check_consistency()
        .map_err(|msg| Error::parse(path, None, msg))?;
    Ok(mesh)
}

/// Each zone of a CGNS file as its own mesh, named after the zone (for `merge
/// --zones-as-components`); every check of [`read_mesh`] on each.
pub fn read_zones(path: &Path) -> Result<Vec<(String, Mesh)>> {
    #[cfg(feature = "cgns")]
    {
        let zones = cgns::read_zones(path)?;
        for (_, m) in &zones {
            m.check_consistency()
                .map_err(|msg| Error::parse(path, None, msg))?;
        }
        Ok(zones)
    }
    #[cfg(not(feature = "cgns"))]
    {
        Err(no_cgns(path))
    }
}

#[cfg(feature = "cgns")]
fn read_cgns(path: &Path) -> Result<Mesh> {
    cgns::read(path)
}

#[cfg(feature = "cgns")]
fn write_cgns(mesh: &Mesh, path: &Path) -> Result<()> {
    cgns::write(mesh, path)
}

#[cfg(not(feature = "cgns"))]
fn no_cgns(path: &Path) -> Error {
    Error::Unsupported(format!(
        "{}: this overmend was built without CGNS (the `cgns` feature, Debian libcgns-dev)",
        path.display()
    ))
}

#[cfg(not(feature = "cgns"))]
fn read_cgns(path: &Path) -> Result<Mesh> {
    Err(no_cgns(path))
}

#[cfg(not(feature = "cgns"))]
fn write_cgns(_: &Mesh, path: &Path) -> Result<()> {
    Err(no_cgns(path))
}

/// Reads a mesh already in memory, format by the extension of `path`, which only names the
/// file in errors (fuzzing and tests). Same checks as [`read_mesh`].
pub fn read_mesh_bytes(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let mesh = match Format::from_path(path)? {
        Format::Gmsh41 | Format::Gmsh22 => gmsh::read_bytes(bytes, path)?,
        Format::VtkLegacy => vtk::read_legacy_bytes(bytes, path)?,
        Format::Vtu => vtk::read_vtu_bytes(bytes, path)?,
        Format::Su2 => su2::read_bytes(bytes, path)?,
        Format::Ugrid(_) => ugrid::read_bytes(bytes, path, None)?,
        // The CGNS library opens files itself: fuzzing goes through a file.
        Format::Cgns => {
            return Err(Error::Unsupported(format!(
                "{}: a CGNS file is read from disk",
                path.display()
            )))
        }
        // A folder of five files: foam::read_files takes them as bytes.
        Format::FoamPolyMesh => {
            return Err(Error::Unsupported(format!(
                "{}: a polyMesh folder is read from disk (or by io::foam::read_files)",
                path.display()
            )))
        }
    };
    mesh.check_consistency()
        .map_err(|msg| Error::parse(path, None, msg))?;
    Ok(mesh)
}

/// Writes a mesh, format by extension (`.msh` as gmsh 4.1), atomically.
pub fn write_mesh(mesh: &Mesh, path: &Path) -> Result<()> {
    write_mesh_as(mesh, path, Format::from_path(path)?)
}

/// Writes a mesh in the given format, atomically.
pub fn write_mesh_as(mesh: &Mesh, path: &Path, format: Format) -> Result<()> {
    mesh.check_consistency().map_err(Error::InvalidMesh)?;
    match format {
        Format::Gmsh41 => atomic_write(path, |w| gmsh::write(mesh, w, gmsh::Version::V41)),
        Format::Gmsh22 => atomic_write(path, |w| gmsh::write(mesh, w, gmsh::Version::V22)),
        Format::VtkLegacy => atomic_write(path, |w| vtk::write_legacy(mesh, w)),
        Format::Vtu => atomic_write(path, |w| vtk::write_vtu(mesh, w)),
        Format::Su2 => atomic_write(path, |w| su2::write(mesh, w)),
        // Two files (the grid and its .mapbc), written together.
        Format::Ugrid(_) => ugrid::write(mesh, path),
        Format::Cgns => write_cgns(mesh, path),
        Format::FoamPolyMesh => foam::write::write_polymesh(mesh, path),
    }
}

/// Writes through `body` into a temporary file `.NAME.PID.K.tmp` beside `path`, then renames
/// it over `path` (rename is atomic in one folder: readers see the old file or the whole new
/// one). On any error the temporary file is removed and `path` is untouched. The temporary
/// file is registered with [`crate::signals`], so SIGINT/SIGTERM removes it. Inside an
/// [`OutputBatch`] on this thread the rename waits for [`OutputBatch::commit`].
pub fn atomic_write(
    path: &Path,
    body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = temp_path(path);
    let result = (|| {
        let file = signals::create_temp(&tmp)?;
        let mut w = BufWriter::new(file);
        body(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()
    })();
    if let Err(e) = result {
        signals::discard(std::slice::from_ref(&tmp));
        // Writers report a mesh the format cannot hold (polygons in gmsh, ...) as InvalidInput.
        return Err(if e.kind() == std::io::ErrorKind::InvalidInput {
            Error::Unsupported(format!("{}: {e}", path.display()))
        } else {
            Error::io(path, e)
        });
    }
    rename_into_place(tmp, path)
}

/// [`atomic_write`] for a writer that needs a file name rather than a stream (a C library
/// that opens the file itself, as CGNS does): `body` writes the temporary path it is given,
/// which is renamed over `path` on success (or at the open batch's commit) and removed on
/// failure.
#[cfg_attr(not(feature = "cgns"), allow(dead_code))]
pub(crate) fn atomic_write_path(path: &Path, body: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = temp_path(path);
    // Registered with the signal handler first, so an interrupt removes what body writes.
    drop(signals::create_temp(&tmp).map_err(|e| Error::io(path, e))?);
    if let Err(e) = body(&tmp) {
        signals::discard(std::slice::from_ref(&tmp));
        return Err(e);
    }
    rename_into_place(tmp, path)
}

/// Which markers are walls, for the formats that type their patches (OpenFOAM, CGNS): a
/// marker on a boundary loop (2D) or shell (3D) other than the outer one (around a body),
/// and not also on the outer one.
pub(crate) fn wall_markers(mesh: &Mesh) -> Result<Vec<bool>> {
    let mut on_wall = vec![false; mesh.markers.len()];
    let mut on_outer = vec![false; mesh.markers.len()];
    let index = |name: &str| mesh.markers.iter().position(|m| m.name == name);
    if mesh.dim == 2 {
        for l in &crate::mesh::validate(mesh).loops {
            for name in &l.markers {
                if let Some(k) = index(name) {
                    if l.outer {
                        on_outer[k] = true;
                    } else {
                        on_wall[k] = true;
                    }
                }
            }
        }
    } else {
        let shells = crate::mesh::shells::shells(mesh).map_err(Error::InvalidMesh)?;
        for (s, shell) in shells.iter().enumerate() {
            for name in shell.marker_names(mesh) {
                if let Some(k) = index(&name) {
                    if s == 0 {
                        on_outer[k] = true;
                    } else {
                        on_wall[k] = true;
                    }
                }
            }
        }
    }
    Ok(on_wall
        .iter()
        .zip(&on_outer)
        .map(|(&w, &o)| w && !o)
        .collect())
}

/// Renames a written temporary file over `path`, or, inside an open [`OutputBatch`] on this
/// thread, leaves the rename to its commit.
fn rename_into_place(tmp: PathBuf, path: &Path) -> Result<()> {
    let pair = (tmp, path.to_path_buf());
    let deferred = BATCH.with(|b| match b.borrow_mut().as_mut() {
        Some(pending) => {
            pending.push(pair.clone());
            true
        }
        None => false,
    });
    if deferred {
        return Ok(());
    }
    signals::commit(std::slice::from_ref(&pair)).map_err(|(file, e)| Error::io(file, e))
}

thread_local! {
    /// The renames an open [`OutputBatch`] on this thread waits to make.
    static BATCH: RefCell<Option<Vec<(PathBuf, PathBuf)>>> = const { RefCell::new(None) };
}

/// All-or-nothing outputs: while a batch is open, [`atomic_write`] on this thread writes its
/// temporary file but defers the rename; [`OutputBatch::commit`] renames them all under the
/// signal handler's lock, so an interrupted run leaves every output or none. Dropping the
/// batch without committing (an error on the way, `?`) removes its temporary files, so a run
/// that fails after writing the mesh but before its picture leaves neither. A batch begun
/// while another is open on the thread joins it (the outer one commits).
#[derive(Debug)]
pub struct OutputBatch {
    owner: bool,
    /// Not Send: the pending list is this thread's.
    _thread: std::marker::PhantomData<*const ()>,
}

impl OutputBatch {
    pub fn begin() -> OutputBatch {
        let owner = BATCH.with(|b| {
            let mut b = b.borrow_mut();
            let fresh = b.is_none();
            if fresh {
                *b = Some(Vec::new());
            }
            fresh
        });
        OutputBatch {
            owner,
            _thread: std::marker::PhantomData,
        }
    }

    /// Renames every output written since [`OutputBatch::begin`] into place, in write order.
    pub fn commit(mut self) -> Result<()> {
        if !self.owner {
            return Ok(());
        }
        self.owner = false;
        let pending = BATCH.with(|b| b.borrow_mut().take()).unwrap_or_default();
        signals::commit(&pending).map_err(|(file, e)| Error::io(file, e))
    }
}

impl Drop for OutputBatch {
    fn drop(&mut self) {
        if self.owner {
            let pending = BATCH.with(|b| b.borrow_mut().take()).unwrap_or_default();
            let tmps: Vec<PathBuf> = pending.into_iter().map(|(t, _)| t).collect();
            signals::discard(&tmps);
        }
    }
}

fn temp_path(path: &Path) -> PathBuf {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let k = COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}.{k}.tmp", std::process::id()))
}

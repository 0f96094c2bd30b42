//! Mesh formats: gmsh `.msh` (2.2 and 4.1), VTK legacy `.vtk` and XML `.vtu`, SU2 `.su2`.
//! Formats are picked by extension. Writes go to a temporary file in the target folder that
//! is renamed on success, so a failed run never leaves a half-written mesh.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::mesh::Mesh;

pub mod gmsh;
pub mod su2;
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
}

impl Format {
    /// `.msh` means gmsh 4.1 for writing; reading detects the version from the file.
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("msh") => Ok(Format::Gmsh41),
            Some("vtk") => Ok(Format::VtkLegacy),
            Some("vtu") => Ok(Format::Vtu),
            Some("su2") => Ok(Format::Su2),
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
    };
    mesh.check_consistency()
        .map_err(|msg| Error::parse(path, None, msg))?;
    Ok(mesh)
}

/// Reads a mesh already in memory, format by the extension of `path`, which only names the
/// file in errors (fuzzing and tests). Same checks as [`read_mesh`].
pub fn read_mesh_bytes(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let mesh = match Format::from_path(path)? {
        Format::Gmsh41 | Format::Gmsh22 => gmsh::read_bytes(bytes, path)?,
        Format::VtkLegacy => vtk::read_legacy_bytes(bytes, path)?,
        Format::Vtu => vtk::read_vtu_bytes(bytes, path)?,
        Format::Su2 => su2::read_bytes(bytes, path)?,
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
    }
}

/// Writes through `body` into `path.<pid>.tmp` beside `path`, then renames it over `path`.
/// On any error the temporary file is removed and `path` is untouched.
pub fn atomic_write(
    path: &Path,
    body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = temp_path(path);
    let result = (|| {
        let file = File::create(&tmp)?;
        let mut w = BufWriter::new(file);
        body(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        // Writers report a mesh the format cannot hold (polygons in gmsh, ...) as InvalidInput.
        if e.kind() == std::io::ErrorKind::InvalidInput {
            Error::Unsupported(format!("{}: {e}", path.display()))
        } else {
            Error::io(path, e)
        }
    })
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

//! VTK legacy `.vtk` and XML `.vtu` (UnstructuredGrid) through vtkio.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::mesh::Mesh;

pub fn read_legacy(path: &Path) -> Result<Mesh> {
    Err(Error::Unsupported(format!(
        "{}: VTK reader not written yet",
        path.display()
    )))
}

pub fn read_vtu(path: &Path) -> Result<Mesh> {
    Err(Error::Unsupported(format!(
        "{}: VTU reader not written yet",
        path.display()
    )))
}

pub fn write_legacy(_mesh: &Mesh, _w: &mut dyn Write) -> std::io::Result<()> {
    Err(std::io::Error::other("VTK writer not written yet"))
}

pub fn write_vtu(_mesh: &Mesh, _w: &mut dyn Write) -> std::io::Result<()> {
    Err(std::io::Error::other("VTU writer not written yet"))
}

//! SU2 native `.su2` (ASCII), with boundary markers.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::mesh::Mesh;

pub fn read(path: &Path) -> Result<Mesh> {
    Err(Error::Unsupported(format!(
        "{}: SU2 reader not written yet",
        path.display()
    )))
}

pub fn write(_mesh: &Mesh, _w: &mut dyn Write) -> std::io::Result<()> {
    Err(std::io::Error::other("SU2 writer not written yet"))
}

//! gmsh `.msh` 2.2 and 4.1: ASCII read/write, binary read.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::mesh::Mesh;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Version {
    V22,
    V41,
}

pub fn read(path: &Path) -> Result<Mesh> {
    Err(Error::Unsupported(format!(
        "{}: gmsh reader not written yet",
        path.display()
    )))
}

pub fn write(_mesh: &Mesh, _w: &mut dyn Write, _version: Version) -> std::io::Result<()> {
    Err(std::io::Error::other("gmsh writer not written yet"))
}

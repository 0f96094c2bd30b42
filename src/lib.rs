//! overmend: mends overlapping (overset, "Chimera") CFD meshes into one conformal
//! unstructured mesh, after G. Abbruzzese's thesis (UPM, 2018), chapter 2.
//!
//! Stages (see `ARCHITECTURE.md`): [`mesh`] model and invariant checker, [`io`] formats,
//! [`quality`] report, [`kernels`] geometric kernels (CGAL, TetGen, native). The pipeline
//! stages (auxiliary grid, wall distance, interface, hole cutting, gap filling) build on these.

pub mod auxgrid;
pub mod case;
pub mod component;
pub mod component3;
pub mod distance;
pub mod error;
pub mod foam;
pub mod gapfill;
pub mod geometry;
pub mod holecut;
pub mod interface;
pub mod io;
pub mod kernels;
pub mod merge;
pub mod mesh;
pub(crate) mod par;
pub mod picture;
pub mod quality;
pub mod resources;
pub mod selftest;
pub mod sharedwall;
pub mod signals;

pub use error::{Error, KernelError, Result};
pub use mesh::{CellKind, Cells, Field, Marker, Mesh};

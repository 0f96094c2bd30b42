//! CGNS reading (see the module doc of `io::cgns`).

use std::os::raw::c_int;
use std::path::Path;

use glam::DVec3;

use super::{check, ffi, kind_of, name_buf, name_of, type_name, File, LOCK};
use crate::error::{Error, Result};
use crate::geometry::FastMap;
use crate::mesh::{CellKind, Field, Mesh, NO_MARKER};

/// Reads every zone of the file's first base as one mesh (coincident zone-interface points
/// welded, see the module doc).
pub fn read(path: &Path) -> Result<Mesh> {
    let zones = read_zones(path)?;
    if zones.len() == 1 {
        return Ok(zones.into_iter().next().expect("one zone").1);
    }
    Ok(weld(zones.into_iter().map(|(_, m)| m).collect()))
}

/// Reads each zone of the file's first base as its own mesh, with the zone's name.
pub fn read_zones(path: &Path) -> Result<Vec<(String, Mesh)>> {
    let _guard = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let file = File::open(path, ffi::CG_MODE_READ, path)?;
    let f = file.index;
    let mut nbases = 0;
    // SAFETY: every call below passes the open file's index and buffers of the sizes the
    // CGNS API documents (names: 33 bytes; arrays sized from the counts it returned).
    check(path, "count bases", unsafe {
        ffi::cg_nbases(f, &mut nbases)
    })?;
    if nbases < 1 {
        return Err(Error::parse(path, None, "CGNS: the file has no base"));
    }
    let (mut base_name, mut cell_dim, mut phys_dim) = (name_buf(), 0, 0);
    check(path, "read base 1", unsafe {
        ffi::cg_base_read(f, 1, base_name.as_mut_ptr(), &mut cell_dim, &mut phys_dim)
    })?;
    let base_name = name_of(&base_name);
    if !(cell_dim == 2 || cell_dim == 3) {
        return Err(Error::parse(
            path,
            None,
            format!("CGNS: base '{base_name}' has cell dimension {cell_dim}; overmend reads 2D and 3D meshes"),
        ));
    }
    let mut nzones = 0;
    check(path, "count zones", unsafe {
        ffi::cg_nzones(f, 1, &mut nzones)
    })?;
    if nzones < 1 {
        return Err(Error::parse(
            path,
            None,
            format!("CGNS: base '{base_name}' has no zone"),
        ));
    }
    let ctx = Ctx {
        path,
        f,
        base_name,
        cell_dim: cell_dim as usize,
        phys_dim: phys_dim as usize,
    };
    (1..=nzones).map(|z| ctx.zone(z)).collect()
}

struct Ctx<'a> {
    path: &'a Path,
    f: c_int,
    base_name: String,
    cell_dim: usize,
    phys_dim: usize,
}

/// A boundary condition as read: its marker name, point set type, location and points.
type Bc = (String, ffi::PointSetType_t, ffi::GridLocation_t, Vec<c_int>);

/// What an element number of an unstructured zone became.
#[derive(Clone, Copy)]
enum Target {
    Cell,
    Face(usize),
    Skip,
}

impl Ctx<'_> {
    fn err(&self, zone: &str, msg: String) -> Error {
        Error::parse(self.path, None, format!("CGNS zone '{zone}': {msg}"))
    }

    fn zone(&self, z: c_int) -> Result<(String, Mesh)> {
        let (path, f) = (self.path, self.f);
        let mut zt = 0;
        check(path, "zone type", unsafe {
            ffi::cg_zone_type(f, 1, z, &mut zt)
        })?;
        let mut name = name_buf();
        let mut size = [0 as c_int; 9];
        check(path, "read zone", unsafe {
            ffi::cg_zone_read(f, 1, z, name.as_mut_ptr(), size.as_mut_ptr())
        })?;
        let zname = name_of(&name);
        let mut mesh = match zt {
            ffi::ZoneType_t_Unstructured => self.unstructured(z, &zname, size)?,
            ffi::ZoneType_t_Structured => self.structured(z, &zname, size)?,
            other => {
                return Err(self.err(
                    &zname,
                    format!("zone type {other} is neither structured nor unstructured"),
                ))
            }
        };
        let m = mesh.marker_index(&zname, self.cell_dim);
        mesh.cell_marker.iter_mut().for_each(|c| *c = m);
        let structured = (zt == ffi::ZoneType_t_Structured).then_some(size);
        self.fields(z, &zname, &mut mesh, structured)?;
        if mesh.cells.is_empty() {
            return Err(self.err(&zname, format!("no element of dimension {}", self.cell_dim)));
        }
        Ok((zname, mesh))
    }

    /// The zone's coordinates over the index range `rmin..=rmax`.
    fn coords(
        &self,
        z: c_int,
        zname: &str,
        rmin: &[c_int],
        rmax: &[c_int],
        n: usize,
    ) -> Result<Vec<DVec3>> {
        let mut xyz = vec![vec![0.0f64; n]; 3];
        for (k, axis) in ["CoordinateX", "CoordinateY", "CoordinateZ"]
            .iter()
            .enumerate()
        {
            if k >= self.phys_dim {
                break;
            }
            let cname = std::ffi::CString::new(*axis).expect("no NUL");
            let status = unsafe {
                ffi::cg_coord_read(
                    self.f,
                    1,
                    z,
                    cname.as_ptr(),
                    ffi::DataType_t_RealDouble,
                    rmin.as_ptr(),
                    rmax.as_ptr(),
                    xyz[k].as_mut_ptr().cast(),
                )
            };
            if status != ffi::CG_OK as c_int {
                // A 3D base may hold a planar 2D mesh without CoordinateZ.
                if k == 2 && self.cell_dim == 2 {
                    break;
                }
                return Err(self.err(zname, format!("reading {axis}: {}", super::last_error())));
            }
        }
        let pts: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new(xyz[0][i], xyz[1][i], xyz[2][i]))
            .collect();
        if let Some(i) = pts.iter().position(|p| !p.is_finite()) {
            return Err(self.err(
                zname,
                format!("vertex {} has a non-finite coordinate {}", i + 1, pts[i]),
            ));
        }
        if self.cell_dim == 2 {
            if let Some(i) = pts.iter().position(|p| p.z != 0.0) {
                return Err(self.err(
                    zname,
                    format!("a 2D zone must lie in z = 0 (overmend's 2D meshes do); vertex {} has z = {}", i + 1, pts[i].z),
                ));
            }
        }
        Ok(pts)
    }

    fn unstructured(&self, z: c_int, zname: &str, size: [c_int; 9]) -> Result<Mesh> {
        let (path, f) = (self.path, self.f);
        let nv = size[0].max(0) as usize;
        let mut mesh = Mesh::new(self.cell_dim);
        mesh.points = self.coords(z, zname, &[1], &[size[0]], nv)?;
        let mut nsec = 0;
        check(path, "count sections", unsafe {
            ffi::cg_nsections(f, 1, z, &mut nsec)
        })?;
        // Element number → what it became; sections in element-number order, so the cells
        // are in element order (the order of cell-centred solution data).
        let mut sections = Vec::new();
        for s in 1..=nsec {
            let (mut name, mut et, mut start, mut end, mut nb, mut pf) =
                (name_buf(), 0, 0, 0, 0, 0);
            check(path, "read section", unsafe {
                ffi::cg_section_read(
                    f,
                    1,
                    z,
                    s,
                    name.as_mut_ptr(),
                    &mut et,
                    &mut start,
                    &mut end,
                    &mut nb,
                    &mut pf,
                )
            })?;
            sections.push((start, end, s, et, name_of(&name)));
        }
        sections.sort_unstable();
        let lo = sections.iter().map(|x| x.0).min().unwrap_or(1);
        let hi = sections.iter().map(|x| x.1).max().unwrap_or(0);
        let mut target = vec![Target::Skip; (hi - lo + 1).max(0) as usize];
        for (start, end, s, et, sname) in &sections {
            if et == &ffi::ElementType_t_NGON_n || et == &ffi::ElementType_t_NFACE_n {
                return Err(self.err(
                    zname,
                    format!(
                        "section '{sname}' is {}: polyhedral CGNS is not supported",
                        type_name(*et)
                    ),
                ));
            }
            let mut data_size = 0;
            check(path, "section size", unsafe {
                ffi::cg_ElementDataSize(f, 1, z, *s, &mut data_size)
            })?;
            let mut conn = vec![0 as c_int; data_size.max(0) as usize];
            let count = (end - start + 1).max(0) as usize;
            if *et == ffi::ElementType_t_MIXED {
                // MIXED sections carry start offsets (CGNS 3.4's layout); the type codes stay
                // inline before each element's nodes, which the loop below reads.
                let mut offsets = vec![0 as c_int; count + 1];
                check(path, "read elements", unsafe {
                    ffi::cg_poly_elements_read(
                        f,
                        1,
                        z,
                        *s,
                        conn.as_mut_ptr(),
                        offsets.as_mut_ptr(),
                        std::ptr::null_mut(),
                    )
                })?;
            } else {
                check(path, "read elements", unsafe {
                    ffi::cg_elements_read(f, 1, z, *s, conn.as_mut_ptr(), std::ptr::null_mut())
                })?;
            }
            let marker = mesh.marker_index(sname, self.cell_dim - 1);
            let mut at = 0usize;
            for e in 0..count {
                let t = if *et == ffi::ElementType_t_MIXED {
                    let t = *conn.get(at).ok_or_else(|| {
                        self.err(
                            zname,
                            format!(
                                "section '{sname}' ends inside element {}",
                                start + e as c_int
                            ),
                        )
                    })?;
                    at += 1;
                    t as ffi::ElementType_t
                } else {
                    *et
                };
                let mut npe = 0;
                check(path, "nodes per element", unsafe {
                    ffi::cg_npe(t, &mut npe)
                })?;
                let npe = npe.max(0) as usize;
                let nodes = conn.get(at..at + npe).ok_or_else(|| {
                    self.err(
                        zname,
                        format!(
                            "section '{sname}' ends inside element {}",
                            start + e as c_int
                        ),
                    )
                })?;
                at += npe;
                let number = *start as usize + e;
                let Some(kind) = kind_of(t) else {
                    if t == ffi::ElementType_t_NODE {
                        continue;
                    }
                    return Err(self.err(zname, format!("element {number} of section '{sname}' is a {}, which overmend does not hold (first-order elements only)", type_name(t))));
                };
                let mut ids = Vec::with_capacity(npe);
                for &v in nodes {
                    if v < 1 || v as usize > nv {
                        return Err(self.err(zname, format!("element {number} of section '{sname}' has vertex {v}, but vertices are numbered 1..{nv}")));
                    }
                    ids.push((v - 1) as u32);
                }
                let slot = &mut target[number - lo as usize];
                if kind.dim() == self.cell_dim {
                    *slot = Target::Cell;
                    mesh.push_cell(kind, &ids, NO_MARKER);
                } else if kind.dim() + 1 == self.cell_dim {
                    *slot = Target::Face(mesh.boundary.len());
                    mesh.push_boundary(kind, &ids, marker);
                }
            }
        }
        self.bcs_unstructured(z, zname, &mut mesh, &target, lo)?;
        mesh.drop_unused_markers();
        Ok(mesh)
    }

    /// A BC's name for markers: its family's when it names one.
    fn bc_name(&self, zname: &str, bc_name: &str) -> String {
        let p = std::ffi::CString::new(format!("/{}/{}/ZoneBC/{}", self.base_name, zname, bc_name));
        let Ok(p) = p else { return bc_name.to_string() };
        let mut fam = name_buf();
        // SAFETY: a path into the open file; the family buffer is 64 bytes.
        let ok = unsafe {
            ffi::cg_gopath(self.f, p.as_ptr()) == ffi::CG_OK as c_int
                && ffi::cg_famname_read(fam.as_mut_ptr()) == ffi::CG_OK as c_int
        };
        let fam = name_of(&fam);
        if ok && !fam.is_empty() {
            fam
        } else {
            bc_name.to_string()
        }
    }

    /// The zone's BCs: (name, point set type, location, points).
    /// `index_dim`: 1 for an unstructured zone (element or vertex numbers), the cell dimension
    /// for a structured one (ijk points).
    fn bcs(&self, z: c_int, zname: &str, index_dim: usize) -> Result<Vec<Bc>> {
        let (path, f) = (self.path, self.f);
        let mut nb = 0;
        check(path, "count BCs", unsafe {
            ffi::cg_nbocos(f, 1, z, &mut nb)
        })?;
        let mut out = Vec::new();
        for b in 1..=nb {
            let mut name = name_buf();
            let (mut bt, mut pt, mut np, mut ni, mut nls, mut ndt, mut nds) =
                (0, 0, 0, [0 as c_int; 3], 0, 0, 0);
            check(path, "read BC", unsafe {
                ffi::cg_boco_info(
                    f,
                    1,
                    z,
                    b,
                    name.as_mut_ptr(),
                    &mut bt,
                    &mut pt,
                    &mut np,
                    ni.as_mut_ptr(),
                    &mut nls,
                    &mut ndt,
                    &mut nds,
                )
            })?;
            let mut loc = ffi::GridLocation_t_Vertex;
            check(path, "BC location", unsafe {
                ffi::cg_boco_gridlocation_read(f, 1, z, b, &mut loc)
            })?;
            let mut pts = vec![0 as c_int; np.max(0) as usize * index_dim];
            // Normals, when stored, are read into a scratch buffer (doubles, 3 per point).
            let mut normals = vec![0.0f64; (nls.max(0) as usize) * 3 + 1];
            check(path, "read BC points", unsafe {
                ffi::cg_boco_read(f, 1, z, b, pts.as_mut_ptr(), normals.as_mut_ptr().cast())
            })?;
            let bname = name_of(&name);
            out.push((self.bc_name(zname, &bname), pt, loc, pts));
        }
        Ok(out)
    }

    fn bcs_unstructured(
        &self,
        z: c_int,
        zname: &str,
        mesh: &mut Mesh,
        target: &[Target],
        lo: c_int,
    ) -> Result<()> {
        let mut named = vec![false; mesh.boundary.len()];
        for (name, pt, loc, pts) in self.bcs(z, zname, 1)? {
            let marker = mesh.marker_index(&name, self.cell_dim - 1);
            let elements: Vec<c_int> = match pt {
                ffi::PointSetType_t_PointRange | ffi::PointSetType_t_ElementRange
                    if pts.len() == 2 =>
                {
                    (pts[0]..=pts[1]).collect()
                }
                ffi::PointSetType_t_PointList | ffi::PointSetType_t_ElementList => pts.clone(),
                _ => {
                    return Err(self.err(
                        zname,
                        format!("BC '{name}': point set type {pt} is not read"),
                    ))
                }
            };
            let by_vertex = loc == ffi::GridLocation_t_Vertex
                && !matches!(
                    pt,
                    ffi::PointSetType_t_ElementRange | ffi::PointSetType_t_ElementList
                );
            if by_vertex {
                let mut on = vec![false; mesh.points.len()];
                for &v in &elements {
                    if v >= 1 && (v as usize) <= on.len() {
                        on[v as usize - 1] = true;
                    }
                }
                for (j, (_, nodes)) in mesh.boundary.iter().enumerate() {
                    if !named[j] && nodes.iter().all(|&v| on[v as usize]) {
                        mesh.boundary_marker[j] = marker;
                        named[j] = true;
                    }
                }
            } else {
                for e in elements {
                    let Some(t) = usize::try_from(e - lo).ok().and_then(|i| target.get(i)) else {
                        return Err(self.err(
                            zname,
                            format!("BC '{name}' names element {e}, which no section holds"),
                        ));
                    };
                    if let Target::Face(j) = *t {
                        if !named[j] {
                            mesh.boundary_marker[j] = marker;
                            named[j] = true;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn structured(&self, z: c_int, zname: &str, size: [c_int; 9]) -> Result<Mesh> {
        let d = self.cell_dim;
        let dims: Vec<usize> = (0..d).map(|k| size[k].max(0) as usize).collect();
        if dims.iter().any(|&n| n < 2) {
            return Err(self.err(
                zname,
                format!("structured zone of {dims:?} vertices: every direction needs two or more"),
            ));
        }
        let (ni, nj, nk) = (dims[0], dims[1], if d == 3 { dims[2] } else { 1 });
        let n = ni * nj * nk;
        let rmin = vec![1 as c_int; d];
        let rmax: Vec<c_int> = dims.iter().map(|&x| x as c_int).collect();
        let mut mesh = Mesh::new(d);
        mesh.points = self.coords(z, zname, &rmin, &rmax, n)?;
        let id = |i: usize, j: usize, k: usize| (i + ni * (j + nj * k)) as u32;
        if d == 2 {
            for j in 0..nj - 1 {
                for i in 0..ni - 1 {
                    mesh.push_cell(
                        CellKind::Quad,
                        &[
                            id(i, j, 0),
                            id(i + 1, j, 0),
                            id(i + 1, j + 1, 0),
                            id(i, j + 1, 0),
                        ],
                        NO_MARKER,
                    );
                }
            }
        } else {
            for k in 0..nk - 1 {
                for j in 0..nj - 1 {
                    for i in 0..ni - 1 {
                        let h = crate::mesh::structured_hex(ni - 1, nj - 1, i, j, k);
                        mesh.push_cell(CellKind::Hexahedron, &h, NO_MARKER);
                    }
                }
            }
        }
        // A left-handed ijk gives inverted cells: mirror the whole zone's numbering.
        let left = !mesh.cells.is_empty() && {
            let v: f64 = (0..mesh.cells.len()).map(|c| mesh.cell_measure(c)).sum();
            v < 0.0
        };
        if left {
            let mut flipped =
                crate::mesh::Cells::with_capacity(mesh.cells.len(), mesh.cells.flat_nodes().len());
            for (kind, nodes) in mesh.cells.iter() {
                let mut v = nodes.to_vec();
                if kind == CellKind::Quad {
                    v.reverse();
                } else {
                    v.swap(1, 3);
                    v.swap(5, 7);
                }
                flipped.push(kind, &v);
            }
            mesh.cells = flipped;
        }
        // The zone's sides as boundary faces, named "<zone> imin" etc. until a BC claims them.
        let sides = ["imin", "imax", "jmin", "jmax", "kmin", "kmax"];
        let mut faces: Vec<(Vec<u32>, [usize; 3], usize)> = Vec::new();
        let mut push = |nodes: Vec<u32>, at: [usize; 3], side: usize| faces.push((nodes, at, side));
        if d == 2 {
            for j in 0..nj - 1 {
                push(vec![id(0, j + 1, 0), id(0, j, 0)], [0, j, 0], 0);
                push(
                    vec![id(ni - 1, j, 0), id(ni - 1, j + 1, 0)],
                    [ni - 1, j, 0],
                    1,
                );
            }
            for i in 0..ni - 1 {
                push(vec![id(i, 0, 0), id(i + 1, 0, 0)], [i, 0, 0], 2);
                push(
                    vec![id(i + 1, nj - 1, 0), id(i, nj - 1, 0)],
                    [i, nj - 1, 0],
                    3,
                );
            }
        } else {
            for k in 0..nk - 1 {
                for j in 0..nj - 1 {
                    push(
                        vec![
                            id(0, j, k),
                            id(0, j, k + 1),
                            id(0, j + 1, k + 1),
                            id(0, j + 1, k),
                        ],
                        [0, j, k],
                        0,
                    );
                    push(
                        vec![
                            id(ni - 1, j, k),
                            id(ni - 1, j + 1, k),
                            id(ni - 1, j + 1, k + 1),
                            id(ni - 1, j, k + 1),
                        ],
                        [ni - 1, j, k],
                        1,
                    );
                }
            }
            for k in 0..nk - 1 {
                for i in 0..ni - 1 {
                    push(
                        vec![
                            id(i, 0, k),
                            id(i + 1, 0, k),
                            id(i + 1, 0, k + 1),
                            id(i, 0, k + 1),
                        ],
                        [i, 0, k],
                        2,
                    );
                    push(
                        vec![
                            id(i, nj - 1, k),
                            id(i, nj - 1, k + 1),
                            id(i + 1, nj - 1, k + 1),
                            id(i + 1, nj - 1, k),
                        ],
                        [i, nj - 1, k],
                        3,
                    );
                }
            }
            for j in 0..nj - 1 {
                for i in 0..ni - 1 {
                    push(
                        vec![
                            id(i, j, 0),
                            id(i, j + 1, 0),
                            id(i + 1, j + 1, 0),
                            id(i + 1, j, 0),
                        ],
                        [i, j, 0],
                        4,
                    );
                    push(
                        vec![
                            id(i, j, nk - 1),
                            id(i + 1, j, nk - 1),
                            id(i + 1, j + 1, nk - 1),
                            id(i, j + 1, nk - 1),
                        ],
                        [i, j, nk - 1],
                        5,
                    );
                }
            }
        }
        let mut marker_of: Vec<Option<u32>> = vec![None; faces.len()];
        for (name, pt, _, pts) in self.bcs(z, zname, d)? {
            if pt != ffi::PointSetType_t_PointRange || pts.len() != 2 * d {
                return Err(self.err(zname, format!("BC '{name}': a structured BC is read from a point range (this one has point set type {pt})")));
            }
            let m = mesh.marker_index(&name, d - 1);
            let (a, b) = (&pts[..d], &pts[d..]);
            let lo: Vec<usize> = (0..d).map(|k| a[k].min(b[k]).max(1) as usize - 1).collect();
            let hi: Vec<usize> = (0..d).map(|k| a[k].max(b[k]).max(1) as usize - 1).collect();
            for (fi, (_, at, side)) in faces.iter().enumerate() {
                let axis = side / 2;
                // A face is in the range when its lower corner is, along the two other axes
                // up to one less than the range's end (the range counts vertices).
                let inside = (0..d).all(|k| {
                    if k == axis {
                        at[k] >= lo[k] && at[k] <= hi[k] && lo[k] == hi[k]
                    } else {
                        at[k] >= lo[k] && at[k] < hi[k].max(lo[k] + 1)
                    }
                });
                if inside && marker_of[fi].is_none() {
                    marker_of[fi] = Some(m);
                }
            }
        }
        for (fi, (mut nodes, _, side)) in faces.into_iter().enumerate() {
            let m = match marker_of[fi] {
                Some(m) => m,
                None => mesh.marker_index(&format!("{zname} {}", sides[side]), d - 1),
            };
            if left {
                nodes.reverse();
            }
            let kind = if d == 2 {
                CellKind::Line
            } else {
                CellKind::Quad
            };
            mesh.push_boundary(kind, &nodes, m);
        }
        Ok(mesh)
    }

    /// Cell-centred and vertex FlowSolution fields.
    /// `structured`: a structured zone's sizes (as `cg_zone_read` gave them), whose cell and
    /// vertex data are indexed over boxes.
    fn fields(
        &self,
        z: c_int,
        zname: &str,
        mesh: &mut Mesh,
        structured: Option<[c_int; 9]>,
    ) -> Result<()> {
        let (path, f) = (self.path, self.f);
        let mut ns = 0;
        check(path, "count solutions", unsafe {
            ffi::cg_nsols(f, 1, z, &mut ns)
        })?;
        for s in 1..=ns {
            let (mut sname, mut loc) = (name_buf(), 0);
            check(path, "read solution", unsafe {
                ffi::cg_sol_info(f, 1, z, s, sname.as_mut_ptr(), &mut loc)
            })?;
            let n = match loc {
                ffi::GridLocation_t_CellCenter => mesh.cells.len(),
                ffi::GridLocation_t_Vertex => mesh.points.len(),
                _ => continue,
            };
            // Structured cell data is indexed over the cell box; unstructured over 1..n.
            let (rmin, rmax): (Vec<c_int>, Vec<c_int>) = if let Some(size) = structured {
                let d = self.cell_dim;
                let off = if loc == ffi::GridLocation_t_CellCenter {
                    d
                } else {
                    0
                };
                (vec![1; d], (0..d).map(|k| size[off + k]).collect())
            } else {
                (vec![1], vec![n as c_int])
            };
            let mut nf = 0;
            check(path, "count fields", unsafe {
                ffi::cg_nfields(f, 1, z, s, &mut nf)
            })?;
            for k in 1..=nf {
                let (mut dt, mut fname) = (0, name_buf());
                check(path, "read field info", unsafe {
                    ffi::cg_field_info(f, 1, z, s, k, &mut dt, fname.as_mut_ptr())
                })?;
                let mut data = vec![0.0f64; n];
                let status = unsafe {
                    ffi::cg_field_read(
                        f,
                        1,
                        z,
                        s,
                        fname.as_ptr(),
                        ffi::DataType_t_RealDouble,
                        rmin.as_ptr(),
                        rmax.as_ptr(),
                        data.as_mut_ptr().cast(),
                    )
                };
                check(
                    path,
                    &format!("zone '{zname}': read field '{}'", name_of(&fname)),
                    status,
                )?;
                let field = Field {
                    name: name_of(&fname),
                    components: 1,
                    data,
                };
                if loc == ffi::GridLocation_t_CellCenter {
                    mesh.cell_fields.push(field);
                } else {
                    mesh.point_fields.push(field);
                }
            }
        }
        Ok(())
    }
}

/// One mesh of several zones: points with bit-equal coordinates welded, boundary faces that
/// the welding made interior (zone interfaces) dropped, markers by name.
fn weld(zones: Vec<Mesh>) -> Mesh {
    let dim = zones[0].dim;
    let mut out = Mesh::new(dim);
    let mut at: FastMap<[u64; 3], u32> = FastMap::default();
    let mut same_fields = true;
    for m in &zones {
        let ids: Vec<u32> = m
            .points
            .iter()
            .map(|p| {
                let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
                *at.entry(key).or_insert_with(|| {
                    out.points.push(*p);
                    (out.points.len() - 1) as u32
                })
            })
            .collect();
        // This zone's markers in the welded mesh (by name and dimension).
        let remap: Vec<u32> = m
            .markers
            .iter()
            .map(|mk| out.marker_index(&mk.name, mk.dim))
            .collect();
        let remap = |k: u32| {
            if k == NO_MARKER {
                NO_MARKER
            } else {
                remap[k as usize]
            }
        };
        for (c, (kind, nodes)) in m.cells.iter().enumerate() {
            let v: Vec<u32> = nodes.iter().map(|&i| ids[i as usize]).collect();
            out.push_cell(kind, &v, remap(m.cell_marker[c]));
        }
        for (j, (kind, nodes)) in m.boundary.iter().enumerate() {
            let v: Vec<u32> = nodes.iter().map(|&i| ids[i as usize]).collect();
            out.push_boundary(kind, &v, remap(m.boundary_marker[j]));
        }
        same_fields &= m
            .cell_fields
            .iter()
            .map(|f| &f.name)
            .eq(zones[0].cell_fields.iter().map(|f| &f.name));
    }
    if same_fields {
        for (k, f) in zones[0].cell_fields.iter().enumerate() {
            out.cell_fields.push(Field {
                name: f.name.clone(),
                components: f.components,
                data: zones
                    .iter()
                    .flat_map(|m| m.cell_fields[k].data.iter().copied())
                    .collect(),
            });
        }
    }
    // Faces of two cells are interior now: their boundary elements go.
    let key = |n: &[u32]| {
        let mut k = n.to_vec();
        k.sort_unstable();
        k
    };
    let mut uses: FastMap<Vec<u32>, u32> = FastMap::default();
    for (kind, nodes) in out.cells.iter() {
        if dim == 3 {
            for lf in kind.faces() {
                let f: Vec<u32> = lf.iter().map(|&i| nodes[i]).collect();
                *uses.entry(key(&f)).or_default() += 1;
            }
        } else {
            for i in 0..nodes.len() {
                *uses
                    .entry(key(&[nodes[i], nodes[(i + 1) % nodes.len()]]))
                    .or_default() += 1;
            }
        }
    }
    let keep: Vec<bool> = out
        .boundary
        .iter()
        .map(|(_, n)| uses.get(&key(n)).copied().unwrap_or(0) < 2)
        .collect();
    out.boundary.retain_indices(|i| keep[i]);
    let mut k = 0;
    out.boundary_marker.retain(|_| {
        k += 1;
        keep[k - 1]
    });
    out.drop_unused_markers();
    out
}

//! The `.msh` parser: one pass over the file, sections dispatched by name.

use std::collections::HashMap;
use std::io::BufRead;

use glam::DVec3;

use super::scan::{show, Scanner};
use super::{element_type, ElementType};
use crate::error::{Error, Result};
use crate::mesh::{CellKind, Cells, Field, Marker, Mesh, NO_MARKER};

/// Records parsed per binary read, to bound the scratch buffer.
const CHUNK: usize = 4096;

#[derive(Debug, Clone, Copy)]
struct Format {
    v4: bool,
    binary: bool,
    /// Width of `size_t` in 4.1 binary files.
    size_t: usize,
}

/// Node tag → dense index.
#[derive(Debug)]
enum TagMap {
    /// `idx[tag - min]`, `u32::MAX` where undefined.
    Dense { min: u64, idx: Vec<u32> },
    /// Sorted (tag, index) pairs, for very sparse tags.
    Sparse(Vec<(u64, u32)>),
}

impl TagMap {
    /// Fails with the first duplicated tag.
    fn build(tags: &[u64]) -> std::result::Result<Self, u64> {
        let (Some(&min), Some(&max)) = (tags.iter().min(), tags.iter().max()) else {
            return Ok(TagMap::Sparse(Vec::new()));
        };
        let span = max - min;
        if span <= 2 * tags.len() as u64 + 1024 {
            let mut idx = vec![u32::MAX; span as usize + 1];
            for (i, &t) in tags.iter().enumerate() {
                let slot = &mut idx[(t - min) as usize];
                if *slot != u32::MAX {
                    return Err(t);
                }
                *slot = i as u32;
            }
            Ok(TagMap::Dense { min, idx })
        } else {
            let mut v: Vec<(u64, u32)> = tags
                .iter()
                .enumerate()
                .map(|(i, &t)| (t, i as u32))
                .collect();
            v.sort_unstable();
            if let Some(w) = v.windows(2).find(|w| w[0].0 == w[1].0) {
                return Err(w[0].0);
            }
            Ok(TagMap::Sparse(v))
        }
    }

    fn get(&self, tag: u64) -> Option<u32> {
        match self {
            TagMap::Dense { min, idx } => {
                let i = tag.checked_sub(*min)?;
                let v = *idx.get(usize::try_from(i).ok()?)?;
                (v != u32::MAX).then_some(v)
            }
            TagMap::Sparse(v) => v
                .binary_search_by_key(&tag, |&(t, _)| t)
                .ok()
                .map(|k| v[k].1),
        }
    }
}

/// Element tags of one set as runs `(first tag, first index, length)`: gmsh numbers
/// elements consecutively, so this stays tiny.
#[derive(Debug, Default)]
struct TagRuns(Vec<(u64, u32, u32)>);

impl TagRuns {
    fn push(&mut self, tag: u64, idx: u32) {
        if let Some(last) = self.0.last_mut() {
            if last.0.checked_add(last.2 as u64) == Some(tag) && last.1 + last.2 == idx {
                last.2 += 1;
                return;
            }
        }
        self.0.push((tag, idx, 1));
    }

    /// Index of `tag`, given the runs sorted by first tag.
    fn find_sorted(runs: &[(u64, u32, u32)], tag: u64) -> Option<u32> {
        let k = runs.partition_point(|r| r.0 <= tag).checked_sub(1)?;
        let (t0, i0, n) = runs[k];
        (tag - t0 < n as u64).then(|| i0 + (tag - t0) as u32)
    }
}

/// Elements of one dimension.
#[derive(Debug, Default)]
struct ElemSet {
    cells: Cells,
    /// Index into `Reader::phys_list`, or `NO_MARKER`.
    phys: Vec<u32>,
    tags: TagRuns,
}

/// An `$ElementData` section, resolved once the mesh dimension is known.
#[derive(Debug)]
struct PendingData {
    name: String,
    components: usize,
    tags: Vec<u64>,
    values: Vec<f64>,
}

pub(super) struct Reader<'p, R> {
    sc: Scanner<'p, R>,
    fmt: Format,
    /// `$PhysicalNames` in file order: (dim, tag, name, line).
    names: Vec<(usize, i32, String, usize)>,
    /// 4.1: (entity dim, entity tag) → first physical tag.
    entity_phys: HashMap<(i32, i32), i32>,
    /// (dim, physical tag) → index into `phys_list`.
    phys_ids: HashMap<(usize, i32), u32>,
    phys_list: Vec<(usize, i32)>,
    points: Vec<DVec3>,
    node_tags: Vec<u64>,
    node_map: Option<TagMap>,
    /// Dimensions 1, 2, 3 at indices 0, 1, 2.
    sets: [ElemSet; 3],
    seen_entities: bool,
    seen_elements: bool,
    point_fields: Vec<Field>,
    cell_data: Vec<PendingData>,
    buf: Vec<u8>,
    nodes: Vec<u32>,
}

fn rd_i32(b: &[u8], be: bool) -> i32 {
    let a = [b[0], b[1], b[2], b[3]];
    if be {
        i32::from_be_bytes(a)
    } else {
        i32::from_le_bytes(a)
    }
}

fn rd_f64(b: &[u8], be: bool) -> f64 {
    let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
    if be {
        f64::from_be_bytes(a)
    } else {
        f64::from_le_bytes(a)
    }
}

fn rd_size(b: &[u8], width: usize, be: bool) -> u64 {
    if width == 4 {
        rd_i32(b, be) as u32 as u64
    } else {
        let a = [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
        if be {
            u64::from_be_bytes(a)
        } else {
            u64::from_le_bytes(a)
        }
    }
}

/// Physical group names are quoted; tolerate a missing pair of quotes.
fn unquote(s: &str) -> Option<&str> {
    let s = s.trim();
    match s.strip_prefix('"') {
        Some(rest) => rest.strip_suffix('"'),
        None => Some(s),
    }
}

impl<'p, R: BufRead> Reader<'p, R> {
    pub fn new(sc: Scanner<'p, R>) -> Self {
        Reader {
            sc,
            fmt: Format {
                v4: false,
                binary: false,
                size_t: 8,
            },
            names: Vec::new(),
            entity_phys: HashMap::new(),
            phys_ids: HashMap::new(),
            phys_list: Vec::new(),
            points: Vec::new(),
            node_tags: Vec::new(),
            node_map: None,
            sets: Default::default(),
            seen_entities: false,
            seen_elements: false,
            point_fields: Vec::new(),
            cell_data: Vec::new(),
            buf: Vec::new(),
            nodes: Vec::new(),
        }
    }

    pub fn run(mut self) -> Result<Mesh> {
        match self.sc.try_token()? {
            Some(b"$MeshFormat") => {}
            Some(b"$NOD") | Some(b"$NOE") => {
                return Err(self
                    .sc
                    .err("MSH version 1 is not supported (2.2 and 4.1 are)"))
            }
            Some(t) => {
                let t = show(t);
                return Err(self.sc.err(format!(
                    "not a gmsh file: expected $MeshFormat, found '{t}'"
                )));
            }
            None => return Err(self.sc.err_here("empty file: no $MeshFormat section")),
        }
        self.mesh_format()?;
        while let Some(t) = self.sc.try_token()? {
            let Some(name) = t.strip_prefix(b"$") else {
                let t = show(t);
                return Err(self.sc.err(format!(
                    "garbage between sections: expected a $Section header, found '{t}'"
                )));
            };
            let name = String::from_utf8_lossy(name).into_owned();
            match name.as_str() {
                "MeshFormat" => return Err(self.sc.err("a second $MeshFormat section")),
                "PhysicalNames" => self.physical_names()?,
                "Entities" if self.fmt.v4 => self.entities()?,
                "Nodes" => self.nodes_section()?,
                "Elements" => self.elements_section()?,
                "NodeData" | "ElementData" => self.data_section(&name)?,
                _ if name.starts_with("End") => {
                    let t = show(name.as_bytes());
                    return Err(self.sc.err(format!("${t} without its opening section")));
                }
                _ => self.sc.skip_section(&name)?,
            }
        }
        self.finish()
    }

    fn end(&mut self, name: &str) -> Result<()> {
        let want = format!("$End{name}");
        let t = self.sc.token(&want)?;
        if t != want.as_bytes() {
            let t = show(t);
            return Err(self.sc.err(format!(
                "expected {want}, found '{t}' (wrong count, or {want} missing)"
            )));
        }
        Ok(())
    }

    fn mesh_format(&mut self) -> Result<()> {
        let v = self.sc.token("the format version")?.to_vec();
        let v4 = match &v[..] {
            b"2" | b"2.0" | b"2.1" | b"2.2" => false,
            b"4.1" => true,
            b"4" | b"4.0" => {
                return Err(self
                    .sc
                    .err("MSH 4.0 is not supported (save as 4.1 or 2.2: gmsh -format msh41)"))
            }
            _ => {
                let v = show(&v);
                return Err(self.sc.err(format!(
                    "unsupported MSH version '{v}' (2.2 and 4.1 are supported)"
                )));
            }
        };
        let file_type = self.sc.u64("the file type (0 ASCII, 1 binary)")?;
        if file_type > 1 {
            return Err(self.sc.err(format!(
                "file type {file_type} is neither 0 (ASCII) nor 1 (binary)"
            )));
        }
        let data_size = self.sc.usize("the data size")?;
        let binary = file_type == 1;
        if binary {
            let ok = if v4 {
                data_size == 4 || data_size == 8
            } else {
                data_size == 8
            };
            if !ok {
                return Err(self.sc.err(format!("unsupported data size {data_size}")));
            }
            self.sc.end_header_line()?;
            let at = self.sc.pos();
            let one = self.sc.bin_i32("the endianness check")?;
            if one == 1 {
                self.sc.big_endian = false;
            } else if one.swap_bytes() == 1 {
                self.sc.big_endian = true;
            } else {
                self.sc.binary = true;
                return Err(self.sc.err_at(
                    0,
                    at,
                    format!("the endianness check reads {one:#010x}, not the integer 1"),
                ));
            }
            self.sc.binary = true;
        }
        self.fmt = Format {
            v4,
            binary,
            size_t: data_size,
        };
        self.end("MeshFormat")
    }

    fn physical_names(&mut self) -> Result<()> {
        let n = self.sc.u64("the number of physical names")?;
        self.sc.check_room(n, 6, "physical names")?;
        let mut seen: HashMap<(u64, i32), usize> = self
            .names
            .iter()
            .map(|&(d, t, _, l)| ((d as u64, t), l))
            .collect();
        for _ in 0..n {
            let dim = self.sc.u64("a physical group dimension")?;
            if dim > 3 {
                return Err(self
                    .sc
                    .err(format!("physical group dimension {dim} is not 0..3")));
            }
            let tag = self.sc.i32("a physical tag")?;
            let line = self.sc.line();
            let rest = self.sc.rest_of_line()?;
            let Some(name) = unquote(&rest) else {
                return Err(self.sc.err_at(
                    line,
                    self.sc.pos(),
                    format!("unterminated physical name {}", rest.trim()),
                ));
            };
            if let Some(first) = seen.insert((dim, tag), line) {
                return Err(self.sc.err_at(
                    line,
                    self.sc.pos(),
                    format!(
                        "physical group (dimension {dim}, tag {tag}) is named twice (first on line {first})"
                    ),
                ));
            }
            self.names.push((dim as usize, tag, name.to_string(), line));
        }
        self.end("PhysicalNames")
    }

    fn entities(&mut self) -> Result<()> {
        if self.seen_elements {
            return Err(self.sc.err("$Entities after $Elements"));
        }
        self.seen_entities = true;
        let st = self.fmt.size_t;
        let mut counts = [0u64; 4];
        if self.fmt.binary {
            self.sc.end_header_line()?;
            for c in &mut counts {
                *c = self.sc.bin_size(st, "the entity counts")?;
            }
        } else {
            for c in &mut counts {
                *c = self.sc.u64("an entity count")?;
            }
        }
        for (dim, &count) in counts.iter().enumerate() {
            // Smallest entity record: tag, coordinates, physical count (+ bounding count).
            let min = if self.fmt.binary {
                4 + if dim == 0 { 24 } else { 48 + st as u64 } + st as u64
            } else if dim == 0 {
                10
            } else {
                18
            };
            self.sc.check_room(count, min, "entities")?;
            for _ in 0..count {
                let tag;
                let mut first_phys = None;
                let ncoord = if dim == 0 { 3 } else { 6 };
                if self.fmt.binary {
                    tag = self.sc.bin_i32("an entity tag")?;
                    for _ in 0..ncoord {
                        self.sc.bin_f64("entity coordinates")?;
                    }
                    let np = self.sc.bin_size(st, "a physical tag count")?;
                    self.sc.check_room(np, 4, "physical tags")?;
                    for k in 0..np {
                        let p = self.sc.bin_i32("a physical tag")?;
                        if k == 0 {
                            first_phys = Some(p);
                        }
                    }
                    if dim > 0 {
                        let nb = self.sc.bin_size(st, "a bounding entity count")?;
                        self.sc.check_room(nb, 4, "bounding entities")?;
                        for _ in 0..nb {
                            self.sc.bin_i32("a bounding entity tag")?;
                        }
                    }
                } else {
                    tag = self.sc.i32("an entity tag")?;
                    for _ in 0..ncoord {
                        self.sc.f64("an entity coordinate")?;
                    }
                    let np = self.sc.u64("a physical tag count")?;
                    self.sc.check_room(np, 2, "physical tags")?;
                    for k in 0..np {
                        let p = self.sc.i32("a physical tag")?;
                        if k == 0 {
                            first_phys = Some(p);
                        }
                    }
                    if dim > 0 {
                        let nb = self.sc.u64("a bounding entity count")?;
                        self.sc.check_room(nb, 2, "bounding entities")?;
                        for _ in 0..nb {
                            self.sc.i32("a bounding entity tag")?;
                        }
                    }
                    self.sc.expect_eol("an entity")?;
                }
                if let Some(p) = first_phys {
                    self.entity_phys.insert((dim as i32, tag), p);
                }
            }
        }
        self.end("Entities")
    }

    fn push_point(&mut self, tag: u64, p: [f64; 3], line: usize, at: u64) -> Result<()> {
        if !p.iter().all(|c| c.is_finite()) {
            return Err(self.sc.err_at(
                line,
                at,
                format!("node {tag} has a non-finite coordinate {p:?}"),
            ));
        }
        if self.points.len() >= u32::MAX as usize - 1 {
            return Err(self
                .sc
                .err_at(line, at, "more nodes than overmend can index"));
        }
        self.node_tags.push(tag);
        self.points.push(DVec3::from_array(p));
        Ok(())
    }

    fn nodes_section(&mut self) -> Result<()> {
        if self.node_map.is_some() {
            return Err(self.sc.err("a second $Nodes section"));
        }
        let (line, at) = (self.sc.line(), self.sc.pos());
        if self.fmt.v4 {
            self.nodes_v4()?;
        } else {
            self.nodes_v2()?;
        }
        match TagMap::build(&self.node_tags) {
            Ok(m) => self.node_map = Some(m),
            Err(t) => {
                return Err(self.sc.err_at(
                    line,
                    at,
                    format!("node tag {t} is defined twice in $Nodes"),
                ))
            }
        }
        self.end("Nodes")
    }

    fn nodes_v2(&mut self) -> Result<()> {
        let n = self.sc.u64("the number of nodes")?;
        let be = self.sc.big_endian;
        if self.fmt.binary {
            self.sc.check_room(n, 28, "nodes")?;
            self.sc.end_header_line()?;
            self.reserve_nodes(n);
            let mut left = n as usize;
            let mut buf = std::mem::take(&mut self.buf);
            while left > 0 {
                let k = left.min(CHUNK);
                let at = self.sc.pos();
                self.sc.bytes(k * 28, &mut buf, "the node records")?;
                for (j, r) in buf.chunks_exact(28).enumerate() {
                    let tag = rd_i32(r, be);
                    let p = [
                        rd_f64(&r[4..], be),
                        rd_f64(&r[12..], be),
                        rd_f64(&r[20..], be),
                    ];
                    let at = at + 28 * j as u64;
                    let Ok(tag) = u64::try_from(tag) else {
                        return Err(self.sc.err_at(0, at, format!("negative node tag {tag}")));
                    };
                    self.push_point(tag, p, 0, at)?;
                }
                left -= k;
            }
            self.buf = buf;
        } else {
            self.sc.check_room(n, 8, "nodes")?;
            self.reserve_nodes(n);
            for _ in 0..n {
                let tag = self.sc.u64("a node tag")?;
                let line = self.sc.line();
                let p = [
                    self.sc.f64("a node x coordinate")?,
                    self.sc.f64("a node y coordinate")?,
                    self.sc.f64("a node z coordinate")?,
                ];
                self.sc.expect_eol("a node")?;
                self.push_point(tag, p, line, 0)?;
            }
        }
        Ok(())
    }

    fn reserve_nodes(&mut self, n: u64) {
        // `n` has passed `check_room`, so it is bounded by the file size.
        let n = n as usize;
        self.points.reserve(n);
        self.node_tags.reserve(n);
    }

    fn nodes_v4(&mut self) -> Result<()> {
        let st = self.fmt.size_t;
        let be = self.sc.big_endian;
        let binary = self.fmt.binary;
        let mut head = [0u64; 4];
        if binary {
            self.sc.end_header_line()?;
            for h in &mut head {
                *h = self.sc.bin_size(st, "the $Nodes header")?;
            }
        } else {
            for (h, what) in head.iter_mut().zip([
                "the number of node blocks",
                "the number of nodes",
                "the smallest node tag",
                "the largest node tag",
            ]) {
                *h = self.sc.u64(what)?;
            }
        }
        let [nblocks, nnodes, _, _] = head;
        let (block_min, node_min) = if binary {
            (12 + st as u64, st as u64 + 24)
        } else {
            (8, 8)
        };
        self.sc.check_room(nblocks, block_min, "node blocks")?;
        self.sc.check_room(nnodes, node_min, "nodes")?;
        self.reserve_nodes(nnodes);
        let mut total: u64 = 0;
        let mut tags: Vec<u64> = Vec::new();
        let mut buf = std::mem::take(&mut self.buf);
        for _ in 0..nblocks {
            let (edim, parametric, count);
            if binary {
                edim = self.sc.bin_i32("a node block entity dimension")? as i64;
                self.sc.bin_i32("a node block entity tag")?;
                parametric = self.sc.bin_i32("a node block parametric flag")? as i64;
                count = self.sc.bin_size(st, "a node block size")?;
            } else {
                edim = self.sc.i64("a node block entity dimension")?;
                self.sc.i32("a node block entity tag")?;
                parametric = self.sc.i64("a node block parametric flag")?;
                count = self.sc.u64("a node block size")?;
                self.sc.expect_eol("a node block header")?;
            }
            if !(0..=3).contains(&edim) || !(0..=1).contains(&parametric) {
                return Err(self.sc.err(format!(
                    "node block with entity dimension {edim} and parametric flag {parametric}"
                )));
            }
            let ncoord = 3 + if parametric == 1 { edim as usize } else { 0 };
            total = total.saturating_add(count);
            if total > nnodes {
                return Err(self.sc.err(format!(
                    "wrong count: the node blocks hold more than the {nnodes} nodes of the header"
                )));
            }
            tags.clear();
            if binary {
                let rec = st + 8 * ncoord;
                self.sc
                    .check_room(count, rec as u64, "nodes in the block")?;
                let count = count as usize;
                tags.reserve(count);
                let mut left = count;
                while left > 0 {
                    let k = left.min(CHUNK);
                    self.sc.bytes(k * st, &mut buf, "the node tags")?;
                    tags.extend(buf.chunks_exact(st).map(|b| rd_size(b, st, be)));
                    left -= k;
                }
                let mut left = count;
                let mut done = 0;
                while left > 0 {
                    let k = left.min(CHUNK);
                    let at = self.sc.pos();
                    self.sc
                        .bytes(k * 8 * ncoord, &mut buf, "the node coordinates")?;
                    for (j, r) in buf.chunks_exact(8 * ncoord).enumerate() {
                        let p = [rd_f64(r, be), rd_f64(&r[8..], be), rd_f64(&r[16..], be)];
                        let at = at + (8 * ncoord * j) as u64;
                        self.push_point(tags[done + j], p, 0, at)?;
                    }
                    done += k;
                    left -= k;
                }
            } else {
                self.sc.check_room(count, 8, "nodes in the block")?;
                tags.reserve(count as usize);
                for _ in 0..count {
                    tags.push(self.sc.u64("a node tag")?);
                    self.sc.expect_eol("a node tag")?;
                }
                for &tag in &tags {
                    let x = self.sc.f64("a node x coordinate")?;
                    let line = self.sc.tok_line();
                    let y = self.sc.f64("a node y coordinate")?;
                    let z = self.sc.f64("a node z coordinate")?;
                    for _ in 3..ncoord {
                        self.sc.f64("a parametric node coordinate")?;
                    }
                    self.sc.expect_eol("node coordinates")?;
                    self.push_point(tag, [x, y, z], line, 0)?;
                }
            }
        }
        self.buf = buf;
        if total != nnodes {
            return Err(self.sc.err_here(format!(
                "wrong count: the header claims {nnodes} nodes, the blocks hold {total}"
            )));
        }
        Ok(())
    }

    /// Interns a physical group used by an element.
    fn phys_id(&mut self, dim: usize, tag: i32) -> u32 {
        let next = self.phys_list.len() as u32;
        *self.phys_ids.entry((dim, tag)).or_insert_with(|| {
            self.phys_list.push((dim, tag));
            next
        })
    }

    /// Checks an element type and returns its kind (`None` for a point element).
    fn kind_of(&self, t: i64, line: usize, at: u64) -> Result<Option<CellKind>> {
        match element_type(t) {
            ElementType::Linear(k) => Ok(Some(k)),
            ElementType::Point => Ok(None),
            ElementType::Unsupported(what) => Err(self.sc.err_at(
                line,
                at,
                format!(
                    "element type {t} ({what}) is not supported: overmend reads linear elements only"
                ),
            )),
            ElementType::Unknown => {
                Err(self.sc.err_at(line, at, format!("unknown element type {t}")))
            }
        }
    }

    fn node_index(&self, tag: u64, elem: u64, line: usize, at: u64) -> Result<u32> {
        let found = self.node_map.as_ref().and_then(|m| m.get(tag));
        found.ok_or_else(|| {
            self.sc.err_at(
                line,
                at,
                format!("element {elem} references node tag {tag}, which $Nodes does not define"),
            )
        })
    }

    fn push_elem(&mut self, kind: CellKind, tag: u64, phys: u32) {
        let set = &mut self.sets[kind.dim() - 1];
        let idx = set.cells.len() as u32;
        set.cells.push(kind, &self.nodes);
        set.phys.push(phys);
        set.tags.push(tag, idx);
    }

    fn elements_section(&mut self) -> Result<()> {
        if self.seen_elements {
            return Err(self.sc.err("a second $Elements section"));
        }
        if self.node_map.is_none() {
            return Err(self.sc.err("$Elements before $Nodes"));
        }
        self.seen_elements = true;
        if self.fmt.v4 {
            self.elements_v4()?;
        } else {
            self.elements_v2()?;
        }
        self.end("Elements")
    }

    fn elements_v2(&mut self) -> Result<()> {
        let n = self.sc.u64("the number of elements")?;
        let be = self.sc.big_endian;
        // The previous element, to drop gmsh's repeats of an element in several groups.
        let mut prev: Option<(i64, Option<i64>)> = None;
        let mut prev_nodes: Vec<u32> = Vec::new();
        let mut handle = |r: &mut Self,
                          kind: Option<CellKind>,
                          t: i64,
                          tag: u64,
                          phys: i64,
                          elementary: Option<i64>| {
            let key = (t, elementary);
            let repeat = prev == Some(key) && prev_nodes == r.nodes;
            prev = Some(key);
            if let (false, Some(kind)) = (repeat, kind) {
                let id = match i32::try_from(phys) {
                    Ok(p) if p != 0 => r.phys_id(kind.dim(), p),
                    _ => NO_MARKER,
                };
                r.push_elem(kind, tag, id);
            }
            std::mem::swap(&mut prev_nodes, &mut r.nodes);
        };
        if self.fmt.binary {
            self.sc.check_room(n, 16, "elements")?;
            self.sc.end_header_line()?;
            let mut read: u64 = 0;
            let mut buf = std::mem::take(&mut self.buf);
            while read < n {
                let at = self.sc.pos();
                let t = self.sc.bin_i32("an element block type")? as i64;
                let count = self.sc.bin_i32("an element block size")?;
                let ntags = self.sc.bin_i32("an element block tag count")?;
                let kind = self.kind_of(t, 0, at)?;
                let nn = kind.map_or(1, |k| k.vertex_count().unwrap_or(0));
                if count < 0 || ntags < 0 || count as u64 > n - read {
                    return Err(self.sc.err_at(
                        0,
                        at,
                        format!(
                            "wrong count: element block of {count} elements with {ntags} tags \
                             ({} of {n} elements left)",
                            n - read
                        ),
                    ));
                }
                let ntags = ntags as usize;
                let words = 1 + ntags + nn;
                let rec = 4 * words;
                self.sc
                    .check_room(count as u64, rec as u64, "elements in the block")?;
                let mut left = count as usize;
                while left > 0 {
                    let k = left.min((CHUNK * 8 / words).max(1));
                    let at = self.sc.pos();
                    self.sc.bytes(k * rec, &mut buf, "the element records")?;
                    for (j, r) in buf.chunks_exact(rec).enumerate() {
                        let at = at + (rec * j) as u64;
                        let word = |w: usize| rd_i32(&r[4 * w..], be) as i64;
                        let tag = word(0) as u64;
                        let phys = if ntags > 0 { word(1) } else { 0 };
                        let elementary = (ntags > 1).then(|| word(2));
                        self.nodes.clear();
                        for w in 1 + ntags..words {
                            let nt = word(w);
                            let idx = match u64::try_from(nt) {
                                Ok(nt) => self.node_index(nt, tag, 0, at)?,
                                Err(_) => {
                                    return Err(self.sc.err_at(
                                        0,
                                        at,
                                        format!("element {tag} references node tag {nt}"),
                                    ))
                                }
                            };
                            self.nodes.push(idx);
                        }
                        handle(self, kind, t, tag, phys, elementary);
                    }
                    left -= k;
                }
                read += count as u64;
            }
            self.buf = buf;
        } else {
            self.sc.check_room(n, 8, "elements")?;
            for _ in 0..n {
                let tag = self.sc.u64("an element tag")?;
                let line = self.sc.line();
                let t = self.sc.i64("an element type")?;
                let kind = self.kind_of(t, line, 0)?;
                let ntags = self.sc.u64("the number of element tags")?;
                let mut phys = 0;
                let mut elementary = None;
                for k in 0..ntags {
                    let v = self.sc.i64("an element tag")?;
                    if k == 0 {
                        phys = v;
                    } else if k == 1 {
                        elementary = Some(v);
                    }
                }
                let nn = kind.map_or(1, |k| k.vertex_count().unwrap_or(0));
                self.nodes.clear();
                for _ in 0..nn {
                    let nt = self.sc.u64("an element node tag")?;
                    let idx = self.node_index(nt, tag, line, 0)?;
                    self.nodes.push(idx);
                }
                self.sc.expect_eol("an element")?;
                handle(self, kind, t, tag, phys, elementary);
            }
        }
        Ok(())
    }

    fn elements_v4(&mut self) -> Result<()> {
        let st = self.fmt.size_t;
        let be = self.sc.big_endian;
        let binary = self.fmt.binary;
        let mut head = [0u64; 4];
        if binary {
            self.sc.end_header_line()?;
            for h in &mut head {
                *h = self.sc.bin_size(st, "the $Elements header")?;
            }
        } else {
            for (h, what) in head.iter_mut().zip([
                "the number of element blocks",
                "the number of elements",
                "the smallest element tag",
                "the largest element tag",
            ]) {
                *h = self.sc.u64(what)?;
            }
        }
        let [nblocks, nelems, _, _] = head;
        let (block_min, elem_min) = if binary {
            (12 + st as u64, 2 * st as u64)
        } else {
            (8, 4)
        };
        self.sc.check_room(nblocks, block_min, "element blocks")?;
        self.sc.check_room(nelems, elem_min, "elements")?;
        let mut total: u64 = 0;
        let mut buf = std::mem::take(&mut self.buf);
        for _ in 0..nblocks {
            let (at, line) = (self.sc.pos(), self.sc.line());
            let (edim, etag, t, count);
            if binary {
                edim = self.sc.bin_i32("an element block entity dimension")?;
                etag = self.sc.bin_i32("an element block entity tag")?;
                t = self.sc.bin_i32("an element block type")? as i64;
                count = self.sc.bin_size(st, "an element block size")?;
            } else {
                edim = self.sc.i32("an element block entity dimension")?;
                etag = self.sc.i32("an element block entity tag")?;
                t = self.sc.i64("an element block type")?;
                count = self.sc.u64("an element block size")?;
                self.sc.expect_eol("an element block header")?;
            }
            let line = if binary { line } else { self.sc.line() };
            let kind = self.kind_of(t, line, at)?;
            total = total.saturating_add(count);
            if total > nelems {
                return Err(self.sc.err_at(
                    line,
                    at,
                    format!(
                        "wrong count: the element blocks hold more than the {nelems} elements of the header"
                    ),
                ));
            }
            let phys = match (kind, self.entity_phys.get(&(edim, etag))) {
                (Some(k), Some(&p)) => self.phys_id(k.dim(), p),
                _ => NO_MARKER,
            };
            let nn = kind.map_or(1, |k| k.vertex_count().unwrap_or(0));
            if binary {
                let rec = st * (1 + nn);
                self.sc
                    .check_room(count, rec as u64, "elements in the block")?;
                let mut left = count as usize;
                while left > 0 {
                    let k = left.min(CHUNK);
                    let at = self.sc.pos();
                    self.sc.bytes(k * rec, &mut buf, "the element records")?;
                    for (j, r) in buf.chunks_exact(rec).enumerate() {
                        let at = at + (rec * j) as u64;
                        let tag = rd_size(r, st, be);
                        self.nodes.clear();
                        for w in 1..=nn {
                            let nt = rd_size(&r[st * w..], st, be);
                            let idx = self.node_index(nt, tag, 0, at)?;
                            self.nodes.push(idx);
                        }
                        if let Some(kind) = kind {
                            self.push_elem(kind, tag, phys);
                        }
                    }
                    left -= k;
                }
            } else {
                self.sc.check_room(count, 4, "elements in the block")?;
                for _ in 0..count {
                    let tag = self.sc.u64("an element tag")?;
                    let line = self.sc.line();
                    self.nodes.clear();
                    for _ in 0..nn {
                        let nt = self.sc.u64("an element node tag")?;
                        let idx = self.node_index(nt, tag, line, 0)?;
                        self.nodes.push(idx);
                    }
                    self.sc.expect_eol("an element")?;
                    if let Some(kind) = kind {
                        self.push_elem(kind, tag, phys);
                    }
                }
            }
        }
        self.buf = buf;
        if total != nelems {
            return Err(self.sc.err_here(format!(
                "wrong count: the header claims {nelems} elements, the blocks hold {total}"
            )));
        }
        Ok(())
    }

    /// `$NodeData` / `$ElementData`: string tags (name), real tags (time), integer tags
    /// (time step, components, count), then `count` records of a tag and the values.
    fn data_section(&mut self, section: &str) -> Result<()> {
        let nodes = section == "NodeData";
        if nodes && self.node_map.is_none() {
            return Err(self.sc.err("$NodeData before $Nodes"));
        }
        let ns = self.sc.u64("the number of string tags")?;
        self.sc.check_room(ns, 3, "string tags")?;
        let mut name = String::new();
        for k in 0..ns {
            self.sc.skip_ws()?;
            let line = self.sc.line();
            let s = self.sc.rest_of_line()?;
            let Some(s) = unquote(&s) else {
                return Err(self
                    .sc
                    .err_at(line, self.sc.pos(), "unterminated string tag"));
            };
            if k == 0 {
                name = s.to_string();
            }
        }
        let nr = self.sc.u64("the number of real tags")?;
        self.sc.check_room(nr, 2, "real tags")?;
        for _ in 0..nr {
            self.sc.f64("a real tag")?;
        }
        let ni = self.sc.u64("the number of integer tags")?;
        self.sc.check_room(ni, 2, "integer tags")?;
        let mut ints = [0i64; 3];
        for k in 0..ni {
            let v = self.sc.i64("an integer tag")?;
            if let Some(slot) = ints.get_mut(k as usize) {
                *slot = v;
            }
        }
        if ni < 3 {
            return Err(self.sc.err(format!(
                "${section} has {ni} integer tags; it needs time step, components and count"
            )));
        }
        let (comps, count) = (ints[1], ints[2]);
        if !(1..=1024).contains(&comps) || count < 0 {
            return Err(self.sc.err(format!(
                "${section} with {comps} components and {count} entries"
            )));
        }
        let comps = comps as usize;
        let count = count as u64;
        // The field array is entities × components whatever the entry count: bound it by
        // the file size so that a tiny section cannot claim gigabytes.
        let entities = if nodes {
            self.points.len()
        } else {
            self.sets.iter().map(|s| s.cells.len()).max().unwrap_or(0)
        };
        if (entities as u64).saturating_mul(comps as u64) > self.sc.file_len() {
            return Err(self.sc.err(format!(
                "${section} with {comps} components per entity is larger than the file"
            )));
        }
        let be = self.sc.big_endian;
        let rec = 4 + 8 * comps;
        let min = if self.fmt.binary {
            rec as u64
        } else {
            2 * (1 + comps as u64)
        };
        self.sc.check_room(count, min, "data entries")?;
        let mut tags = Vec::with_capacity(count as usize);
        let mut values = Vec::with_capacity(count as usize * comps);
        if self.fmt.binary {
            self.sc.end_header_line()?;
            let mut buf = std::mem::take(&mut self.buf);
            let mut left = count as usize;
            while left > 0 {
                let k = left.min(CHUNK);
                self.sc.bytes(k * rec, &mut buf, "the data records")?;
                for r in buf.chunks_exact(rec) {
                    tags.push(rd_i32(r, be) as u32 as u64);
                    values.extend((0..comps).map(|c| rd_f64(&r[4 + 8 * c..], be)));
                }
                left -= k;
            }
            self.buf = buf;
        } else {
            for _ in 0..count {
                tags.push(self.sc.u64("a data entity tag")?);
                for _ in 0..comps {
                    values.push(self.sc.f64("a data value")?);
                }
                self.sc.expect_eol("a data record")?;
            }
        }
        let end_line = self.sc.line();
        self.end(section)?;
        if nodes {
            let Some(map) = self.node_map.as_ref() else {
                return Err(self.sc.err("$NodeData before $Nodes"));
            };
            let mut data = vec![f64::NAN; self.points.len() * comps];
            for (k, &t) in tags.iter().enumerate() {
                let Some(i) = map.get(t) else {
                    return Err(self.sc.err_at(
                        end_line,
                        self.sc.pos(),
                        format!("$NodeData '{name}' has a value for node tag {t}, which $Nodes does not define"),
                    ));
                };
                let i = i as usize;
                data[i * comps..(i + 1) * comps]
                    .copy_from_slice(&values[k * comps..(k + 1) * comps]);
            }
            let field = Field {
                name,
                components: comps,
                data,
            };
            replace_field(&mut self.point_fields, field);
        } else {
            if !self.seen_elements {
                return Err(self.sc.err("$ElementData before $Elements"));
            }
            self.cell_data.push(PendingData {
                name,
                components: comps,
                tags,
                values,
            });
        }
        Ok(())
    }

    fn finish(mut self) -> Result<Mesh> {
        let path = self.sc.path();
        if self.node_map.is_none() {
            return Err(Error::parse(
                path,
                None,
                "no $Nodes section (truncated file?)",
            ));
        }
        if !self.seen_elements {
            return Err(Error::parse(
                path,
                None,
                "no $Elements section (truncated file?)",
            ));
        }
        let dim =
            match (1..=3).rev().find(|&d| !self.sets[d - 1].cells.is_empty()) {
                Some(d) if d >= 2 => d,
                _ => return Err(Error::parse(
                    path,
                    None,
                    "the file has no 2D or 3D elements (overmend needs a surface or volume mesh)",
                )),
            };
        if dim == 2 {
            self.flatten(path)?;
        }
        // Markers: named groups of the kept dimensions, then unnamed ones in use.
        let mut markers: Vec<Marker> = Vec::new();
        let mut by_group: HashMap<(usize, i32), u32> = HashMap::new();
        for (d, tag, name, _) in &self.names {
            if *d == dim || *d + 1 == dim {
                by_group.insert((*d, *tag), markers.len() as u32);
                markers.push(Marker {
                    name: name.clone(),
                    tag: *tag,
                    dim: *d,
                });
            }
        }
        let mut id_to_marker = vec![NO_MARKER; self.phys_list.len()];
        for (id, &(d, tag)) in self.phys_list.iter().enumerate() {
            if d != dim && d + 1 != dim {
                continue;
            }
            id_to_marker[id] = *by_group.entry((d, tag)).or_insert_with(|| {
                markers.push(Marker {
                    name: format!("physical_{tag}"),
                    tag,
                    dim: d,
                });
                (markers.len() - 1) as u32
            });
        }
        let [s1, s2, s3] = self.sets;
        let (mut cells, mut boundary) = if dim == 3 { (s3, s2) } else { (s2, s1) };
        for set in [&mut cells, &mut boundary] {
            for p in &mut set.phys {
                if *p != NO_MARKER {
                    *p = id_to_marker[*p as usize];
                }
            }
        }
        let mut cell_fields: Vec<Field> = Vec::new();
        if !self.cell_data.is_empty() {
            let mut runs = cells.tags.0.clone();
            runs.sort_unstable();
            let n = cells.cells.len();
            for d in self.cell_data {
                let comps = d.components;
                let mut data = vec![f64::NAN; n * comps];
                let mut any = false;
                for (k, &t) in d.tags.iter().enumerate() {
                    if let Some(i) = TagRuns::find_sorted(&runs, t) {
                        let i = i as usize;
                        data[i * comps..(i + 1) * comps]
                            .copy_from_slice(&d.values[k * comps..(k + 1) * comps]);
                        any = true;
                    }
                }
                if any || d.tags.is_empty() {
                    replace_field(
                        &mut cell_fields,
                        Field {
                            name: d.name,
                            components: comps,
                            data,
                        },
                    );
                }
            }
        }
        Ok(Mesh {
            dim,
            points: self.points,
            cells: cells.cells,
            cell_marker: cells.phys,
            boundary: boundary.cells,
            boundary_marker: boundary.phys,
            markers,
            point_fields: self.point_fields,
            cell_fields,
            polyhedra_split: None,
        })
    }

    /// A 2D mesh must lie in z = 0 (to round-off); z is then cleared.
    fn flatten(&mut self, path: &std::path::Path) -> Result<()> {
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for p in &self.points {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let extent = (hi - lo).truncate().max_element().max(f64::MIN_POSITIVE);
        let tol = 1e-9 * extent;
        if let Some(k) = self.points.iter().position(|p| p.z.abs() > tol) {
            return Err(Error::parse(
                path,
                None,
                format!(
                    "the surface mesh is not planar in z = 0: node {} has z = {} (overmend's 2D \
                     meshes lie in the plane z = 0)",
                    self.node_tags[k], self.points[k].z
                ),
            ));
        }
        for p in &mut self.points {
            p.z = 0.0;
        }
        Ok(())
    }
}

fn replace_field(fields: &mut Vec<Field>, field: Field) {
    match fields.iter_mut().find(|f| f.name == field.name) {
        Some(f) => *f = field,
        None => fields.push(field),
    }
}

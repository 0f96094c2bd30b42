//! Legacy VTK: reader for versions 2.0–5.1 (ASCII and big-endian BINARY, `CELLS` in the
//! classic count-prefixed layout or 5.x's `OFFSETS`/`CONNECTIVITY`), writer for 4.2 BINARY.

use std::io::{self, Write};

use glam::DVec3;

use super::{line_of, ParseError, Prepared, RawArray, RawGrid, Scalar};

/// Which attribute block the parser is in.
#[derive(Clone, Copy, PartialEq)]
enum Section {
    Dataset,
    Point(usize),
    Cell(usize),
}

struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
    binary: bool,
}

type PResult<T> = std::result::Result<T, ParseError>;

fn is_ws(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\r' | b'\n' | b'\x0b' | b'\x0c')
}

fn lossy(t: &[u8]) -> String {
    let s = String::from_utf8_lossy(t);
    if s.chars().count() > 40 {
        format!("{}...", s.chars().take(40).collect::<String>())
    } else {
        s.into_owned()
    }
}

impl<'a> Cursor<'a> {
    fn err(&self, at: usize, msg: impl Into<String>) -> ParseError {
        let msg = msg.into();
        if self.binary {
            ParseError {
                line: None,
                msg: format!("{msg} (at byte {at})"),
            }
        } else {
            ParseError {
                line: Some(line_of(self.b, at)),
                msg,
            }
        }
    }

    fn eof_err(&self, what: &str) -> ParseError {
        self.err(
            self.b.len(),
            format!("unexpected end of file, expected {what}"),
        )
    }

    /// Next whitespace-delimited token, crossing lines.
    fn token(&mut self) -> Option<(usize, &'a [u8])> {
        while self.pos < self.b.len() && is_ws(self.b[self.pos]) {
            self.pos += 1;
        }
        self.word()
    }

    /// Next token on the current line, if any.
    fn token_in_line(&mut self) -> Option<(usize, &'a [u8])> {
        while self.pos < self.b.len() && matches!(self.b[self.pos], b' ' | b'\t' | b'\r') {
            self.pos += 1;
        }
        if self.pos >= self.b.len() || self.b[self.pos] == b'\n' {
            return None;
        }
        self.word()
    }

    fn word(&mut self) -> Option<(usize, &'a [u8])> {
        let start = self.pos;
        while self.pos < self.b.len() && !is_ws(self.b[self.pos]) {
            self.pos += 1;
        }
        (self.pos > start).then(|| (start, &self.b[start..self.pos]))
    }

    fn need_in_line(&mut self, what: &str) -> PResult<(usize, &'a [u8])> {
        let here = self.pos;
        self.token_in_line()
            .ok_or_else(|| self.err(here, format!("expected {what} on this line")))
    }

    fn count_in_line(&mut self, what: &str) -> PResult<usize> {
        let (at, t) = self.need_in_line(what)?;
        std::str::from_utf8(t)
            .ok()
            .and_then(|s| s.parse::<usize>().ok())
            .ok_or_else(|| self.err(at, format!("expected {what}, found '{}'", lossy(t))))
    }

    fn scalar_in_line(&mut self) -> PResult<Scalar> {
        let (at, t) = self.need_in_line("a data type")?;
        if t.eq_ignore_ascii_case(b"bit") {
            return Err(self.err(at, "bit arrays are not supported"));
        }
        Scalar::from_legacy(t)
            .ok_or_else(|| self.err(at, format!("unknown data type '{}'", lossy(t))))
    }

    fn name_in_line(&mut self, what: &str) -> PResult<String> {
        let (_, t) = self.need_in_line(what)?;
        Ok(decode_name(t))
    }

    /// Moves past the end of the current line (binary data starts right after it).
    fn finish_line(&mut self) {
        while self.pos < self.b.len() && self.b[self.pos] != b'\n' {
            self.pos += 1;
        }
        self.pos = (self.pos + 1).min(self.b.len());
    }

    /// Whether the next token is `kw`. Right after a header line of a binary file
    /// (`after_header`) no whitespace is skipped, since data bytes could look like whitespace.
    fn at_keyword(&mut self, kw: &[u8], after_header: bool) -> bool {
        let mut p = self.pos;
        if !(self.binary && after_header) {
            while p < self.b.len() && is_ws(self.b[p]) {
                p += 1;
            }
        }
        let end = p + kw.len();
        end <= self.b.len()
            && self.b[p..end].eq_ignore_ascii_case(kw)
            && self.b.get(end).map_or(true, |&c| is_ws(c))
    }

    /// Checks that `n` values of `size` bytes can be present before anything is allocated.
    fn check_room(&self, n: usize, size: usize, what: &str) -> PResult<()> {
        let left = self.b.len() - self.pos;
        // An ASCII value takes at least one character and a separator (the last one none).
        let fits = if self.binary {
            n.checked_mul(size).is_some_and(|b| b <= left)
        } else {
            n <= left / 2 + 1
        };
        if fits {
            Ok(())
        } else {
            Err(self.err(
                self.pos,
                format!("{what}: {n} values claimed, but only {left} bytes remain in the file"),
            ))
        }
    }

    fn read_f64s(&mut self, n: usize, ty: Scalar, what: &str) -> PResult<Vec<f64>> {
        self.check_room(n, ty.size(), what)?;
        let mut out = Vec::with_capacity(n);
        if self.binary {
            let s = ty.size();
            let bytes = &self.b[self.pos..self.pos + n * s];
            out.extend(bytes.chunks_exact(s).map(|c| ty.f64_at(c, false)));
            self.pos += n * s;
        } else {
            for _ in 0..n {
                let (at, t) = self.token().ok_or_else(|| self.eof_err(what))?;
                let v = std::str::from_utf8(t)
                    .ok()
                    .and_then(|s| s.parse::<f64>().ok())
                    .ok_or_else(|| {
                        self.err(at, format!("{what}: '{}' is not a number", lossy(t)))
                    })?;
                out.push(v);
            }
        }
        Ok(out)
    }

    fn read_i64s(&mut self, n: usize, ty: Scalar, what: &str) -> PResult<Vec<i64>> {
        self.check_room(n, ty.size(), what)?;
        let mut out = Vec::with_capacity(n);
        if self.binary {
            let s = ty.size();
            for k in 0..n {
                let at = self.pos + k * s;
                let v = ty.i64_at(&self.b[at..at + s], false).ok_or_else(|| {
                    self.err(at, format!("{what}: value {k} is not a 64-bit integer"))
                })?;
                out.push(v);
            }
            self.pos += n * s;
        } else {
            for _ in 0..n {
                let (at, t) = self.token().ok_or_else(|| self.eof_err(what))?;
                let v = std::str::from_utf8(t)
                    .ok()
                    .and_then(|s| s.parse::<i64>().ok())
                    .ok_or_else(|| {
                        self.err(at, format!("{what}: '{}' is not an integer", lossy(t)))
                    })?;
                out.push(v);
            }
        }
        Ok(out)
    }

    /// Skips a `METADATA` block: lines up to the next blank line.
    fn skip_metadata(&mut self) {
        self.finish_line();
        while self.pos < self.b.len() {
            let start = self.pos;
            self.finish_line();
            if self.b[start..self.pos].iter().all(|&c| is_ws(c)) {
                break;
            }
        }
    }

    /// Reads the arrays of a `FIELD name k` block (header already consumed up to `k`).
    fn field_arrays(&mut self, k: usize, out: &mut Vec<RawArray>) -> PResult<()> {
        self.finish_line();
        for _ in 0..k {
            let (at, t) = self.token().ok_or_else(|| self.eof_err("a field array"))?;
            if t.eq_ignore_ascii_case(b"NULL_ARRAY") {
                self.finish_line();
                continue;
            }
            if t.eq_ignore_ascii_case(b"METADATA") {
                self.skip_metadata();
                continue;
            }
            let name = decode_name(t);
            let comps = self.count_in_line("a component count")?;
            let tuples = self.count_in_line("a tuple count")?;
            let ty = self.scalar_in_line()?;
            self.finish_line();
            let n = comps
                .checked_mul(tuples)
                .ok_or_else(|| self.err(at, format!("field array '{name}' is too large")))?;
            if comps == 0 {
                return Err(self.err(at, format!("field array '{name}' has 0 components")));
            }
            let data = self.read_f64s(n, ty, &format!("field array '{name}'"))?;
            out.push(RawArray { name, comps, data });
            if self.at_keyword(b"METADATA", false) {
                self.token();
                self.skip_metadata();
            }
        }
        Ok(())
    }
}

/// Decodes VTK's `%XX` escapes in a legacy array name.
fn decode_name(t: &[u8]) -> String {
    let hex = |c: u8| (c as char).to_digit(16).map(|d| d as u8);
    let mut out = Vec::with_capacity(t.len());
    let mut i = 0;
    while i < t.len() {
        if t[i] == b'%' && i + 2 < t.len() {
            if let (Some(h), Some(l)) = (hex(t[i + 1]), hex(t[i + 2])) {
                out.push(h * 16 + l);
                i += 3;
                continue;
            }
        }
        out.push(t[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// VTK's legacy name encoding: bytes outside `!`..`~`, `%` and `"` become `%XX`.
fn encode_name(name: &str) -> String {
    if name.is_empty() {
        return "unnamed".into();
    }
    let mut s = String::with_capacity(name.len());
    for &c in name.as_bytes() {
        if (0x21..=0x7e).contains(&c) && c != b'%' && c != b'"' {
            s.push(c as char);
        } else {
            s.push_str(&format!("%{c:02X}"));
        }
    }
    s
}

pub(super) fn parse(b: &[u8]) -> PResult<RawGrid> {
    let mut c = Cursor {
        b,
        pos: 0,
        binary: false,
    };
    // Header: "# vtk DataFile Version x.y", a title line, ASCII | BINARY.
    let first_end = b.iter().position(|&x| x == b'\n').unwrap_or(b.len());
    let first = String::from_utf8_lossy(&b[..first_end]).to_ascii_lowercase();
    let Some(vpos) = first
        .strip_prefix('#')
        .filter(|s| s.contains("vtk") && s.contains("datafile"))
        .and_then(|s| s.find("version").map(|p| p + 1 + "version".len()))
    else {
        return Err(c.err(
            0,
            "not a legacy VTK file (the first line must be '# vtk DataFile Version x.y')",
        ));
    };
    // The version is checked for form only: both CELLS layouts are told apart by content.
    let _major: u32 = first[vpos..]
        .trim()
        .split('.')
        .next()
        .and_then(|m| m.parse().ok())
        .ok_or_else(|| c.err(0, "unreadable version number on the first line"))?;
    c.pos = first_end;
    c.finish_line();
    c.finish_line(); // title
    let (at, ft) = c.token().ok_or_else(|| c.eof_err("ASCII or BINARY"))?;
    c.binary = if ft.eq_ignore_ascii_case(b"ASCII") {
        false
    } else if ft.eq_ignore_ascii_case(b"BINARY") {
        true
    } else {
        return Err(c.err(
            at,
            format!("expected ASCII or BINARY, found '{}'", lossy(ft)),
        ));
    };
    c.finish_line();

    let mut g = RawGrid::default();
    let mut section = Section::Dataset;
    let mut dataset = false;
    let (mut have_points, mut have_cells, mut have_types) = (false, false, false);
    while let Some((at, kw)) = c.token() {
        let kw_up = kw.to_ascii_uppercase();
        match kw_up.as_slice() {
            b"DATASET" => {
                let (tat, t) = c.need_in_line("a dataset type")?;
                if !t.eq_ignore_ascii_case(b"UNSTRUCTURED_GRID") {
                    return Err(c.err(
                        tat,
                        format!(
                            "dataset type {} is not supported (overmend reads UNSTRUCTURED_GRID)",
                            lossy(t)
                        ),
                    ));
                }
                dataset = true;
                c.finish_line();
            }
            b"POINTS" => {
                let n = c.count_in_line("the point count")?;
                let ty = c.scalar_in_line()?;
                c.finish_line();
                let n3 = n
                    .checked_mul(3)
                    .ok_or_else(|| c.err(at, "point count too large"))?;
                let v = c.read_f64s(n3, ty, "POINTS")?;
                g.points = v
                    .chunks_exact(3)
                    .map(|p| DVec3::new(p[0], p[1], p[2]))
                    .collect();
                have_points = true;
            }
            b"CELLS" => {
                let a = c.count_in_line("the cell count")?;
                let size = c.count_in_line("the cell list size")?;
                c.finish_line();
                if c.at_keyword(b"OFFSETS", true) {
                    // 5.x: a = number of offsets (cells + 1), size = connectivity length.
                    c.token();
                    let ty = c.scalar_in_line()?;
                    c.finish_line();
                    let offs = c.read_i64s(a, ty, "OFFSETS")?;
                    if !c.at_keyword(b"CONNECTIVITY", false) {
                        return Err(c.err(c.pos, "expected CONNECTIVITY after OFFSETS"));
                    }
                    c.token();
                    let ty = c.scalar_in_line()?;
                    c.finish_line();
                    g.conn = c.read_i64s(size, ty, "CONNECTIVITY")?;
                    if offs.first().is_some_and(|&o| o != 0)
                        || offs.windows(2).any(|w| w[1] < w[0])
                        || offs.last().copied().unwrap_or(0) != size as i64
                    {
                        return Err(c.err(
                            at,
                            format!("OFFSETS must rise from 0 to the CONNECTIVITY length {size}"),
                        ));
                    }
                    g.offsets = if offs.is_empty() {
                        vec![0]
                    } else {
                        offs.iter().map(|&o| o as usize).collect()
                    };
                } else {
                    let list = c.read_i64s(size, Scalar::I32, "CELLS")?;
                    g.offsets = Vec::with_capacity(a.min(size) + 1);
                    g.offsets.push(0);
                    g.conn = Vec::with_capacity(size.saturating_sub(a));
                    let mut p = 0;
                    for i in 0..a {
                        let k = list.get(p).copied().unwrap_or(-1);
                        let end = p.saturating_add(1).saturating_add(k.max(0) as usize);
                        if k < 0 || end > list.len() {
                            return Err(c.err(
                                at,
                                format!(
                                    "CELLS: cell {i} does not fit in the declared list size {size}"
                                ),
                            ));
                        }
                        g.conn.extend_from_slice(&list[p + 1..end]);
                        g.offsets.push(g.conn.len());
                        p = end;
                    }
                    if p != list.len() {
                        return Err(c.err(
                            at,
                            format!("CELLS: {a} cells use {p} of the declared {size} values"),
                        ));
                    }
                }
                have_cells = true;
            }
            b"CELL_TYPES" => {
                let n = c.count_in_line("the cell type count")?;
                c.finish_line();
                g.types = c.read_i64s(n, Scalar::I32, "CELL_TYPES")?;
                have_types = true;
            }
            b"FIELD" => {
                let _name = c.need_in_line("a field name")?;
                let k = c.count_in_line("the array count")?;
                let mut arrays = Vec::new();
                c.field_arrays(k, &mut arrays)?;
                match section {
                    Section::Dataset => g.field_arrays.extend(arrays),
                    Section::Point(_) => g.point_arrays.extend(arrays),
                    Section::Cell(_) => g.cell_arrays.extend(arrays),
                }
            }
            b"METADATA" => c.skip_metadata(),
            b"POINT_DATA" => {
                section = Section::Point(c.count_in_line("the point count")?);
                c.finish_line();
            }
            b"CELL_DATA" => {
                section = Section::Cell(c.count_in_line("the cell count")?);
                c.finish_line();
            }
            b"SCALARS"
            | b"VECTORS"
            | b"NORMALS"
            | b"TENSORS"
            | b"TENSORS6"
            | b"TEXTURE_COORDINATES"
            | b"COLOR_SCALARS"
            | b"LOOKUP_TABLE"
            | b"GLOBAL_IDS"
            | b"PEDIGREE_IDS" => {
                let n = match section {
                    Section::Point(n) | Section::Cell(n) => n,
                    Section::Dataset => {
                        return Err(c.err(
                            at,
                            format!(
                                "{} outside POINT_DATA or CELL_DATA",
                                String::from_utf8_lossy(&kw_up)
                            ),
                        ))
                    }
                };
                let name = c.name_in_line("an array name")?;
                let (comps, ty) = match kw_up.as_slice() {
                    b"SCALARS" => {
                        let ty = c.scalar_in_line()?;
                        let comps = match c.token_in_line() {
                            Some((cat, t)) => std::str::from_utf8(t)
                                .ok()
                                .and_then(|s| s.parse::<usize>().ok())
                                .filter(|&k| (1..=4).contains(&k))
                                .ok_or_else(|| {
                                    c.err(cat, format!("bad component count '{}'", lossy(t)))
                                })?,
                            None => 1,
                        };
                        c.finish_line();
                        if c.at_keyword(b"LOOKUP_TABLE", true) {
                            c.token();
                            c.finish_line();
                        }
                        (comps, ty)
                    }
                    b"VECTORS" | b"NORMALS" => (3, c.scalar_in_line()?),
                    b"TENSORS" => (9, c.scalar_in_line()?),
                    b"TENSORS6" => (6, c.scalar_in_line()?),
                    b"TEXTURE_COORDINATES" => {
                        let d = c.count_in_line("a dimension")?;
                        if !(1..=3).contains(&d) {
                            return Err(c.err(at, format!("texture dimension {d}")));
                        }
                        (d, c.scalar_in_line()?)
                    }
                    b"COLOR_SCALARS" => {
                        let k = c.count_in_line("a component count")?;
                        if k == 0 {
                            return Err(c.err(at, "COLOR_SCALARS with 0 components"));
                        }
                        (k, if c.binary { Scalar::U8 } else { Scalar::F32 })
                    }
                    b"LOOKUP_TABLE" => {
                        // A colour table: `size` RGBA entries, not per point or cell.
                        let size = c.count_in_line("the table size")?;
                        c.finish_line();
                        let ty = if c.binary { Scalar::U8 } else { Scalar::F32 };
                        let n4 = size
                            .checked_mul(4)
                            .ok_or_else(|| c.err(at, "table too large"))?;
                        c.read_f64s(n4, ty, "LOOKUP_TABLE")?;
                        continue;
                    }
                    _ => (1, c.scalar_in_line()?),
                };
                if !kw_up.starts_with(b"SCALARS") {
                    c.finish_line();
                }
                let total = n
                    .checked_mul(comps)
                    .ok_or_else(|| c.err(at, "array too large"))?;
                let mut data = c.read_f64s(total, ty, &format!("array '{name}'"))?;
                if kw_up.as_slice() == b"COLOR_SCALARS" && c.binary {
                    data.iter_mut().for_each(|v| *v /= 255.0);
                }
                let arr = RawArray { name, comps, data };
                match section {
                    Section::Point(_) => g.point_arrays.push(arr),
                    _ => g.cell_arrays.push(arr),
                }
                if c.at_keyword(b"METADATA", false) {
                    c.token();
                    c.skip_metadata();
                }
            }
            _ => {
                return Err(c.err(at, format!("unexpected keyword '{}'", lossy(kw))));
            }
        }
    }
    if !dataset {
        return Err(c.err(b.len(), "no DATASET UNSTRUCTURED_GRID section"));
    }
    if !have_points {
        return Err(c.err(b.len(), "no POINTS section"));
    }
    if !have_cells || !have_types {
        return Err(c.err(b.len(), "CELLS and CELL_TYPES sections are required"));
    }
    if g.types.len() + 1 != g.offsets.len() {
        return Err(c.err(
            b.len(),
            format!(
                "CELLS lists {} cells but CELL_TYPES {}",
                g.offsets.len() - 1,
                g.types.len()
            ),
        ));
    }
    Ok(g)
}

/// Buffers big-endian values and hands them to `w` in large chunks.
struct BeWriter<'w> {
    w: &'w mut dyn Write,
    buf: Vec<u8>,
}

impl BeWriter<'_> {
    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.buf.extend_from_slice(bytes);
        if self.buf.len() >= 1 << 16 {
            self.w.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }

    fn end(&mut self) -> io::Result<()> {
        self.buf.push(b'\n');
        self.w.write_all(&self.buf)?;
        self.buf.clear();
        Ok(())
    }
}

pub(super) fn write(p: &Prepared, w: &mut dyn Write) -> io::Result<()> {
    let mesh = p.mesh;
    let ne = p.num_elements();
    let size = ne + p.conn.len();
    if size > i32::MAX as usize || mesh.points.len() > i32::MAX as usize {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "mesh too large for legacy VTK (32-bit cell lists); write .vtu instead",
        ));
    }
    writeln!(w, "# vtk DataFile Version 4.2")?;
    writeln!(w, "overmend mesh (dim {})", mesh.dim)?;
    writeln!(w, "BINARY")?;
    writeln!(w, "DATASET UNSTRUCTURED_GRID")?;
    writeln!(w, "POINTS {} double", mesh.points.len())?;
    let mut bw = BeWriter {
        w,
        buf: Vec::with_capacity(1 << 17),
    };
    for q in &mesh.points {
        for v in [q.x, q.y, q.z] {
            bw.put(&v.to_be_bytes())?;
        }
    }
    bw.end()?;
    writeln!(bw.w, "CELLS {ne} {size}")?;
    let mut start = 0usize;
    for &end in &p.ends {
        let end = end as usize;
        bw.put(&((end - start) as i32).to_be_bytes())?;
        for &n in &p.conn[start..end] {
            bw.put(&(n as i32).to_be_bytes())?;
        }
        start = end;
    }
    bw.end()?;
    writeln!(bw.w, "CELL_TYPES {ne}")?;
    for &t in &p.types {
        bw.put(&(t as i32).to_be_bytes())?;
    }
    bw.end()?;
    if !p.names.is_empty() {
        writeln!(bw.w, "FIELD FieldData {}", p.names.len())?;
        for (name, tag, dim) in &p.names {
            writeln!(bw.w, "{} 1 2 int", encode_name(name))?;
            bw.put(&tag.to_be_bytes())?;
            bw.put(&dim.to_be_bytes())?;
            bw.end()?;
        }
    }
    writeln!(bw.w, "CELL_DATA {ne}")?;
    writeln!(bw.w, "FIELD FieldData {}", 1 + p.cell_fields.len())?;
    writeln!(bw.w, "{} 1 {ne} int", super::MARKER_ARRAY)?;
    for &t in &p.tags {
        bw.put(&t.to_be_bytes())?;
    }
    bw.end()?;
    for (name, comps, data) in &p.cell_fields {
        writeln!(bw.w, "{} {comps} {ne} double", encode_name(name))?;
        for v in data {
            bw.put(&v.to_be_bytes())?;
        }
        bw.end()?;
    }
    if !mesh.point_fields.is_empty() {
        writeln!(bw.w, "POINT_DATA {}", mesh.points.len())?;
        writeln!(bw.w, "FIELD FieldData {}", mesh.point_fields.len())?;
        for f in &mesh.point_fields {
            writeln!(
                bw.w,
                "{} {} {} double",
                encode_name(&f.name),
                f.components,
                mesh.points.len()
            )?;
            for v in &f.data {
                bw.put(&v.to_be_bytes())?;
            }
            bw.end()?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_percent_encoding() {
        for name in ["inlet", "far field", "100%", "a\"b", "wand–süd", "x\ty"] {
            let enc = encode_name(name);
            assert!(!enc.bytes().any(is_ws), "{enc}");
            assert_eq!(decode_name(enc.as_bytes()), name);
        }
        assert_eq!(decode_name(b"%zz%4"), "%zz%4");
    }
}

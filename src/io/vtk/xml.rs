//! XML `.vtu`: a reader for the XML subset VTK writers produce (elements, attributes, text,
//! comments, processing instructions, CDATA, and the `<AppendedData>` block whose raw bytes
//! are not XML at all), and a writer.

use std::borrow::Cow;
use std::io::{self, Read, Write};

use glam::DVec3;

use super::{line_of, ParseError, Prepared, RawArray, RawGrid, Scalar, VTK_POLYHEDRON};

type PResult<T> = std::result::Result<T, ParseError>;

fn err_at(b: &[u8], pos: usize, msg: impl Into<String>) -> ParseError {
    ParseError {
        line: Some(line_of(b, pos)),
        msg: msg.into(),
    }
}

fn is_ws(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\r' | b'\n')
}

#[derive(Debug)]
struct Elem<'a> {
    name: &'a str,
    attrs: Vec<(&'a str, String)>,
    children: Vec<Elem<'a>>,
    /// Byte ranges of the text content, child elements excluded.
    text: Vec<(usize, usize)>,
    pos: usize,
}

impl<'a> Elem<'a> {
    fn attr(&self, key: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, v)| v.as_str())
    }

    fn children_named<'s>(&'s self, name: &'s str) -> impl Iterator<Item = &'s Elem<'a>> + 's {
        self.children.iter().filter(move |c| c.name == name)
    }

    fn child(&self, name: &str) -> Option<&Elem<'a>> {
        self.children.iter().find(|c| c.name == name)
    }

    fn walk<'s>(&'s self, f: &mut impl FnMut(&'s Elem<'a>)) {
        f(self);
        for c in &self.children {
            c.walk(f);
        }
    }
}

/// Where the appended data lies: after the `_`, up to `</AppendedData>`.
#[derive(Clone, Copy)]
struct Appended {
    base64: bool,
    start: usize,
    end: usize,
}

const MAX_DEPTH: usize = 64;
const APPENDED_END: &[u8] = b"</AppendedData>";

fn find(b: &[u8], from: usize, pat: &[u8]) -> Option<usize> {
    if from >= b.len() {
        return None;
    }
    b[from..]
        .windows(pat.len())
        .position(|w| w == pat)
        .map(|p| p + from)
}

fn read_name(b: &[u8], pos: usize) -> PResult<(&str, usize)> {
    let mut p = pos;
    while p < b.len() && (b[p].is_ascii_alphanumeric() || matches!(b[p], b'_' | b':' | b'.' | b'-'))
    {
        p += 1;
    }
    if p == pos {
        return Err(err_at(b, pos, "malformed XML: expected a name"));
    }
    // Only ASCII bytes were accepted above.
    let name = std::str::from_utf8(&b[pos..p]).unwrap_or_default();
    Ok((name, p))
}

fn decode_entities(b: &[u8], pos: usize, raw: &[u8]) -> PResult<String> {
    let s = std::str::from_utf8(raw)
        .map_err(|_| err_at(b, pos, "attribute value is not valid UTF-8"))?;
    if !s.contains('&') {
        return Ok(s.to_owned());
    }
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        rest = &rest[i..];
        let Some(semi) = rest.find(';') else { break };
        let ent = &rest[1..semi];
        let c = match ent {
            "lt" => Some('<'),
            "gt" => Some('>'),
            "amp" => Some('&'),
            "quot" => Some('"'),
            "apos" => Some('\''),
            _ => ent
                .strip_prefix("#x")
                .or_else(|| ent.strip_prefix("#X"))
                .and_then(|h| u32::from_str_radix(h, 16).ok())
                .or_else(|| ent.strip_prefix('#').and_then(|d| d.parse().ok()))
                .and_then(char::from_u32),
        };
        match c {
            Some(c) => {
                out.push(c);
                rest = &rest[semi + 1..];
            }
            None => {
                out.push('&');
                rest = &rest[1..];
            }
        }
    }
    out.push_str(rest);
    Ok(out)
}

fn attach<'a>(
    b: &[u8],
    stack: &mut [Elem<'a>],
    root: &mut Option<Elem<'a>>,
    e: Elem<'a>,
) -> PResult<()> {
    if let Some(parent) = stack.last_mut() {
        parent.children.push(e);
    } else if root.is_some() {
        return Err(err_at(b, e.pos, "malformed XML: a second root element"));
    } else {
        *root = Some(e);
    }
    Ok(())
}

fn parse_dom(b: &[u8]) -> PResult<(Elem<'_>, Option<Appended>)> {
    let mut stack: Vec<Elem> = Vec::new();
    let mut root: Option<Elem> = None;
    let mut appended: Option<Appended> = None;
    // Skip a UTF-8 byte-order mark.
    let mut pos = if b.starts_with(b"\xEF\xBB\xBF") { 3 } else { 0 };
    let unterminated = |what: &str, at: usize| err_at(b, at, format!("unterminated {what}"));
    while pos < b.len() {
        if b[pos] != b'<' {
            let end = b[pos..]
                .iter()
                .position(|&c| c == b'<')
                .map_or(b.len(), |p| p + pos);
            let blank = b[pos..end].iter().all(|&c| is_ws(c));
            if let Some(top) = stack.last_mut() {
                if !blank {
                    top.text.push((pos, end));
                }
            } else if !blank {
                return Err(err_at(
                    b,
                    pos,
                    "malformed XML: text outside the root element",
                ));
            }
            pos = end;
            continue;
        }
        let rest = &b[pos..];
        if rest.starts_with(b"<?") {
            pos = find(b, pos, b"?>").ok_or_else(|| unterminated("<?...?>", pos))? + 2;
        } else if rest.starts_with(b"<!--") {
            pos = find(b, pos + 4, b"-->").ok_or_else(|| unterminated("comment", pos))? + 3;
        } else if rest.starts_with(b"<![CDATA[") {
            let e = find(b, pos + 9, b"]]>").ok_or_else(|| unterminated("CDATA", pos))?;
            if let Some(top) = stack.last_mut() {
                top.text.push((pos + 9, e));
            }
            pos = e + 3;
        } else if rest.starts_with(b"<!") {
            pos = find(b, pos, b">").ok_or_else(|| unterminated("<!...>", pos))? + 1;
        } else if rest.starts_with(b"</") {
            let (name, mut p) = read_name(b, pos + 2)?;
            while p < b.len() && is_ws(b[p]) {
                p += 1;
            }
            if b.get(p) != Some(&b'>') {
                return Err(err_at(b, p, format!("malformed end tag </{name}")));
            }
            let e = stack
                .pop()
                .ok_or_else(|| err_at(b, pos, format!("unexpected end tag </{name}>")))?;
            if e.name != name {
                return Err(err_at(
                    b,
                    pos,
                    format!(
                        "end tag </{name}> does not close <{}> (opened on line {})",
                        e.name,
                        line_of(b, e.pos)
                    ),
                ));
            }
            attach(b, &mut stack, &mut root, e)?;
            pos = p + 1;
        } else {
            let (name, mut p) = read_name(b, pos + 1)?;
            let mut attrs = Vec::new();
            let self_closing = loop {
                while p < b.len() && is_ws(b[p]) {
                    p += 1;
                }
                match b.get(p) {
                    None => return Err(unterminated(&format!("<{name}> tag"), pos)),
                    Some(b'>') => {
                        p += 1;
                        break false;
                    }
                    Some(b'/') if b.get(p + 1) == Some(&b'>') => {
                        p += 2;
                        break true;
                    }
                    _ => {
                        let (key, mut q) = read_name(b, p)?;
                        while q < b.len() && is_ws(b[q]) {
                            q += 1;
                        }
                        if b.get(q) != Some(&b'=') {
                            return Err(err_at(b, q, format!("attribute {key} has no value")));
                        }
                        q += 1;
                        while q < b.len() && is_ws(b[q]) {
                            q += 1;
                        }
                        let quote = match b.get(q) {
                            Some(&c @ (b'"' | b'\'')) => c,
                            _ => {
                                return Err(err_at(b, q, format!("attribute {key} is not quoted")))
                            }
                        };
                        let vend = b[q + 1..]
                            .iter()
                            .position(|&c| c == quote)
                            .map(|e| e + q + 1)
                            .ok_or_else(|| unterminated(&format!("attribute {key}"), q))?;
                        attrs.push((key, decode_entities(b, q, &b[q + 1..vend])?));
                        p = vend + 1;
                    }
                }
            };
            if root.is_some() && stack.is_empty() {
                return Err(err_at(
                    b,
                    pos,
                    "malformed XML: content after the root element",
                ));
            }
            let elem = Elem {
                name,
                attrs,
                children: Vec::new(),
                text: Vec::new(),
                pos,
            };
            if name == "AppendedData" && !self_closing {
                let base64 = match elem.attr("encoding").unwrap_or("raw") {
                    "raw" => false,
                    "base64" => true,
                    other => {
                        return Err(err_at(
                            b,
                            pos,
                            format!("unknown AppendedData encoding '{other}'"),
                        ))
                    }
                };
                let mut s = p;
                while s < b.len() && is_ws(b[s]) {
                    s += 1;
                }
                if b.get(s) != Some(&b'_') {
                    return Err(err_at(b, s, "AppendedData must start with '_'"));
                }
                // Raw data may hold any byte, so its end is found from the file's end.
                let end = b
                    .windows(APPENDED_END.len())
                    .rposition(|w| w == APPENDED_END)
                    .filter(|&e| e > s)
                    .ok_or_else(|| unterminated("AppendedData", pos))?;
                if appended.is_some() {
                    return Err(err_at(b, pos, "two AppendedData blocks"));
                }
                appended = Some(Appended {
                    base64,
                    start: s + 1,
                    end,
                });
                attach(b, &mut stack, &mut root, elem)?;
                pos = end + APPENDED_END.len();
                continue;
            }
            if self_closing {
                attach(b, &mut stack, &mut root, elem)?;
            } else {
                if stack.len() >= MAX_DEPTH {
                    return Err(err_at(b, pos, "XML nested too deeply"));
                }
                stack.push(elem);
            }
            pos = p;
        }
    }
    if let Some(e) = stack.last() {
        return Err(err_at(
            b,
            b.len(),
            format!(
                "unexpected end of file inside <{}> (opened on line {})",
                e.name,
                line_of(b, e.pos)
            ),
        ));
    }
    let root = root.ok_or_else(|| err_at(b, 0, "no XML element found"))?;
    Ok((root, appended))
}

/// Decodes base64, skipping whitespace and restarting after padding: VTK and meshio encode a
/// binary array's header and its data as two separate base64 strings placed end to end.
fn b64_decode(text: &[u8], out: &mut Vec<u8>) -> std::result::Result<(), String> {
    let (mut acc, mut n) = (0u32, 0);
    for &c in text {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => {
                match n {
                    0 => {}
                    2 => out.push((acc >> 4) as u8),
                    3 => out.extend_from_slice(&[(acc >> 10) as u8, (acc >> 2) as u8]),
                    _ => return Err("misplaced base64 padding".into()),
                }
                (acc, n) = (0, 0);
                continue;
            }
            c if is_ws(c) => continue,
            c => return Err(format!("invalid base64 character {:?}", c as char)),
        };
        acc = (acc << 6) | v as u32;
        n += 1;
        if n == 4 {
            out.extend_from_slice(&[(acc >> 16) as u8, (acc >> 8) as u8, acc as u8]);
            (acc, n) = (0, 0);
        }
    }
    match n {
        0 => {}
        2 => out.push((acc >> 4) as u8),
        3 => out.extend_from_slice(&[(acc >> 10) as u8, (acc >> 2) as u8]),
        _ => return Err("truncated base64 data".into()),
    }
    Ok(())
}

struct Ctx<'a> {
    b: &'a [u8],
    little: bool,
    header64: bool,
    zlib: bool,
    appended: Option<Appended>,
    /// Sorted offsets of all appended arrays (base64 arrays end where the next one starts).
    offsets: Vec<usize>,
}

/// What a data array is decoded into.
trait Value: Sized + Copy {
    const WHAT: &'static str;
    fn from_bytes(ty: Scalar, b: &[u8], little: bool) -> Option<Self>;
    fn from_text(s: &str) -> Option<Self>;
}

impl Value for f64 {
    const WHAT: &'static str = "number";
    fn from_bytes(ty: Scalar, b: &[u8], little: bool) -> Option<f64> {
        Some(ty.f64_at(b, little))
    }
    fn from_text(s: &str) -> Option<f64> {
        s.parse().ok()
    }
}

impl Value for i64 {
    const WHAT: &'static str = "integer";
    fn from_bytes(ty: Scalar, b: &[u8], little: bool) -> Option<i64> {
        ty.i64_at(b, little)
    }
    fn from_text(s: &str) -> Option<i64> {
        s.parse().ok()
    }
}

impl Ctx<'_> {
    fn header(&self, bytes: &[u8], i: usize) -> Option<usize> {
        let hs = if self.header64 { 8 } else { 4 };
        let h = bytes.get(i * hs..(i + 1) * hs)?;
        let ty = if self.header64 {
            Scalar::U64
        } else {
            Scalar::U32
        };
        usize::try_from(ty.i64_at(h, self.little)?).ok()
    }

    /// The array's bytes after its header, decompressed. `want` is the expected byte count.
    fn payload<'b>(
        &self,
        bytes: &'b [u8],
        want: Option<usize>,
        fail: &dyn Fn(String) -> ParseError,
    ) -> PResult<Cow<'b, [u8]>> {
        let hs: usize = if self.header64 { 8 } else { 4 };
        let short = || fail("binary data ends inside its header".into());
        if !self.zlib {
            let n = self.header(bytes, 0).ok_or_else(short)?;
            return bytes
                .get(hs..hs.saturating_add(n))
                .map(Cow::Borrowed)
                .ok_or_else(|| {
                    fail(format!(
                        "header declares {n} bytes but only {} follow",
                        bytes.len().saturating_sub(hs)
                    ))
                });
        }
        let nb = self.header(bytes, 0).ok_or_else(short)?;
        if nb > bytes.len() / hs {
            return Err(fail(format!("header declares {nb} compressed blocks")));
        }
        let nu = self.header(bytes, 1).ok_or_else(short)?;
        let np = self.header(bytes, 2).ok_or_else(short)?;
        let mut sizes = Vec::with_capacity(nb);
        for i in 0..nb {
            let nc = self.header(bytes, 3 + i).ok_or_else(short)?;
            let nu_i = if i + 1 == nb && np != 0 { np } else { nu };
            sizes.push((nc, nu_i));
        }
        let total: Option<usize> = sizes.iter().try_fold(0usize, |t, s| t.checked_add(s.1));
        if let (Some(w), Some(t)) = (want, total) {
            if w != t {
                return Err(fail(format!(
                    "compressed blocks hold {t} bytes, expected {w}"
                )));
            }
        }
        let mut at = hs * (3 + nb);
        let mut out = Vec::new();
        for (i, &(nc, nu_i)) in sizes.iter().enumerate() {
            let block = bytes
                .get(at..at.saturating_add(nc))
                .ok_or_else(|| fail(format!("compressed block {i} is truncated")))?;
            // zlib cannot expand more than ~1032:1; a larger claim is corrupt, not data.
            if nu_i > nc.saturating_mul(1100).saturating_add(1024) {
                return Err(fail(format!(
                    "compressed block {i} claims {nu_i} bytes from {nc}"
                )));
            }
            let before = out.len();
            flate2::read::ZlibDecoder::new(block)
                .take(nu_i as u64)
                .read_to_end(&mut out)
                .map_err(|e| fail(format!("zlib block {i} is corrupt: {e}")))?;
            if out.len() - before != nu_i {
                return Err(fail(format!(
                    "zlib block {i} inflates to {} bytes, the header says {nu_i}",
                    out.len() - before
                )));
            }
            at += nc;
        }
        Ok(Cow::Owned(out))
    }

    /// Decodes a `<DataArray>`; `expected` is the number of values (tuples × components).
    fn decode<T: Value>(&self, da: &Elem, expected: Option<usize>) -> PResult<Vec<T>> {
        let b = self.b;
        let name = da.attr("Name").unwrap_or("");
        let fail = |msg: String| err_at(b, da.pos, format!("DataArray '{name}': {msg}"));
        let tname = da.attr("type").unwrap_or("");
        let ty = Scalar::from_xml(tname)
            .ok_or_else(|| fail(format!("unsupported data type '{tname}'")))?;
        let check = |n: usize| match expected {
            Some(e) if e != n => Err(fail(format!("has {n} values, expected {e}"))),
            _ => Ok(()),
        };
        let format = da.attr("format").unwrap_or("ascii");
        if format == "ascii" {
            let text_len: usize = da.text.iter().map(|r| r.1 - r.0).sum();
            let mut out = Vec::with_capacity(expected.unwrap_or(0).min(text_len / 2 + 1));
            for &(s, e) in &da.text {
                for tok in b[s..e].split(|&c| is_ws(c)).filter(|t| !t.is_empty()) {
                    let v = std::str::from_utf8(tok)
                        .ok()
                        .and_then(T::from_text)
                        .ok_or_else(|| {
                            fail(format!(
                                "'{}' is not an {}",
                                String::from_utf8_lossy(&tok[..tok.len().min(40)]),
                                T::WHAT
                            ))
                        })?;
                    out.push(v);
                    if expected.is_some_and(|e| out.len() > e) {
                        return Err(fail(format!(
                            "has more than the expected {} values",
                            expected.unwrap_or(0)
                        )));
                    }
                }
            }
            check(out.len())?;
            return Ok(out);
        }
        let size = ty.size();
        let want = expected.and_then(|e| e.checked_mul(size));
        let mut decoded = Vec::new();
        let raw: &[u8] = match format {
            "binary" => {
                for &(s, e) in &da.text {
                    b64_decode(&b[s..e], &mut decoded).map_err(fail)?;
                }
                &decoded
            }
            "appended" => {
                let app = self.appended.ok_or_else(|| {
                    fail("format is appended but there is no AppendedData".into())
                })?;
                let off: usize = da
                    .attr("offset")
                    .and_then(|o| o.trim().parse().ok())
                    .ok_or_else(|| fail("appended data without a valid offset".into()))?;
                let start = app
                    .start
                    .checked_add(off)
                    .filter(|&s| s <= app.end)
                    .ok_or_else(|| fail(format!("offset {off} is past the appended data")))?;
                if app.base64 {
                    let next = self
                        .offsets
                        .iter()
                        .find(|&&o| o > off)
                        .map_or(app.end, |&o| app.start.saturating_add(o).min(app.end));
                    b64_decode(&b[start..next], &mut decoded).map_err(fail)?;
                    &decoded
                } else {
                    &b[start..app.end]
                }
            }
            other => return Err(fail(format!("unknown format '{other}'"))),
        };
        let data = self.payload(raw, want, &fail)?;
        if data.len() % size != 0 {
            return Err(fail(format!(
                "{} bytes are not a whole number of {tname} values",
                data.len()
            )));
        }
        check(data.len() / size)?;
        data.chunks_exact(size)
            .enumerate()
            .map(|(k, c)| {
                T::from_bytes(ty, c, self.little)
                    .ok_or_else(|| fail(format!("value {k} is not a 64-bit {}", T::WHAT)))
            })
            .collect()
    }

    fn components(&self, da: &Elem) -> PResult<usize> {
        match da.attr("NumberOfComponents") {
            None | Some("") => Ok(1),
            Some(s) => s
                .trim()
                .parse()
                .ok()
                .filter(|&c| c > 0)
                .ok_or_else(|| err_at(self.b, da.pos, format!("bad NumberOfComponents '{s}'"))),
        }
    }

    fn arrays(&self, parent: Option<&Elem>, count: usize) -> PResult<Vec<RawArray>> {
        let mut out = Vec::new();
        for da in parent
            .into_iter()
            .flat_map(|p| p.children_named("DataArray"))
        {
            let comps = self.components(da)?;
            let n = count
                .checked_mul(comps)
                .ok_or_else(|| err_at(self.b, da.pos, "array too large"))?;
            out.push(RawArray {
                name: da.attr("Name").unwrap_or("").to_owned(),
                comps,
                data: self.decode(da, Some(n))?,
            });
        }
        Ok(out)
    }
}

fn count_attr(b: &[u8], e: &Elem, key: &str) -> PResult<usize> {
    let v = e
        .attr(key)
        .ok_or_else(|| err_at(b, e.pos, format!("<{}> has no {key}", e.name)))?;
    v.trim()
        .parse()
        .map_err(|_| err_at(b, e.pos, format!("{key}=\"{v}\" is not a count")))
}

/// Appends a later piece's arrays to the first piece's, matching by name.
fn merge(b: &[u8], pos: usize, into: &mut [RawArray], new: Vec<RawArray>) -> PResult<()> {
    if new.len() != into.len() {
        return Err(err_at(b, pos, "pieces carry different data arrays"));
    }
    for a in new {
        let t = into
            .iter_mut()
            .find(|t| t.name == a.name && t.comps == a.comps)
            .ok_or_else(|| err_at(b, pos, format!("array '{}' is not in every piece", a.name)))?;
        t.data.extend(a.data);
    }
    Ok(())
}

pub(super) fn parse(b: &[u8]) -> PResult<RawGrid> {
    let (root, appended) = parse_dom(b)?;
    if root.name != "VTKFile" {
        return Err(err_at(
            b,
            root.pos,
            format!("the root element is <{}>, expected <VTKFile>", root.name),
        ));
    }
    let ty = root.attr("type").unwrap_or("");
    if ty != "UnstructuredGrid" {
        return Err(err_at(
            b,
            root.pos,
            format!("VTK XML type '{ty}' is not supported (overmend reads UnstructuredGrid)"),
        ));
    }
    let bad = |key: &str, v: &str| err_at(b, root.pos, format!("unsupported {key} '{v}'"));
    let little = match root.attr("byte_order") {
        None | Some("LittleEndian") => true,
        Some("BigEndian") => false,
        Some(v) => return Err(bad("byte_order", v)),
    };
    let header64 = match root.attr("header_type") {
        None | Some("UInt32") => false,
        Some("UInt64") => true,
        Some(v) => return Err(bad("header_type", v)),
    };
    let zlib = match root.attr("compressor") {
        None | Some("") => false,
        Some("vtkZLibDataCompressor") => true,
        Some(v) => {
            return Err(err_at(
                b,
                root.pos,
                format!("compressor '{v}' is not supported (only vtkZLibDataCompressor)"),
            ))
        }
    };
    let mut grids = root.children_named("UnstructuredGrid");
    let grid = grids
        .next()
        .ok_or_else(|| err_at(b, root.pos, "no <UnstructuredGrid>"))?;
    if let Some(g2) = grids.next() {
        return Err(err_at(b, g2.pos, "more than one <UnstructuredGrid>"));
    }
    let mut offsets = Vec::new();
    grid.walk(&mut |e| {
        if e.name == "DataArray" && e.attr("format") == Some("appended") {
            if let Some(o) = e
                .attr("offset")
                .and_then(|o| o.trim().parse::<usize>().ok())
            {
                offsets.push(o);
            }
        }
    });
    offsets.sort_unstable();
    let ctx = Ctx {
        b,
        little,
        header64,
        zlib,
        appended,
        offsets,
    };

    let mut g = RawGrid {
        offsets: vec![0],
        ..Default::default()
    };
    if let Some(fd) = grid.child("FieldData") {
        for da in fd.children_named("DataArray") {
            let comps = ctx.components(da)?;
            let n = match da.attr("NumberOfTuples") {
                Some(t) => Some(
                    t.trim()
                        .parse::<usize>()
                        .ok()
                        .and_then(|t| t.checked_mul(comps))
                        .ok_or_else(|| err_at(b, da.pos, format!("bad NumberOfTuples '{t}'")))?,
                ),
                None => None,
            };
            g.field_arrays.push(RawArray {
                name: da.attr("Name").unwrap_or("").to_owned(),
                comps,
                data: ctx.decode(da, n)?,
            });
        }
    }
    let pieces: Vec<&Elem> = grid.children_named("Piece").collect();
    if pieces.is_empty() {
        return Err(err_at(b, grid.pos, "no <Piece> in <UnstructuredGrid>"));
    }
    for (k, piece) in pieces.iter().enumerate() {
        let np = count_attr(b, piece, "NumberOfPoints")?;
        let nc = count_attr(b, piece, "NumberOfCells")?;
        let pts = piece
            .child("Points")
            .and_then(|p| p.child("DataArray"))
            .ok_or_else(|| err_at(b, piece.pos, "<Piece> has no <Points><DataArray>"))?;
        if ctx.components(pts)? != 3 {
            return Err(err_at(b, pts.pos, "points must have 3 components"));
        }
        let n3 = np
            .checked_mul(3)
            .ok_or_else(|| err_at(b, piece.pos, "too many points"))?;
        let xyz: Vec<f64> = ctx.decode(pts, Some(n3))?;
        let base = g.points.len() as i64;
        g.points
            .extend(xyz.chunks_exact(3).map(|p| DVec3::new(p[0], p[1], p[2])));

        let cells = piece.child("Cells");
        let named = |n: &str| {
            cells
                .and_then(|c| {
                    c.children_named("DataArray")
                        .find(|d| d.attr("Name") == Some(n))
                })
                .ok_or_else(|| {
                    err_at(
                        b,
                        piece.pos,
                        format!("<Cells> has no DataArray named '{n}'"),
                    )
                })
        };
        if nc > 0 || cells.is_some() {
            let offs: Vec<i64> = ctx.decode(named("offsets")?, Some(nc))?;
            let types: Vec<i64> = ctx.decode(named("types")?, Some(nc))?;
            let conn: Vec<i64> = ctx.decode(named("connectivity")?, None)?;
            let mut prev = 0i64;
            for (i, &o) in offs.iter().enumerate() {
                if o < prev || o as u64 > conn.len() as u64 {
                    return Err(err_at(
                        b,
                        named("offsets")?.pos,
                        format!(
                            "offset {o} of cell {i} is out of order or past the {} connectivity entries",
                            conn.len()
                        ),
                    ));
                }
                prev = o;
            }
            if prev as usize != conn.len() {
                return Err(err_at(
                    b,
                    named("offsets")?.pos,
                    format!(
                        "the last offset is {prev}, but there are {} connectivity entries",
                        conn.len()
                    ),
                ));
            }
            if types.contains(&VTK_POLYHEDRON) {
                let faces_da = named("faces")?;
                let fo_da = named("faceoffsets")?;
                let stream: Vec<i64> = ctx.decode(faces_da, None)?;
                let fo: Vec<i64> = ctx.decode(fo_da, Some(nc))?;
                let cell0 = g.types.len();
                let mut at = 0usize;
                for (i, &t) in types.iter().enumerate() {
                    if t != VTK_POLYHEDRON {
                        continue;
                    }
                    let bad = |msg: String| {
                        err_at(b, faces_da.pos, format!("polyhedron cell {i}: {msg}"))
                    };
                    // faceoffsets gives the end of each cell's stream (VTK); a start is
                    // accepted too (older writers).
                    let start = at;
                    let next = |at: &mut usize| -> PResult<i64> {
                        let v = *stream
                            .get(*at)
                            .ok_or_else(|| bad(format!("the faces stream ends at {}", *at)))?;
                        *at += 1;
                        Ok(v)
                    };
                    let nf = next(&mut at)?;
                    if !(4..=1 << 20).contains(&nf) {
                        return Err(bad(format!("{nf} faces")));
                    }
                    let mut loops = Vec::with_capacity(nf as usize);
                    for _ in 0..nf {
                        let k = next(&mut at)?;
                        if !(3..=1 << 20).contains(&k) {
                            return Err(bad(format!("a face with {k} vertices")));
                        }
                        let mut l = Vec::with_capacity(k as usize);
                        for _ in 0..k {
                            let v = next(&mut at)?;
                            l.push(if v < 0 { v } else { v.saturating_add(base) });
                        }
                        loops.push(l);
                    }
                    if fo[i] != at as i64 && fo[i] != start as i64 {
                        return Err(bad(format!(
                            "its face stream ends at {at}, but faceoffsets says {}",
                            fo[i]
                        )));
                    }
                    g.polyhedra.push((cell0 + i, loops));
                }
            }
            let cbase = g.conn.len();
            g.conn.extend(
                conn.iter()
                    .map(|&v| if v < 0 { v } else { v.saturating_add(base) }),
            );
            g.offsets.extend(offs.iter().map(|&o| cbase + o as usize));
            g.types.extend(types);
        }
        let pd = ctx.arrays(piece.child("PointData"), np)?;
        let cd = ctx.arrays(piece.child("CellData"), nc)?;
        if k == 0 {
            g.point_arrays = pd;
            g.cell_arrays = cd;
        } else {
            merge(b, piece.pos, &mut g.point_arrays, pd)?;
            merge(b, piece.pos, &mut g.cell_arrays, cd)?;
        }
    }
    Ok(g)
}

/// Streams base64 to `w`.
struct B64<'w> {
    w: &'w mut dyn Write,
    carry: [u8; 3],
    n: usize,
    out: Vec<u8>,
}

const B64_CHARS: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

impl<'w> B64<'w> {
    fn new(w: &'w mut dyn Write) -> Self {
        B64 {
            w,
            carry: [0; 3],
            n: 0,
            out: Vec::with_capacity(1 << 16),
        }
    }

    fn emit(&mut self, k: usize) {
        let [a, b, c] = self.carry;
        let v = ((a as u32) << 16) | ((b as u32) << 8) | c as u32;
        for i in 0..4 {
            if i <= k {
                self.out
                    .push(B64_CHARS[((v >> (18 - 6 * i)) & 63) as usize]);
            } else {
                self.out.push(b'=');
            }
        }
    }

    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        for &x in bytes {
            self.carry[self.n] = x;
            self.n += 1;
            if self.n == 3 {
                self.emit(3);
                self.n = 0;
                if self.out.len() >= 1 << 16 {
                    self.w.write_all(&self.out)?;
                    self.out.clear();
                }
            }
        }
        Ok(())
    }

    fn finish(mut self) -> io::Result<()> {
        if self.n > 0 {
            self.carry[self.n..].fill(0);
            self.emit(self.n);
        }
        self.w.write_all(&self.out)
    }
}

/// XML attribute escaping, with whitespace kept through character references.
fn escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 => o.push_str(&format!("&#{};", c as u32)),
            c => o.push(c),
        }
    }
    o
}

/// Writes one binary `<DataArray>` whose `count` values of `size` bytes come from `fill`.
fn data_array(
    w: &mut dyn Write,
    ty: &str,
    name: &str,
    comps: usize,
    count: usize,
    size: usize,
    fill: impl FnOnce(&mut B64) -> io::Result<()>,
) -> io::Result<()> {
    write!(
        w,
        "        <DataArray type=\"{ty}\" Name=\"{}\" NumberOfComponents=\"{comps}\" \
         format=\"binary\">\n          ",
        escape(name)
    )?;
    let mut enc = B64::new(w);
    enc.put(&((count * size) as u64).to_le_bytes())?;
    fill(&mut enc)?;
    enc.finish()?;
    writeln!(w, "\n        </DataArray>")
}

fn f64s(enc: &mut B64, data: &[f64]) -> io::Result<()> {
    for v in data {
        enc.put(&v.to_le_bytes())?;
    }
    Ok(())
}

pub(super) fn write(p: &Prepared, w: &mut dyn Write) -> io::Result<()> {
    let mesh = p.mesh;
    let ne = p.num_elements();
    let np = mesh.points.len();
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(
        w,
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" \
         header_type=\"UInt64\">"
    )?;
    writeln!(w, "  <UnstructuredGrid>")?;
    if !p.names.is_empty() {
        writeln!(w, "    <FieldData>")?;
        for (name, tag, dim) in &p.names {
            writeln!(
                w,
                "      <DataArray type=\"Int32\" Name=\"{}\" NumberOfTuples=\"2\" \
                 format=\"ascii\">{tag} {dim}</DataArray>",
                escape(name)
            )?;
        }
        writeln!(w, "    </FieldData>")?;
    }
    writeln!(
        w,
        "    <Piece NumberOfPoints=\"{np}\" NumberOfCells=\"{ne}\">"
    )?;
    if !mesh.point_fields.is_empty() {
        writeln!(w, "      <PointData>")?;
        for f in &mesh.point_fields {
            data_array(w, "Float64", &f.name, f.components, f.data.len(), 8, |e| {
                f64s(e, &f.data)
            })?;
        }
        writeln!(w, "      </PointData>")?;
    }
    writeln!(w, "      <CellData>")?;
    data_array(w, "Int32", super::MARKER_ARRAY, 1, ne, 4, |e| {
        p.tags.iter().try_for_each(|t| e.put(&t.to_le_bytes()))
    })?;
    for (name, comps, data) in &p.cell_fields {
        data_array(w, "Float64", name, *comps, data.len(), 8, |e| f64s(e, data))?;
    }
    writeln!(w, "      </CellData>")?;
    writeln!(w, "      <Points>")?;
    data_array(w, "Float64", "Points", 3, 3 * np, 8, |e| {
        mesh.points
            .iter()
            .try_for_each(|q| f64s(e, &[q.x, q.y, q.z]))
    })?;
    writeln!(w, "      </Points>")?;
    writeln!(w, "      <Cells>")?;
    data_array(w, "Int64", "connectivity", 1, p.conn.len(), 8, |e| {
        p.conn
            .iter()
            .try_for_each(|&n| e.put(&(n as i64).to_le_bytes()))
    })?;
    data_array(w, "Int64", "offsets", 1, ne, 8, |e| {
        p.ends
            .iter()
            .try_for_each(|&o| e.put(&(o as i64).to_le_bytes()))
    })?;
    data_array(w, "UInt8", "types", 1, ne, 1, |e| e.put(&p.types))?;
    writeln!(w, "      </Cells>")?;
    writeln!(w, "    </Piece>")?;
    writeln!(w, "  </UnstructuredGrid>")?;
    writeln!(w, "</VTKFile>")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trip_and_split_streams() {
        let data: Vec<u8> = (0u8..=255).chain(0..7).collect();
        for len in [0, 1, 2, 3, 4, 5, 100, data.len()] {
            let mut s = Vec::new();
            let mut e = B64::new(&mut s);
            e.put(&data[..len]).unwrap();
            e.finish().unwrap();
            let mut back = Vec::new();
            b64_decode(&s, &mut back).unwrap();
            assert_eq!(back, &data[..len]);
        }
        // Two separately padded strings end to end decode to the concatenation.
        let (mut s1, mut s2) = (Vec::new(), Vec::new());
        let mut e = B64::new(&mut s1);
        e.put(&[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        e.finish().unwrap();
        let mut e = B64::new(&mut s2);
        e.put(b"abcd").unwrap();
        e.finish().unwrap();
        s1.extend_from_slice(b"\n  ");
        s1.extend(s2);
        let mut back = Vec::new();
        b64_decode(&s1, &mut back).unwrap();
        assert_eq!(back, b"\x01\x02\x03\x04\x05\x06\x07\x08abcd");
        assert!(b64_decode(b"AB*D", &mut back).is_err());
        assert!(b64_decode(b"A", &mut back).is_err());
    }

    #[test]
    fn entities_are_decoded() {
        let s = decode_entities(b"", 0, b"a&amp;b&lt;&gt;&quot;&apos;&#65;&#x42;&bogus;").unwrap();
        assert_eq!(s, "a&b<>\"'AB&bogus;");
        assert_eq!(
            decode_entities(b"", 0, escape("x\"&<\t>'y").as_bytes()).unwrap(),
            "x\"&<\t>'y"
        );
    }
}

//! The FoamFile syntax of `constant/polyMesh` files: the `FoamFile { ... }` header, C and C++
//! comments, ASCII lists (`N ( ... )`, `N{value}`), binary lists (`N (` raw bytes `)`, the
//! byte sizes from the header's `arch`), and the dictionary entries of `boundary`.
//!
//! Every failure is a [`Error::Parse`] naming the file, the 1-based line where the lexer
//! stood, and what was expected.

use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::error::{Error, Result};

/// Largest uniform list `N{value}` accepted.
const MAX_UNIFORM: usize = 1 << 24;

/// Header entries that decide how the body is read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// `format binary;` (otherwise ASCII).
    pub binary: bool,
    /// `class`: `vectorField`, `faceList`, `faceCompactList`, `labelList`, `polyBoundaryMesh`.
    pub class: String,
    /// Bytes of a label in binary lists (`arch "...;label=32;..."`; 4 when absent).
    pub label_bytes: usize,
    /// Bytes of a scalar in binary lists (`scalar=64` → 8, the default).
    pub scalar_bytes: usize,
    /// Little-endian binary data (`LSB`, the default) or big-endian (`MSB`).
    pub little_endian: bool,
}

/// A lexer over one file's bytes, keeping the line number for errors.
#[derive(Debug)]
pub struct Lexer<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
    file: PathBuf,
}

/// A token of the ASCII syntax: a word or number (as text), a quoted string, or punctuation.
#[derive(Debug, Clone, PartialEq)]
pub enum Token {
    Word(String),
    Str(String),
    Punct(u8),
}

impl<'a> Lexer<'a> {
    pub fn new(bytes: &'a [u8], file: &Path) -> Self {
        Lexer {
            bytes,
            pos: 0,
            line: 1,
            file: file.to_path_buf(),
        }
    }

    /// An error at the current line.
    pub fn error(&self, msg: impl Into<String>) -> Error {
        Error::parse(&self.file, Some(self.line), msg)
    }

    /// Skips white space and comments.
    fn skip(&mut self) -> Result<()> {
        loop {
            match self.bytes.get(self.pos) {
                Some(b'\n') => {
                    self.line += 1;
                    self.pos += 1;
                }
                Some(c) if c.is_ascii_whitespace() => self.pos += 1,
                Some(b'/') if self.bytes.get(self.pos + 1) == Some(&b'/') => {
                    while let Some(&c) = self.bytes.get(self.pos) {
                        if c == b'\n' {
                            break;
                        }
                        self.pos += 1;
                    }
                }
                Some(b'/') if self.bytes.get(self.pos + 1) == Some(&b'*') => {
                    let start = self.line;
                    self.pos += 2;
                    loop {
                        match self.bytes.get(self.pos) {
                            None => {
                                return Err(Error::parse(
                                    &self.file,
                                    Some(start),
                                    "comment opened here is never closed",
                                ))
                            }
                            Some(b'*') if self.bytes.get(self.pos + 1) == Some(&b'/') => {
                                self.pos += 2;
                                break;
                            }
                            Some(b'\n') => {
                                self.line += 1;
                                self.pos += 1;
                            }
                            Some(_) => self.pos += 1,
                        }
                    }
                }
                _ => return Ok(()),
            }
        }
    }

    /// The next token, `None` at the end of the file.
    pub fn token(&mut self) -> Result<Option<Token>> {
        self.skip()?;
        let Some(&c) = self.bytes.get(self.pos) else {
            return Ok(None);
        };
        if matches!(c, b'(' | b')' | b'{' | b'}' | b';' | b'[' | b']') {
            self.pos += 1;
            return Ok(Some(Token::Punct(c)));
        }
        if c == b'"' {
            self.pos += 1;
            let start = self.pos;
            while let Some(&d) = self.bytes.get(self.pos) {
                if d == b'"' {
                    let s = String::from_utf8_lossy(&self.bytes[start..self.pos]).into_owned();
                    self.pos += 1;
                    return Ok(Some(Token::Str(s)));
                }
                if d == b'\n' {
                    self.line += 1;
                }
                self.pos += 1;
            }
            return Err(self.error("string is never closed"));
        }
        let start = self.pos;
        while let Some(&d) = self.bytes.get(self.pos) {
            if d.is_ascii_whitespace() || matches!(d, b'(' | b')' | b'{' | b'}' | b';' | b'"') {
                break;
            }
            if d == b'/' && matches!(self.bytes.get(self.pos + 1), Some(b'/' | b'*')) {
                break;
            }
            self.pos += 1;
        }
        Ok(Some(Token::Word(
            String::from_utf8_lossy(&self.bytes[start..self.pos]).into_owned(),
        )))
    }

    /// The next token, an error naming `what` at the end of the file.
    fn need(&mut self, what: &str) -> Result<Token> {
        self.need_with(|| what.to_string())
    }

    /// [`Lexer::need`] with the name made only on error (the hot loops read millions of
    /// tokens).
    fn need_with(&mut self, what: impl FnOnce() -> String) -> Result<Token> {
        match self.token()? {
            Some(t) => Ok(t),
            None => Err(self.error(format!("file ends where {} was expected", what()))),
        }
    }

    /// Consumes the punctuation `c`.
    pub fn expect(&mut self, c: u8) -> Result<()> {
        match self.need_with(|| format!("'{}'", c as char))? {
            Token::Punct(d) if d == c => Ok(()),
            t => Err(self.error(format!("expected '{}', found {}", c as char, describe(&t)))),
        }
    }

    /// A non-negative integer (a list size or a label).
    pub fn label(&mut self, what: &str) -> Result<usize> {
        self.label_with(|| what.to_string())
    }

    /// [`Lexer::label`] with the name made only on error.
    pub fn label_with(&mut self, what: impl Fn() -> String) -> Result<usize> {
        // Fast path: a run of digits that ends the word (what the token path would return
        // as a word and parse), read without making the word.
        self.skip()?;
        let (start, mut p, mut v) = (self.pos, self.pos, 0usize);
        while let Some(&d) = self.bytes.get(p) {
            if !d.is_ascii_digit() {
                break;
            }
            match v
                .checked_mul(10)
                .and_then(|x| x.checked_add(usize::from(d - b'0')))
            {
                Some(x) => v = x,
                None => {
                    p = start;
                    break;
                }
            }
            p += 1;
        }
        let ends = self.bytes.get(p).map_or(true, |&d| {
            d.is_ascii_whitespace() || matches!(d, b'(' | b')' | b'{' | b'}' | b';' | b'"')
        });
        if p > start && ends {
            self.pos = p;
            return Ok(v);
        }
        match self.need_with(&what)? {
            Token::Word(w) => w
                .parse::<usize>()
                .map_err(|_| self.error(format!("expected {}, found '{w}'", what()))),
            t => Err(self.error(format!("expected {}, found {}", what(), describe(&t)))),
        }
    }

    fn scalar(&mut self) -> Result<f64> {
        match self.need("a number")? {
            Token::Word(w) => match w.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                _ => Err(self.error(format!("expected a finite number, found '{w}'"))),
            },
            t => Err(self.error(format!("expected a number, found {}", describe(&t)))),
        }
    }

    /// The `FoamFile { ... }` header (after the banner comment).
    pub fn header(&mut self) -> Result<Header> {
        match self.token()? {
            Some(Token::Word(w)) if w == "FoamFile" => {}
            Some(t) => {
                return Err(self.error(format!(
                    "expected the FoamFile header, found {}",
                    describe(&t)
                )))
            }
            None => return Err(self.error("empty file: no FoamFile header")),
        }
        self.expect(b'{')?;
        let mut h = Header {
            binary: false,
            class: String::new(),
            label_bytes: 4,
            scalar_bytes: 8,
            little_endian: true,
        };
        loop {
            let key = match self.need("a header entry or '}'")? {
                Token::Punct(b'}') => break,
                Token::Word(w) => w,
                t => {
                    return Err(
                        self.error(format!("expected a header entry, found {}", describe(&t)))
                    )
                }
            };
            let value = self.entry_value()?;
            let text = value
                .iter()
                .map(|t| match t {
                    Token::Word(w) | Token::Str(w) => w.clone(),
                    Token::Punct(c) => (*c as char).to_string(),
                })
                .collect::<Vec<_>>()
                .join(" ");
            match key.as_str() {
                "format" => match text.as_str() {
                    "ascii" => h.binary = false,
                    "binary" => h.binary = true,
                    other => return Err(self.error(format!("unknown format '{other}'"))),
                },
                "class" => h.class = text,
                "arch" => {
                    for part in text.split(';') {
                        let part = part.trim();
                        match part {
                            "LSB" => h.little_endian = true,
                            "MSB" => h.little_endian = false,
                            _ => {
                                if let Some(b) = part.strip_prefix("label=") {
                                    h.label_bytes = bits_to_bytes(b, &[32, 64])
                                        .ok_or_else(|| self.error(format!("arch: {part}")))?;
                                } else if let Some(b) = part.strip_prefix("scalar=") {
                                    h.scalar_bytes = bits_to_bytes(b, &[32, 64])
                                        .ok_or_else(|| self.error(format!("arch: {part}")))?;
                                }
                            }
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(h)
    }

    /// Tokens up to the `;` closing a dictionary entry (nested brackets kept whole). A
    /// sub-dictionary `{ ... }` value is returned with its braces and needs no `;`.
    pub fn entry_value(&mut self) -> Result<Vec<Token>> {
        let mut out = Vec::new();
        let mut depth = 0usize;
        loop {
            let t = self.need("';'")?;
            match t {
                Token::Punct(b';') if depth == 0 => return Ok(out),
                Token::Punct(b'(' | b'{' | b'[') => depth += 1,
                Token::Punct(b')' | b'}' | b']') => {
                    if depth == 0 {
                        return Err(self.error(format!("unbalanced {}", describe(&t))));
                    }
                    depth -= 1;
                    if depth == 0
                        && t == Token::Punct(b'}')
                        && out.first() == Some(&Token::Punct(b'{'))
                    {
                        out.push(t);
                        return Ok(out);
                    }
                }
                _ => {}
            }
            out.push(t);
        }
    }

    /// Skips white space before binary data, and checks that `n` bytes follow.
    fn raw(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(self.error(format!(
                "binary {what}: {n} bytes announced, {} left in the file",
                self.bytes.len() - self.pos
            )));
        };
        let s = &self.bytes[self.pos..end];
        self.line += s.iter().filter(|&&c| c == b'\n').count();
        self.pos = end;
        Ok(s)
    }

    /// The size and opening of a list: `N (` (returns `Some(N)`), or `N{` for a uniform
    /// list (returns `None` after the brace; the caller reads the one value and the `}`).
    fn list_open(&mut self, what: &str) -> Result<(usize, bool)> {
        let n = self.label(&format!("the size of the {what} list"))?;
        match self.need("'(' or '{'")? {
            Token::Punct(b'(') => Ok((n, false)),
            // OpenFOAM writes `N{v}` when all entries are equal (the owners of a one-cell
            // mesh); a size no mesh has is refused before anything is allocated.
            Token::Punct(b'{') if n > MAX_UNIFORM => Err(self.error(format!(
                "uniform {what} list of {n} entries (more than {MAX_UNIFORM})"
            ))),
            Token::Punct(b'{') => Ok((n, true)),
            t => Err(self.error(format!(
                "expected '(' after the {what} list size {n}, found {}",
                describe(&t)
            ))),
        }
    }

    /// A list of labels (`owner`, `neighbour`, the two lists of a `faceCompactList`).
    pub fn label_list(&mut self, h: &Header, what: &str) -> Result<Vec<usize>> {
        let (n, uniform) = self.list_open(what)?;
        if uniform {
            let v = self.label(what)?;
            self.expect(b'}')?;
            return Ok(vec![v; n]);
        }
        let mut out = Vec::with_capacity(n.min(self.bytes.len()));
        if h.binary && n > 0 {
            let lb = h.label_bytes;
            let size = n
                .checked_mul(lb)
                .ok_or_else(|| self.error("list too long"))?;
            let s = self.raw(size, what)?;
            for c in s.chunks_exact(lb) {
                let v: i64 = match (lb, h.little_endian) {
                    (4, true) => i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as i64,
                    (4, false) => i32::from_be_bytes([c[0], c[1], c[2], c[3]]) as i64,
                    (_, le) => {
                        let mut a = [0u8; 8];
                        a.copy_from_slice(c);
                        if le {
                            i64::from_le_bytes(a)
                        } else {
                            i64::from_be_bytes(a)
                        }
                    }
                };
                let v = usize::try_from(v)
                    .map_err(|_| self.error(format!("negative label {v} in the {what} list")))?;
                out.push(v);
            }
        } else {
            for _ in 0..n {
                out.push(self.label(what)?);
            }
        }
        self.expect(b')')
            .map_err(|e| self.error(format!("{what}: list of {n} does not end there ({e})")))?;
        Ok(out)
    }

    /// A list of points `(x y z)` (`points`).
    pub fn vector_list(&mut self, h: &Header) -> Result<Vec<DVec3>> {
        let (n, uniform) = self.list_open("points")?;
        if uniform {
            let p = self.vector()?;
            self.expect(b'}')?;
            return Ok(vec![p; n]);
        }
        let mut out = Vec::with_capacity(n.min(self.bytes.len()));
        if h.binary && n > 0 {
            let sb = h.scalar_bytes;
            let size = n
                .checked_mul(3 * sb)
                .ok_or_else(|| self.error("list too long"))?;
            let s = self.raw(size, "points")?;
            let mut xs = s.chunks_exact(sb).map(|c| match (sb, h.little_endian) {
                (4, true) => f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64,
                (4, false) => f32::from_be_bytes([c[0], c[1], c[2], c[3]]) as f64,
                (_, le) => {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(c);
                    if le {
                        f64::from_le_bytes(a)
                    } else {
                        f64::from_be_bytes(a)
                    }
                }
            });
            for i in 0..n {
                let (x, y, z) = (
                    xs.next().unwrap_or(0.0),
                    xs.next().unwrap_or(0.0),
                    xs.next().unwrap_or(0.0),
                );
                let p = DVec3::new(x, y, z);
                if !p.is_finite() {
                    return Err(self.error(format!("point {i} is not finite: {p}")));
                }
                out.push(p);
            }
        } else {
            for _ in 0..n {
                out.push(self.vector()?);
            }
        }
        self.expect(b')')
            .map_err(|e| self.error(format!("points: list of {n} does not end there ({e})")))?;
        Ok(out)
    }

    fn vector(&mut self) -> Result<DVec3> {
        self.expect(b'(')?;
        let p = DVec3::new(self.scalar()?, self.scalar()?, self.scalar()?);
        self.expect(b')')?;
        Ok(p)
    }

    /// An ASCII `faceList`: `N ( k(a b c ...) ... )`. Returns (offsets, vertices).
    pub fn face_list(&mut self) -> Result<(Vec<usize>, Vec<u32>)> {
        let (n, uniform) = self.list_open("faces")?;
        if uniform {
            return Err(self.error("a uniform faces list makes no mesh"));
        }
        let mut offsets = Vec::with_capacity(n.min(self.bytes.len()) + 1);
        offsets.push(0);
        let mut nodes = Vec::with_capacity(4 * n.min(self.bytes.len()));
        for i in 0..n {
            let k = self.label_with(|| format!("the vertex count of face {i}"))?;
            self.expect(b'(')?;
            for _ in 0..k {
                let v = self.label_with(|| format!("a vertex of face {i}"))?;
                nodes.push(u32::try_from(v).map_err(|_| self.error("vertex index too large"))?);
            }
            self.expect(b')')
                .map_err(|e| self.error(format!("face {i} has more than {k} vertices ({e})")))?;
            offsets.push(nodes.len());
        }
        self.expect(b')')
            .map_err(|e| self.error(format!("faces: list of {n} does not end there ({e})")))?;
        Ok((offsets, nodes))
    }

    /// A `faceCompactList` (what OpenFOAM writes in binary, and may in ASCII): the offsets
    /// list (faces + 1 entries), then the flat vertex list.
    pub fn face_compact_list(&mut self, h: &Header) -> Result<(Vec<usize>, Vec<u32>)> {
        let offsets = self.label_list(h, "face offsets")?;
        let flat = self.label_list(h, "face vertices")?;
        if offsets.first().is_some_and(|&o| o != 0) {
            return Err(self.error("face offsets do not start at 0"));
        }
        if let Some(w) = offsets.windows(2).position(|w| w[1] < w[0]) {
            return Err(self.error(format!("face offsets decrease at face {w}")));
        }
        let last = offsets.last().copied().unwrap_or(0);
        if last != flat.len() {
            return Err(self.error(format!(
                "face offsets end at {last}, but there are {} face vertices",
                flat.len()
            )));
        }
        let nodes = flat
            .into_iter()
            .map(|v| u32::try_from(v).map_err(|_| self.error("vertex index too large")))
            .collect::<Result<Vec<u32>>>()?;
        let offsets = if offsets.is_empty() { vec![0] } else { offsets };
        Ok((offsets, nodes))
    }

    /// Checks that nothing but comments follows the data.
    pub fn end(&mut self) -> Result<()> {
        match self.token()? {
            None => Ok(()),
            Some(t) => Err(self.error(format!("unexpected {} after the data", describe(&t)))),
        }
    }
}

fn bits_to_bytes(bits: &str, allowed: &[usize]) -> Option<usize> {
    let b: usize = bits.trim().parse().ok()?;
    allowed.contains(&b).then_some(b / 8)
}

/// A token for messages.
pub fn describe(t: &Token) -> String {
    match t {
        Token::Word(w) => format!("'{w}'"),
        Token::Str(s) => format!("\"{s}\""),
        Token::Punct(c) => format!("'{}'", *c as char),
    }
}

/// One patch of a `boundary` file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Patch {
    pub name: String,
    /// `type`: `wall`, `patch`, `empty`, `overset`, `symmetryPlane`, ...
    pub kind: String,
    pub n_faces: usize,
    pub start_face: usize,
}

/// The patches of a `boundary` file (after its header).
pub fn patches(lex: &mut Lexer) -> Result<Vec<Patch>> {
    let n = lex.label("the number of patches")?;
    lex.expect(b'(')?;
    let mut out = Vec::with_capacity(n.min(1024));
    for _ in 0..n {
        let name = match lex.need("a patch name")? {
            Token::Word(w) | Token::Str(w) => w,
            t => return Err(lex.error(format!("expected a patch name, found {}", describe(&t)))),
        };
        lex.expect(b'{')?;
        let (mut kind, mut n_faces, mut start_face) = (None, None, None);
        loop {
            let key = match lex.need("a patch entry or '}'")? {
                Token::Punct(b'}') => break,
                Token::Word(w) => w,
                t => {
                    return Err(lex.error(format!(
                        "patch {name}: expected an entry, found {}",
                        describe(&t)
                    )))
                }
            };
            let value = lex.entry_value()?;
            let single = match value.as_slice() {
                [Token::Word(w)] | [Token::Str(w)] => Some(w.clone()),
                _ => None,
            };
            let num = |what: &str| -> Result<usize> {
                single
                    .as_deref()
                    .and_then(|w| w.parse::<usize>().ok())
                    .ok_or_else(|| lex.error(format!("patch {name}: {what} is not a count")))
            };
            match key.as_str() {
                "type" => kind = single.clone(),
                "nFaces" => n_faces = Some(num("nFaces")?),
                "startFace" => start_face = Some(num("startFace")?),
                _ => {}
            }
        }
        let missing = |what: &str| lex.error(format!("patch {name} has no {what}"));
        out.push(Patch {
            kind: kind.ok_or_else(|| missing("type"))?,
            n_faces: n_faces.ok_or_else(|| missing("nFaces"))?,
            start_face: start_face.ok_or_else(|| missing("startFace"))?,
            name,
        });
    }
    lex.expect(b')')?;
    Ok(out)
}

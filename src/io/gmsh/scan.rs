//! A byte scanner over a buffered reader that serves both the ASCII tokens and the binary
//! payloads of a `.msh` file, and knows where it is (line, byte offset) for error messages.

use std::io::BufRead;
use std::path::Path;

use crate::error::Error;

/// Longer tokens than this are garbage (binary data read as ASCII); refusing them bounds
/// the scratch buffer.
const MAX_TOKEN: usize = 1024;
/// Longest line kept for `$PhysicalNames` and string tags.
const MAX_LINE: usize = 64 * 1024;

pub(super) struct Scanner<'p, R> {
    r: R,
    path: &'p Path,
    /// File size, to check counts claimed in headers before allocating.
    len: u64,
    /// Bytes consumed so far.
    pos: u64,
    /// 1-based line of `pos`.
    line: usize,
    tok: Vec<u8>,
    tok_line: usize,
    tok_pos: u64,
    /// Once binary payloads appear, line numbers mean nothing: errors give byte offsets.
    pub binary: bool,
    pub big_endian: bool,
}

fn fill<'a, R: BufRead>(r: &'a mut R, path: &Path) -> Result<&'a [u8], Error> {
    r.fill_buf().map_err(|e| Error::io(path, e))
}

fn is_ws(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\r' | b'\x0b' | b'\x0c')
}

/// A short printable excerpt of raw bytes for error messages.
pub(super) fn show(bytes: &[u8]) -> String {
    let cut = &bytes[..bytes.len().min(40)];
    let mut s = cut.escape_ascii().to_string();
    if bytes.len() > cut.len() {
        s.push('…');
    }
    s
}

impl<'p, R: BufRead> Scanner<'p, R> {
    pub fn new(r: R, path: &'p Path, len: u64) -> Self {
        Scanner {
            r,
            path,
            len,
            pos: 0,
            line: 1,
            tok: Vec::with_capacity(64),
            tok_line: 1,
            tok_pos: 0,
            binary: false,
            big_endian: false,
        }
    }

    pub fn path(&self) -> &'p Path {
        self.path
    }

    pub fn pos(&self) -> u64 {
        self.pos
    }

    pub fn line(&self) -> usize {
        self.line
    }

    /// Line of the last token read.
    pub fn tok_line(&self) -> usize {
        self.tok_line
    }

    pub fn file_len(&self) -> u64 {
        self.len
    }

    pub fn remaining(&self) -> u64 {
        self.len.saturating_sub(self.pos)
    }

    /// A parse error located at the last token (ASCII) or at byte `at` (binary).
    pub fn err_at(&self, line: usize, at: u64, msg: impl std::fmt::Display) -> Error {
        if self.binary {
            Error::parse(self.path, None, format!("at byte {at}: {msg}"))
        } else {
            Error::parse(self.path, Some(line), msg.to_string())
        }
    }

    /// A parse error located at the last token read.
    pub fn err(&self, msg: impl std::fmt::Display) -> Error {
        self.err_at(self.tok_line, self.tok_pos, msg)
    }

    /// A parse error located at the current position.
    pub fn err_here(&self, msg: impl std::fmt::Display) -> Error {
        self.err_at(self.line, self.pos, msg)
    }

    fn consume(&mut self, n: usize) {
        self.r.consume(n);
        self.pos += n as u64;
    }

    /// Skips whitespace, line breaks included.
    pub fn skip_ws(&mut self) -> Result<(), Error> {
        loop {
            let buf = fill(&mut self.r, self.path)?;
            if buf.is_empty() {
                return Ok(());
            }
            let mut i = 0;
            let mut nl = 0;
            while i < buf.len() && is_ws(buf[i]) {
                nl += (buf[i] == b'\n') as usize;
                i += 1;
            }
            let done = i < buf.len();
            self.line += nl;
            self.consume(i);
            if done {
                return Ok(());
            }
        }
    }

    /// Next whitespace-separated token, or `None` at end of file.
    pub fn try_token(&mut self) -> Result<Option<&[u8]>, Error> {
        self.tok.clear();
        self.skip_ws()?;
        if fill(&mut self.r, self.path)?.is_empty() {
            return Ok(None);
        }
        self.tok_line = self.line;
        self.tok_pos = self.pos;
        loop {
            let buf = fill(&mut self.r, self.path)?;
            if buf.is_empty() {
                break;
            }
            let i = buf.iter().position(|&b| is_ws(b)).unwrap_or(buf.len());
            if self.tok.len() + i > MAX_TOKEN {
                return Err(self.err(format!(
                    "garbage: a token longer than {MAX_TOKEN} bytes (binary data in an ASCII file?)"
                )));
            }
            let ended = i < buf.len();
            self.tok.extend_from_slice(&buf[..i]);
            self.consume(i);
            if ended {
                break;
            }
        }
        Ok(Some(&self.tok))
    }

    /// Next token; `what` names the expected item for the end-of-file message.
    pub fn token(&mut self, what: &str) -> Result<&[u8], Error> {
        if self.try_token()?.is_none() {
            return Err(self.err_here(format!("truncated file: it ends where {what} was expected")));
        }
        Ok(&self.tok)
    }

    fn bad_token(&self, what: &str, kind: &str) -> Error {
        let t = show(&self.tok);
        if self.tok.starts_with(b"$") {
            self.err(format!(
                "wrong count or truncated section: found '{t}' where {what} was expected"
            ))
        } else {
            self.err(format!("garbage: expected {what} ({kind}), found '{t}'"))
        }
    }

    pub fn u64(&mut self, what: &str) -> Result<u64, Error> {
        let t = self.token(what)?;
        match parse_u64(t) {
            Some(v) => Ok(v),
            None => Err(self.bad_token(what, "a non-negative integer")),
        }
    }

    pub fn i64(&mut self, what: &str) -> Result<i64, Error> {
        let t = self.token(what)?;
        let v = match t.split_first() {
            Some((b'-', rest)) => parse_u64(rest).and_then(|v| 0i64.checked_sub_unsigned(v)),
            Some((b'+', rest)) => parse_u64(rest).and_then(|v| i64::try_from(v).ok()),
            _ => parse_u64(t).and_then(|v| i64::try_from(v).ok()),
        };
        match v {
            Some(v) => Ok(v),
            None => Err(self.bad_token(what, "an integer")),
        }
    }

    pub fn i32(&mut self, what: &str) -> Result<i32, Error> {
        let v = self.i64(what)?;
        i32::try_from(v).map_err(|_| self.err(format!("{what} {v} is out of range")))
    }

    pub fn usize(&mut self, what: &str) -> Result<usize, Error> {
        let v = self.u64(what)?;
        usize::try_from(v).map_err(|_| self.err(format!("{what} {v} is out of range")))
    }

    pub fn f64(&mut self, what: &str) -> Result<f64, Error> {
        let t = self.token(what)?;
        match std::str::from_utf8(t)
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
        {
            Some(v) => Ok(v),
            None => Err(self.bad_token(what, "a number")),
        }
    }

    /// Skips blanks up to the end of the line; anything else there means the record had
    /// more entries than its counts say.
    pub fn expect_eol(&mut self, what: &str) -> Result<(), Error> {
        loop {
            let buf = fill(&mut self.r, self.path)?;
            if buf.is_empty() {
                return Ok(());
            }
            let i = buf
                .iter()
                .position(|&b| !matches!(b, b' ' | b'\t' | b'\r'))
                .unwrap_or(buf.len());
            let next = buf.get(i).copied();
            self.consume(i);
            match next {
                None => continue,
                Some(b'\n') => return Ok(()),
                Some(_) => {
                    return Err(self.err_here(format!("too many entries on the line of {what}")))
                }
            }
        }
    }

    /// Consumes the rest of the current line (up to and including `\n`), returning it
    /// without the line break.
    pub fn rest_of_line(&mut self) -> Result<String, Error> {
        let mut out = Vec::new();
        loop {
            let buf = fill(&mut self.r, self.path)?;
            if buf.is_empty() {
                break;
            }
            let (i, nl) = match buf.iter().position(|&b| b == b'\n') {
                Some(i) => (i, true),
                None => (buf.len(), false),
            };
            if out.len() + i > MAX_LINE {
                return Err(self.err_here(format!("garbage: a line longer than {MAX_LINE} bytes")));
            }
            out.extend_from_slice(&buf[..i]);
            self.consume(i + nl as usize);
            if nl {
                self.line += 1;
                break;
            }
        }
        if out.last() == Some(&b'\r') {
            out.pop();
        }
        String::from_utf8(out).map_err(|_| self.err_here("garbage: text is not UTF-8"))
    }

    /// Consumes blanks and exactly one `\n`: binary payloads start right after it, and
    /// may begin with bytes that look like whitespace.
    pub fn end_header_line(&mut self) -> Result<(), Error> {
        loop {
            let buf = fill(&mut self.r, self.path)?;
            let Some(&b) = buf.first() else {
                return Err(self.err_here("truncated file: it ends before the binary data"));
            };
            match b {
                b' ' | b'\t' | b'\r' => self.consume(1),
                b'\n' => {
                    self.consume(1);
                    self.line += 1;
                    return Ok(());
                }
                _ => return Err(self.err_here("garbage after the header line of a binary block")),
            }
        }
    }

    /// Fails unless `count` records of at least `min_bytes` each fit in the rest of the file.
    pub fn check_room(&self, count: u64, min_bytes: u64, what: &str) -> Result<(), Error> {
        let need = count.checked_mul(min_bytes);
        if need.map_or(true, |n| n > self.remaining()) {
            return Err(self.err(format!(
                "wrong count or truncated file: {count} {what} claimed, but only {} bytes remain",
                self.remaining()
            )));
        }
        Ok(())
    }

    /// Reads exactly `n` bytes into `out` (replacing its content).
    pub fn bytes(&mut self, n: usize, out: &mut Vec<u8>, what: &str) -> Result<(), Error> {
        out.clear();
        if n as u64 > self.remaining() {
            return Err(self.err_here(format!(
                "truncated file: {what} needs {n} bytes, but only {} remain",
                self.remaining()
            )));
        }
        out.reserve(n);
        while out.len() < n {
            let buf = fill(&mut self.r, self.path)?;
            if buf.is_empty() {
                return Err(self.err_here(format!("truncated file: it ends inside {what}")));
            }
            let k = buf.len().min(n - out.len());
            out.extend_from_slice(&buf[..k]);
            self.consume(k);
        }
        Ok(())
    }

    fn fixed<const N: usize>(&mut self, what: &str) -> Result<[u8; N], Error> {
        let mut a = [0u8; N];
        let mut k = 0;
        while k < N {
            let buf = fill(&mut self.r, self.path)?;
            if buf.is_empty() {
                return Err(self.err_here(format!("truncated file: it ends inside {what}")));
            }
            let m = buf.len().min(N - k);
            a[k..k + m].copy_from_slice(&buf[..m]);
            self.consume(m);
            k += m;
        }
        Ok(a)
    }

    pub fn bin_i32(&mut self, what: &str) -> Result<i32, Error> {
        let a = self.fixed::<4>(what)?;
        Ok(if self.big_endian {
            i32::from_be_bytes(a)
        } else {
            i32::from_le_bytes(a)
        })
    }

    /// An unsigned integer of `width` bytes (4 or 8: the file's `size_t`).
    pub fn bin_size(&mut self, width: usize, what: &str) -> Result<u64, Error> {
        if width == 4 {
            let a = self.fixed::<4>(what)?;
            Ok(if self.big_endian {
                u32::from_be_bytes(a)
            } else {
                u32::from_le_bytes(a)
            } as u64)
        } else {
            let a = self.fixed::<8>(what)?;
            Ok(if self.big_endian {
                u64::from_be_bytes(a)
            } else {
                u64::from_le_bytes(a)
            })
        }
    }

    pub fn bin_f64(&mut self, what: &str) -> Result<f64, Error> {
        let a = self.fixed::<8>(what)?;
        Ok(if self.big_endian {
            f64::from_be_bytes(a)
        } else {
            f64::from_le_bytes(a)
        })
    }

    /// Skips to just after the token `$End<name>` at the start of a line.
    pub fn skip_section(&mut self, name: &str) -> Result<(), Error> {
        let start_line = self.tok_line;
        let start_pos = self.tok_pos;
        let pat = format!("\n$End{name}").into_bytes();
        // `matched` bytes of `pat` are matched; we start just after the header token, so a
        // line break is still to come.
        let mut matched = 0usize;
        loop {
            let buf = fill(&mut self.r, self.path)?;
            if buf.is_empty() {
                return Err(self.err_at(
                    start_line,
                    start_pos,
                    format!("missing $End{name}: the ${name} section is not closed"),
                ));
            }
            let mut i = 0;
            let mut nl = 0;
            let mut found = false;
            while i < buf.len() {
                let b = buf[i];
                i += 1;
                nl += (b == b'\n') as usize;
                if b == pat[matched] {
                    matched += 1;
                    if matched == pat.len() {
                        found = true;
                        break;
                    }
                } else {
                    matched = (b == b'\n') as usize;
                }
            }
            self.line += nl;
            self.consume(i);
            if found {
                // The name must end there (`$EndNodeDataX` is not `$EndNodeData`).
                let next = fill(&mut self.r, self.path)?.first().copied();
                if next.map_or(true, is_ws) {
                    return Ok(());
                }
                matched = 0;
            }
        }
    }
}

/// Parses a plain decimal non-negative integer (optional leading `+`).
pub(super) fn parse_u64(t: &[u8]) -> Option<u64> {
    let t = t.strip_prefix(b"+").unwrap_or(t);
    if t.is_empty() {
        return None;
    }
    let mut v: u64 = 0;
    for &b in t {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            return None;
        }
        v = v.checked_mul(10)?.checked_add(d as u64)?;
    }
    Some(v)
}

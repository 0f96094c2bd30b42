//! STL surfaces, ASCII and binary, read as a triangle soup. STL is what CAD tools, gmsh
//! (`-format stl`) and ParaView export a sheet in, so overmend takes a 3D feature surface
//! (a shock or wake sheet, thesis §3.2) as an STL file. Not a mesh format: an STL file has
//! no cells and no markers, only triangles, and nothing reads it as a component.
//!
//! Binary STL is told from ASCII by its size (84 bytes + 50 per triangle, the count in the
//! header), not by a leading `solid`, which many binary writers put in their header too.

use std::path::Path;

use glam::DVec3;

use crate::error::{Error, Result};

/// Reads an STL file's triangles (vertex triples; facet normals are ignored, a sheet has no
/// side). Errors name the file and, in ASCII files, the line.
pub fn read_stl(path: &Path) -> Result<Vec<[DVec3; 3]>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_stl(path, &bytes)
}

/// [`read_stl`] on bytes already read; `path` only names the file in errors.
pub fn parse_stl(path: &Path, bytes: &[u8]) -> Result<Vec<[DVec3; 3]>> {
    let tris = if let Some(n) = binary_count(bytes) {
        parse_binary(path, bytes, n)?
    } else {
        let text = std::str::from_utf8(bytes).map_err(|e| {
            Error::parse(
                path,
                None,
                format!(
                    "neither binary STL (84 bytes + 50 per triangle: {} bytes do not match \
                     the header's count) nor ASCII text (invalid UTF-8 at byte {})",
                    bytes.len(),
                    e.valid_up_to()
                ),
            )
        })?;
        parse_ascii(path, text)?
    };
    if tris.is_empty() {
        return Err(Error::parse(path, None, "the STL file holds no triangle"));
    }
    Ok(tris)
}

/// The triangle count when the size is exactly a binary file's with that count.
fn binary_count(bytes: &[u8]) -> Option<usize> {
    let head: [u8; 4] = bytes.get(80..84)?.try_into().ok()?;
    let n = u32::from_le_bytes(head) as usize;
    (n.checked_mul(50)?.checked_add(84)? == bytes.len()).then_some(n)
}

fn parse_binary(path: &Path, bytes: &[u8], n: usize) -> Result<Vec<[DVec3; 3]>> {
    let f32_at = |o: usize| {
        let b: [u8; 4] = bytes[o..o + 4].try_into().expect("4 bytes");
        f64::from(f32::from_le_bytes(b))
    };
    (0..n)
        .map(|t| {
            // 12 bytes of normal, then three vertices of three f32, then 2 attribute bytes.
            let base = 84 + 50 * t + 12;
            let mut tri = [DVec3::ZERO; 3];
            for (k, v) in tri.iter_mut().enumerate() {
                let o = base + 12 * k;
                *v = DVec3::new(f32_at(o), f32_at(o + 4), f32_at(o + 8));
                if !v.is_finite() {
                    return Err(Error::parse(
                        path,
                        None,
                        format!("binary STL: triangle {t} has a non-finite vertex {v}"),
                    ));
                }
            }
            Ok(tri)
        })
        .collect()
}

fn parse_ascii(path: &Path, text: &str) -> Result<Vec<[DVec3; 3]>> {
    let mut tris = Vec::new();
    let mut verts: Vec<DVec3> = Vec::with_capacity(3);
    // Where the current facet started, to name it when it does not have three vertices.
    let mut facet_line = None;
    let mut solids = 0usize;
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let bad = |msg: String| Error::parse(path, Some(line_no), msg);
        let mut words = raw.split_whitespace();
        let Some(word) = words.next() else { continue };
        match word.to_ascii_lowercase().as_str() {
            "solid" => solids += 1,
            "endsolid" | "outer" | "endloop" => {}
            "facet" => {
                if facet_line.is_some() {
                    return Err(bad("'facet' inside a facet (missing 'endfacet')".into()));
                }
                facet_line = Some(line_no);
            }
            "vertex" => {
                if facet_line.is_none() {
                    return Err(bad("'vertex' outside a facet".into()));
                }
                let c: Vec<&str> = words.collect();
                if c.len() != 3 {
                    return Err(bad(format!(
                        "a vertex needs three coordinates, found {}",
                        c.len()
                    )));
                }
                let mut p = [0.0; 3];
                for (x, s) in p.iter_mut().zip(&c) {
                    *x = s
                        .parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| bad(format!("'{s}' is not a finite number")))?;
                }
                verts.push(DVec3::from_array(p));
            }
            "endfacet" => {
                let Some(start) = facet_line.take() else {
                    return Err(bad("'endfacet' without 'facet'".into()));
                };
                if verts.len() != 3 {
                    return Err(Error::parse(
                        path,
                        Some(start),
                        format!(
                            "the facet has {} vertices (STL facets are triangles)",
                            verts.len()
                        ),
                    ));
                }
                tris.push([verts[0], verts[1], verts[2]]);
                verts.clear();
            }
            other => {
                return Err(bad(format!(
                    "'{other}' is not an STL keyword (solid, facet, outer loop, vertex, \
                     endloop, endfacet, endsolid)"
                )))
            }
        }
    }
    if let Some(start) = facet_line {
        return Err(Error::parse(
            path,
            Some(start),
            "the facet is not closed by 'endfacet' (file truncated?)",
        ));
    }
    if solids == 0 {
        return Err(Error::parse(
            path,
            Some(1),
            "an ASCII STL file starts with 'solid'",
        ));
    }
    Ok(tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASCII: &str = "solid sheet\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   \
                         vertex 1 0 0\n   vertex 0 1 0.5\n  endloop\n endfacet\nendsolid sheet\n";

    fn binary(tris: &[[[f32; 3]; 3]]) -> Vec<u8> {
        // A header starting with "solid", as many binary writers make it.
        let mut b = b"solid binary header".to_vec();
        b.resize(80, b' ');
        b.extend((tris.len() as u32).to_le_bytes());
        for t in tris {
            b.extend([0u8; 12]);
            for v in t {
                for x in v {
                    b.extend(x.to_le_bytes());
                }
            }
            b.extend([0u8; 2]);
        }
        b
    }

    #[test]
    fn ascii_and_binary_give_the_same_triangles() {
        let p = Path::new("s.stl");
        let a = parse_stl(p, ASCII.as_bytes()).unwrap();
        let b = parse_stl(p, &binary(&[[[0., 0., 0.], [1., 0., 0.], [0., 1., 0.5]]])).unwrap();
        assert_eq!(a, b);
        assert_eq!(a[0][2], DVec3::new(0.0, 1.0, 0.5));
    }

    #[test]
    fn bad_files_are_named_errors() {
        let p = Path::new("s.stl");
        let err = |t: &str| parse_stl(p, t.as_bytes()).unwrap_err().to_string();
        assert!(err(&ASCII.replace("vertex 1 0 0", "vertex 1 nan 0")).contains("s.stl:5"));
        assert!(err(&ASCII.replace("   vertex 0 1 0.5\n", "")).contains("has 2 vertices"));
        assert!(err(&ASCII[..60]).contains("not closed"));
        assert!(err("solid x\nendsolid x\n").contains("no triangle"));
        assert!(err(&ASCII.replace("endloop", "loop")).contains("not an STL keyword"));
        assert!(err("facet normal 0 0 1\n").contains("not closed"));
        // A binary file cut short is neither binary nor text.
        let mut b = binary(&[[[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]]]);
        b.truncate(120);
        b[100] = 0xff;
        assert!(parse_stl(p, &b)
            .unwrap_err()
            .to_string()
            .contains("binary STL"));
        let b = binary(&[[[0., 0., 0.], [f32::INFINITY, 0., 0.], [0., 1., 0.]]]);
        assert!(parse_stl(p, &b)
            .unwrap_err()
            .to_string()
            .contains("non-finite"));
    }

    #[test]
    fn garbage_never_panics() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let base = binary(&[[[0., 0., 0.], [1., 0., 0.], [0., 1., 0.]]; 3]);
        for _ in 0..2000 {
            let mut b = if state % 2 == 0 {
                base.clone()
            } else {
                ASCII.as_bytes().to_vec()
            };
            for _ in 0..4 {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let i = (state as usize) % b.len();
                b[i] = (state >> 32) as u8;
            }
            let cut = (state >> 40) as usize % (b.len() + 1);
            b.truncate(cut);
            let _ = parse_stl(p_(), &b);
        }
    }

    fn p_() -> &'static Path {
        Path::new("fuzz.stl")
    }
}

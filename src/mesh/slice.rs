//! A planar slice of a 3D mesh as a 2D mesh of polygons (the thesis's fig. 3.9 view): each
//! cell cut by the plane gives the convex polygon of its edges' crossings, carrying the
//! cell's fields, so the 2D picture code can draw it coloured by origin.

use glam::{DVec2, DVec3};

use super::{CellKind, Field, Mesh, NO_MARKER};

/// A coordinate plane `axis = value` (axis 0 = x, 1 = y, 2 = z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub axis: usize,
    pub value: f64,
}

impl Plane {
    /// Parses `x=V`, `y=V` or `z=V`.
    pub fn parse(text: &str) -> Result<Plane, String> {
        let (a, v) = text
            .split_once('=')
            .ok_or_else(|| format!("slice '{text}': expected x=VALUE, y=VALUE or z=VALUE"))?;
        let axis = match a.trim() {
            "x" | "X" => 0,
            "y" | "Y" => 1,
            "z" | "Z" => 2,
            other => return Err(format!("slice '{text}': axis '{other}' is not x, y or z")),
        };
        let value: f64 = v
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("slice '{text}': '{}' is not a finite number", v.trim()))?;
        Ok(Plane { axis, value })
    }

    /// In-plane coordinates, right-handed with the axis: x → (y, z), y → (z, x), z → (x, y).
    pub fn project(&self, p: DVec3) -> DVec2 {
        match self.axis {
            0 => DVec2::new(p.y, p.z),
            1 => DVec2::new(p.z, p.x),
            _ => DVec2::new(p.x, p.y),
        }
    }
}

/// The unique edges of a 3D cell kind, from its faces.
fn edges(kind: CellKind) -> Vec<[usize; 2]> {
    let mut e: Vec<[usize; 2]> = Vec::new();
    for f in kind.faces() {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            let key = [a.min(b), a.max(b)];
            if !e.contains(&key) {
                e.push(key);
            }
        }
    }
    e
}

/// The slice of `mesh` (3D) by `plane`: one counter-clockwise polygon per cut cell, with the
/// cell fields of the cut cells. Vertices on the plane count as above it, so a cell touching
/// the plane from above gives no polygon and one below it gives its face on the plane once.
pub fn slice(mesh: &Mesh, plane: Plane) -> Mesh {
    let mut out = Mesh::new(2);
    let mut kept: Vec<usize> = Vec::new();
    let kind_edges: Vec<(CellKind, Vec<[usize; 2]>)> = [
        CellKind::Tetra,
        CellKind::Pyramid,
        CellKind::Prism,
        CellKind::Hexahedron,
    ]
    .into_iter()
    .map(|k| (k, edges(k)))
    .collect();
    let mut poly: Vec<DVec2> = Vec::new();
    for (i, (kind, nodes)) in mesh.cells.iter().enumerate() {
        let Some((_, es)) = kind_edges.iter().find(|(k, _)| *k == kind) else {
            continue;
        };
        let s: Vec<f64> = nodes
            .iter()
            .map(|&v| mesh.points[v as usize][plane.axis] - plane.value)
            .collect();
        if s.iter().all(|&x| x >= 0.0) || s.iter().all(|&x| x < 0.0) {
            continue;
        }
        poly.clear();
        for &[a, b] in es {
            if (s[a] >= 0.0) == (s[b] >= 0.0) {
                continue;
            }
            let (pa, pb) = (
                mesh.points[nodes[a] as usize],
                mesh.points[nodes[b] as usize],
            );
            let t = s[a] / (s[a] - s[b]);
            poly.push(plane.project(pa + (pb - pa) * t));
        }
        let c = poly.iter().copied().sum::<DVec2>() / poly.len() as f64;
        poly.sort_by(|p, q| {
            let (a, b) = ((*p - c).to_angle(), (*q - c).to_angle());
            a.total_cmp(&b)
        });
        poly.dedup_by(|p, q| p.distance(*q) <= 1e-12 * (1.0 + c.length()));
        if poly.len() < 3 {
            continue;
        }
        let base = out.points.len() as u32;
        out.points
            .extend(poly.iter().map(|p| DVec3::new(p.x, p.y, 0.0)));
        let ids: Vec<u32> = (0..poly.len() as u32).map(|k| base + k).collect();
        let kind = match ids.len() {
            3 => CellKind::Triangle,
            4 => CellKind::Quad,
            _ => CellKind::Polygon,
        };
        out.push_cell(kind, &ids, NO_MARKER);
        kept.push(i);
    }
    for f in &mesh.cell_fields {
        out.cell_fields.push(Field {
            name: f.name.clone(),
            components: f.components,
            data: kept
                .iter()
                .flat_map(|&i| {
                    f.data[i * f.components..(i + 1) * f.components]
                        .iter()
                        .copied()
                })
                .collect(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::polygon_signed_area;

    /// An n³ hexahedral grid on [0,1]³, each hex also as 5 or 6 tets would do the same.
    fn cube(n: usize) -> Mesh {
        let mut m = Mesh::new(3);
        for k in 0..=n {
            for j in 0..=n {
                for i in 0..=n {
                    m.points
                        .push(DVec3::new(i as f64, j as f64, k as f64) / n as f64);
                }
            }
        }
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let h = crate::mesh::structured_hex(n, n, i, j, k);
                    m.push_cell(CellKind::Hexahedron, &h, NO_MARKER);
                }
            }
        }
        m.cell_fields.push(Field {
            name: "origin".into(),
            components: 1,
            data: (0..n * n * n).map(|i| i as f64).collect(),
        });
        m
    }

    #[test]
    fn slice_of_a_cube_covers_its_cross_section_counter_clockwise() {
        let m = cube(4);
        for axis in 0..3 {
            let s = slice(&m, Plane { axis, value: 0.3 });
            assert_eq!(s.cells.len(), 16, "axis {axis}");
            let mut total = 0.0;
            for (_, nodes) in s.cells.iter() {
                let a = polygon_signed_area(nodes.iter().map(|&v| s.points[v as usize].truncate()));
                assert!(a > 0.0);
                total += a;
            }
            assert!((total - 1.0).abs() < 1e-12, "axis {axis}: {total}");
            assert_eq!(s.cell_fields[0].data.len(), 16);
        }
        // On a grid plane each column is drawn once: by the cell below it (vertices on the
        // plane count as above), not also by the cell above.
        assert_eq!(
            slice(
                &m,
                Plane {
                    axis: 2,
                    value: 0.5
                }
            )
            .cells
            .len(),
            16
        );
        assert_eq!(
            Plane::parse("y=-0.25"),
            Ok(Plane {
                axis: 1,
                value: -0.25
            })
        );
        assert!(Plane::parse("w=1").is_err() && Plane::parse("z=nan").is_err());
    }
}

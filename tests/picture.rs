//! Mesh pictures: rendered from a real fixture, decoded with the png crate, and checked pixel
//! by pixel where the mesh says what must be there.

mod common;

use std::path::Path;

use common::{assert_valid, fixture};
use glam::DVec2;
use overmend::io::read_mesh;
use overmend::mesh::{CellKind, Field, Mesh};
use overmend::picture::{
    kind_colour, marker_colour, overview_and_zoom_viewports, render_overview_and_zoom_png,
    render_png, viewport, PictureOptions, Viewport, Window, FRAME_COLOUR,
};

struct Image {
    width: u32,
    height: u32,
    rgba: Vec<u8>,
}

impl Image {
    fn at(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 4 * (y * self.width + x) as usize;
        [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2]]
    }

    /// The pixel containing pixel-space point `p`.
    fn at_point(&self, p: DVec2) -> [u8; 3] {
        assert!(p.x >= 0.0 && p.y >= 0.0, "{p}");
        self.at(p.x as u32, p.y as u32)
    }
}

fn decode(path: &Path) -> Image {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    let rgba = match info.color_type {
        png::ColorType::Rgba => buf[..info.buffer_size()].to_vec(),
        png::ColorType::Rgb => buf[..info.buffer_size()]
            .chunks(3)
            .flat_map(|c| [c[0], c[1], c[2], 255])
            .collect(),
        other => panic!("unexpected colour type {other:?}"),
    };
    Image {
        width: info.width,
        height: info.height,
        rgba,
    }
}

fn close(a: [u8; 3], b: [u8; 3], tol: u8) -> bool {
    (0..3).all(|k| a[k].abs_diff(b[k]) <= tol)
}

fn luminance(c: [u8; 3]) -> f64 {
    0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64
}

fn naca() -> Mesh {
    let m = read_mesh(&fixture("naca0012/naca0012_nearbody.msh")).unwrap();
    assert_valid(&m, "naca0012 near-body");
    m
}

/// `origin` = 0 for cells whose centroid lies before mid-chord, 1 behind it.
fn with_origin(mut m: Mesh) -> Mesh {
    let data = (0..m.cells.len())
        .map(|i| f64::from(centroid(&m, i).x >= 0.5))
        .collect();
    m.cell_fields.push(Field {
        name: "origin".into(),
        components: 1,
        data,
    });
    m
}

fn centroid(m: &Mesh, i: usize) -> DVec2 {
    let n = m.cells.nodes(i);
    n.iter()
        .map(|&k| m.points[k as usize].truncate())
        .sum::<DVec2>()
        / n.len() as f64
}

/// Incentre and inradius of triangle cell `i`.
fn incircle(m: &Mesh, i: usize) -> (DVec2, f64) {
    let n = m.cells.nodes(i);
    let p: Vec<DVec2> = n.iter().map(|&k| m.points[k as usize].truncate()).collect();
    let a = (p[1] - p[2]).length();
    let b = (p[2] - p[0]).length();
    let c = (p[0] - p[1]).length();
    let s = a + b + c;
    let centre = (a * p[0] + b * p[1] + c * p[2]) / s;
    (centre, 2.0 * m.cell_measure(i).abs() / s)
}

fn marker(m: &Mesh, name: &str) -> u32 {
    m.markers.iter().position(|k| k.name == name).unwrap() as u32
}

#[test]
fn picture_has_its_size_and_boundaries_in_their_marker_colours() {
    let m = naca();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("naca.png");
    let opts = PictureOptions::default();
    render_png(&m, &path, &opts).unwrap();
    let img = decode(&path);
    assert_eq!((img.width, img.height), (1600, 800));
    let vp = viewport(&m, &opts);
    for name in ["wall", "overset"] {
        let k = marker(&m, name);
        let want = marker_colour(k);
        let mut n = 0;
        for (j, (_, nodes)) in m.boundary.iter().enumerate() {
            if m.boundary_marker[j] != k {
                continue;
            }
            let mid = 0.5 * (m.points[nodes[0] as usize] + m.points[nodes[1] as usize]).truncate();
            let c = img.at_point(vp.to_pixel(mid));
            assert!(
                close(c, want, 12),
                "{name} edge {j}: pixel {c:?}, want {want:?}"
            );
            assert!(luminance(c) < 128.0, "{name} edge {j} is not dark: {c:?}");
            n += 1;
        }
        assert!(n >= 120, "{name}: only {n} edges checked");
    }
    // The wall's inside (the airfoil, no cells) stays background white.
    let inside = vp.to_pixel(DVec2::new(0.3, 0.0));
    assert_eq!(img.at_point(inside), [255, 255, 255]);
}

/// Pixel at the incentre of the `count` largest triangles: it has the expected fill colour
/// wherever the incircle is a few pixels wide.
fn assert_fills(
    m: &Mesh,
    img: &Image,
    vp: &Viewport,
    want: impl Fn(usize) -> [u8; 3],
    count: usize,
) {
    let mut tris: Vec<usize> = (0..m.cells.len())
        .filter(|&i| m.cells.kind(i) == CellKind::Triangle)
        .collect();
    tris.sort_by(|&a, &b| m.cell_measure(b).total_cmp(&m.cell_measure(a)));
    let mut checked = 0;
    for &i in tris.iter().take(count) {
        let (c, r) = incircle(m, i);
        if r * vp.scale() < 4.0 {
            continue;
        }
        let got = img.at_point(vp.to_pixel(c));
        assert_eq!(got, want(i), "cell {i} at {c}");
        checked += 1;
    }
    assert!(checked >= count / 2, "only {checked} cells big enough");
}

#[test]
fn large_cells_are_filled_by_origin_or_by_kind() {
    let m = with_origin(naca());
    let dir = tempfile::tempdir().unwrap();
    let opts = PictureOptions::default();
    let path = dir.path().join("origin.png");
    render_png(&m, &path, &opts).unwrap();
    let img = decode(&path);
    let vp = viewport(&m, &opts);
    let origin = m.cell_field("origin").unwrap().data.clone();
    let colour = |v: f64| {
        opts.categories
            .iter()
            .find(|c| c.value == v)
            .unwrap()
            .colour
    };
    assert_ne!(colour(0.0), colour(1.0));
    assert_fills(&m, &img, &vp, |i| colour(origin[i]), 40);
    // Both halves were sampled: the largest cells lie all around the fringe.
    let halves: Vec<bool> = (0..m.cells.len()).map(|i| origin[i] == 1.0).collect();
    assert!(halves.iter().any(|&h| h) && halves.iter().any(|&h| !h));

    // Without the field: by cell kind.
    let plain = naca();
    let path = dir.path().join("kind.png");
    render_png(&plain, &path, &opts).unwrap();
    let img = decode(&path);
    assert_fills(&plain, &img, &vp, |_| kind_colour(CellKind::Triangle), 40);
}

#[test]
fn zoom_panel_resolves_the_near_wall_mesh() {
    let m = naca();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two.png");
    let opts = PictureOptions::default();
    let zoom = Window::new(-0.05, -0.1, 0.15, 0.1);
    render_overview_and_zoom_png(&m, &path, zoom, &opts).unwrap();
    let img = decode(&path);
    assert_eq!((img.width, img.height), (1600, 800));
    let [full, zoomed] = overview_and_zoom_viewports(&m, zoom, &opts);
    // The zoom box sits inside its panel, not in the overview's half.
    assert!(zoomed.to_pixel(zoom.min).x >= 800.0 && full.to_pixel(zoom.max).x < 800.0);

    let fills = [
        kind_colour(CellKind::Triangle),
        kind_colour(CellKind::Quad),
        [255, 255, 255],
    ];
    // Edge pixels (neither a fill nor the background) and fill pixels inside the box, strictly
    // inside its frame, as each panel shows it.
    let count = |vp: &Viewport| {
        let a = vp.to_pixel(zoom.min);
        let b = vp.to_pixel(zoom.max);
        let (x0, x1) = (a.x.min(b.x) as u32 + 3, a.x.max(b.x) as u32 - 3);
        let (y0, y1) = (a.y.min(b.y) as u32 + 3, a.y.max(b.y) as u32 - 3);
        let (mut edge, mut fill, mut all) = (0usize, 0usize, 0usize);
        for y in y0..y1.min(img.height) {
            for x in x0..x1 {
                let c = img.at(x, y);
                all += 1;
                if fills.iter().any(|&f| close(c, f, 30)) {
                    fill += 1;
                } else {
                    edge += 1;
                }
            }
        }
        (edge, fill, all)
    };
    let (edge_full, _, all_full) = count(&full);
    let (edge_zoom, fill_zoom, all_zoom) = count(&zoomed);
    assert!(all_zoom > 50 * all_full, "{all_zoom} vs {all_full}");
    // The same piece of mesh: the zoom draws it with several times as many edge pixels...
    assert!(edge_zoom > 3 * edge_full, "{edge_zoom} vs {edge_full}");
    // ...and resolves its cells: most of the panel is fill, not a smear of edges.
    assert!(fill_zoom * 2 > all_zoom, "{fill_zoom} of {all_zoom}");
    // The overview frames the zoom box.
    let a = full.to_pixel(zoom.min);
    let b = full.to_pixel(zoom.max);
    let framed = (a.x as u32..b.x as u32)
        .filter(|&x| close(img.at(x, b.y.round() as u32), FRAME_COLOUR, 40))
        .count();
    assert!(framed as f64 > 0.9 * (b.x - a.x).floor(), "{framed}");
}

#[test]
fn a_window_inside_one_cell_shows_only_its_fill() {
    let m = naca();
    let big = (0..m.cells.len())
        .filter(|&i| m.cells.kind(i) == CellKind::Triangle)
        .max_by(|&a, &b| m.cell_measure(a).total_cmp(&m.cell_measure(b)))
        .unwrap();
    let (c, r) = incircle(&m, big);
    let h = 0.1 * r;
    let opts = PictureOptions {
        width: 300,
        height: 200,
        view: Some(Window::new(c.x - h, c.y - h, c.x + h, c.y + h)),
        legend: false,
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("inside.png");
    render_png(&m, &path, &opts).unwrap();
    let img = decode(&path);
    let vp = viewport(&m, &opts);
    let [x, y, w, hgt] = vp.area.map(|v| v as u32);
    // No vertex of the cell is in view: the bounding-box cull must still keep it.
    for yy in y + 1..y + hgt - 1 {
        for xx in x + 1..x + w - 1 {
            assert_eq!(
                img.at(xx, yy),
                kind_colour(CellKind::Triangle),
                "({xx}, {yy})"
            );
        }
    }
    // A window away from the mesh draws nothing.
    let away = PictureOptions {
        view: Some(Window::new(50.0, 50.0, 51.0, 51.0)),
        ..opts
    };
    render_png(&m, &path, &away).unwrap();
    let img = decode(&path);
    assert!(img.rgba.chunks(4).all(|p| p == [255, 255, 255, 255]));
}

#[test]
fn failed_render_leaves_no_file() {
    let m = naca();
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no/such/dir/x.png");
    let e = render_png(&m, &missing, &PictureOptions::default()).unwrap_err();
    assert!(e.to_string().contains("x.png"), "{e}");
    assert!(!missing.exists());
    let two = dir.path().join("no/two.png");
    let zoom = Window::new(0.0, 0.0, 0.1, 0.1);
    assert!(render_overview_and_zoom_png(&m, &two, zoom, &PictureOptions::default()).is_err());

    let path = dir.path().join("x.png");
    let bad = [
        PictureOptions {
            width: 0,
            ..Default::default()
        },
        PictureOptions {
            height: 100_000,
            ..Default::default()
        },
        PictureOptions {
            view: Some(Window::new(0.0, 0.0, 0.0, 1.0)),
            ..Default::default()
        },
        PictureOptions {
            view: Some(Window::new(0.0, 0.0, f64::NAN, 1.0)),
            ..Default::default()
        },
    ];
    for opts in &bad {
        assert!(render_png(&m, &path, opts).is_err(), "{opts:?}");
    }
    let flat = Window::new(0.0, 0.0, 1.0, 0.0);
    assert!(render_overview_and_zoom_png(&m, &path, flat, &PictureOptions::default()).is_err());
    let slab = overmend::foam::extrude_to_slab(&m, 0.1).unwrap();
    assert!(render_png(&slab, &path, &PictureOptions::default())
        .unwrap_err()
        .to_string()
        .contains("2D"));
    // Nothing at all was left in the folder, not even a temporary file.
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

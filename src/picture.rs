//! Pictures of 2D meshes (PNG), drawn the way people look at meshes: cells filled lightly by
//! a cell field (the merge's `origin`: background / overset / fill) or by cell kind, cell edges
//! as thin dark anti-aliased lines, boundary elements thicker in one colour per marker, an
//! optional zoom window, a title and a legend.
//!
//! Rasterized by tiny-skia (pure Rust, anti-aliased); text uses the public-domain 8×8 bitmap
//! glyphs of `font8x8` (ASCII), scaled by an integer, so no font file is needed.
//!
//! Cost is linear in the cells of the view: cells whose bounding box misses the view are
//! culled, edges are deduplicated (an interior edge is drawn once), and edges shorter than
//! [`MIN_EDGE_PX`] are skipped (the fill covers them). A million cells take seconds.

use std::path::Path;

use glam::DVec2;
use rayon::prelude::*;
use tiny_skia::{
    Color, FillRule, LineCap, Paint, PathBuilder, Pixmap, PixmapPaint, PremultipliedColorU8, Rect,
    Stroke, Transform,
};

use crate::error::{Error, Result};
use crate::gapfill::ORIGIN_FILL;
use crate::io::atomic_write;
use crate::mesh::{CellKind, Mesh, NO_MARKER};

/// Edges shorter than this many pixels are not drawn.
pub const MIN_EDGE_PX: f64 = 0.1;

/// Largest picture side accepted (pixels).
pub const MAX_SIDE: u32 = 16384;

/// An axis-aligned rectangle in mesh coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    pub min: DVec2,
    pub max: DVec2,
}

impl Window {
    pub fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Self {
        Window {
            min: DVec2::new(x0.min(x1), y0.min(y1)),
            max: DVec2::new(x0.max(x1), y0.max(y1)),
        }
    }

    /// Bounding box of the finite points among `pts`; `None` if there are none.
    pub fn of_points(pts: impl IntoIterator<Item = DVec2>) -> Option<Self> {
        let mut w: Option<Window> = None;
        for p in pts.into_iter().filter(|p| p.is_finite()) {
            w = Some(match w {
                None => Window { min: p, max: p },
                Some(w) => Window {
                    min: w.min.min(p),
                    max: w.max.max(p),
                },
            });
        }
        w
    }

    /// Grown by `fraction` of its larger side on every side (a flat window grows to a
    /// square of that size, a point to a unit square).
    pub fn expanded(&self, fraction: f64) -> Self {
        let side = (self.max - self.min).max_element();
        let pad = if side > 0.0 { side * fraction } else { 0.5 };
        Window {
            min: self.min - DVec2::splat(pad),
            max: self.max + DVec2::splat(pad),
        }
    }

    pub fn size(&self) -> DVec2 {
        self.max - self.min
    }

    pub fn center(&self) -> DVec2 {
        0.5 * (self.min + self.max)
    }

    fn is_usable(&self) -> bool {
        self.min.is_finite() && self.max.is_finite() && self.size().min_element() > 0.0
    }

    fn intersects(&self, lo: DVec2, hi: DVec2) -> bool {
        lo.x <= self.max.x && hi.x >= self.min.x && lo.y <= self.max.y && hi.y >= self.min.y
    }
}

/// A fill category: cells whose field value is `value` get `colour`, named `label` in the
/// legend.
#[derive(Debug, Clone, PartialEq)]
pub struct Category {
    pub value: f64,
    pub label: String,
    pub colour: [u8; 3],
}

/// How a picture is drawn. `Default` gives 1600×800, fill by `origin` (0 background,
/// 1 overset, [`ORIGIN_FILL`] fill; see [`origin_categories`] for N named components),
/// legend and title on.
#[derive(Debug, Clone, PartialEq)]
pub struct PictureOptions {
    pub width: u32,
    pub height: u32,
    /// The part of the mesh to show; `None`: the whole mesh with a small margin.
    pub view: Option<Window>,
    /// Cell field that colours the cells. When the mesh lacks it (or it is `None`), cells are
    /// coloured by kind (triangle / quad / polygon).
    pub fill_field: Option<String>,
    /// Colours and legend names of values of `fill_field`. Integer values not listed get
    /// further colours of a light palette ("<field> = v"); a field with non-integer values or
    /// more than [`MAX_CATEGORIES`] distinct ones is drawn with a light colour ramp.
    pub categories: Vec<Category>,
    /// Cell edge width in pixels (below 1: a hairline of that opacity).
    pub edge_width: f32,
    pub edge_colour: [u8; 3],
    /// Boundary element width in pixels.
    pub boundary_width: f32,
    pub background: [u8; 3],
    pub legend: bool,
    /// Title drawn at the top; `None`: no title strip.
    pub title: Option<String>,
}

/// More distinct values than this and a field is drawn as continuous.
pub const MAX_CATEGORIES: usize = 16;

/// Light fills (ColorBrewer-like pastels), categories after the listed ones cycle here.
const FILLS: [[u8; 3]; 8] = [
    [198, 219, 239],
    [253, 208, 162],
    [199, 233, 192],
    [218, 218, 235],
    [252, 187, 161],
    [255, 255, 179],
    [204, 235, 235],
    [240, 200, 225],
];

/// Strong colours for boundary markers, by marker index.
pub const MARKER_COLOURS: [[u8; 3]; 8] = [
    [214, 39, 40],
    [31, 119, 180],
    [44, 160, 44],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [188, 189, 34],
    [23, 190, 207],
];

/// Colour of boundary elements without a marker.
pub const UNMARKED_COLOUR: [u8; 3] = [60, 60, 60];

/// Colour of the zoom frame drawn on the overview panel.
pub const FRAME_COLOUR: [u8; 3] = [0, 0, 0];

const NAN_FILL: [u8; 3] = [225, 225, 225];

impl Default for PictureOptions {
    fn default() -> Self {
        PictureOptions {
            width: 1600,
            height: 800,
            view: None,
            fill_field: Some("origin".into()),
            categories: origin_categories(&["background", "overset"]),
            edge_width: 0.8,
            edge_colour: [40, 40, 40],
            boundary_width: 3.0,
            background: [255, 255, 255],
            legend: true,
            title: None,
        }
    }
}

/// Legend categories of the merge's `origin` field: component k (0: the background) named
/// `names[k]`, and the gap fill. The fill keeps one colour whatever the component count.
pub fn origin_categories<S: AsRef<str>>(names: &[S]) -> Vec<Category> {
    let fill_colour = FILLS[2];
    let mut spare = FILLS.iter().filter(|&&c| c != fill_colour).cycle();
    let mut cats: Vec<Category> = names
        .iter()
        .enumerate()
        .map(|(k, n)| Category {
            value: k as f64,
            label: n.as_ref().to_string(),
            colour: *spare.next().expect("FILLS has more than one colour"),
        })
        .collect();
    cats.push(Category {
        value: ORIGIN_FILL,
        label: "fill".into(),
        colour: fill_colour,
    });
    cats
}

/// The fill colour of a cell kind when no field colours the cells.
pub fn kind_colour(kind: CellKind) -> [u8; 3] {
    match kind {
        CellKind::Triangle => FILLS[0],
        CellKind::Quad => FILLS[1],
        _ => FILLS[2],
    }
}

/// The colour boundary elements of marker index `m` (or [`NO_MARKER`]) are drawn in.
pub fn marker_colour(m: u32) -> [u8; 3] {
    if m == NO_MARKER {
        UNMARKED_COLOUR
    } else {
        MARKER_COLOURS[m as usize % MARKER_COLOURS.len()]
    }
}

/// Maps mesh coordinates into a panel of the picture, preserving the aspect ratio: the
/// window is centred in the panel's drawing area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Viewport {
    pub window: Window,
    /// Pixel coordinates of the drawing area: left, top, width, height.
    pub area: [f64; 4],
    scale: f64,
}

impl Viewport {
    pub fn new(window: Window, area: [f64; 4]) -> Self {
        let s = window.size();
        let scale = (area[2] / s.x).min(area[3] / s.y);
        Viewport {
            window,
            area,
            scale,
        }
    }

    /// Pixels per mesh unit.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Pixel position (x right, y down; pixel (i, j) covers [i, i+1) × [j, j+1)).
    pub fn to_pixel(&self, p: DVec2) -> DVec2 {
        let c = self.window.center();
        let cx = self.area[0] + 0.5 * self.area[2];
        let cy = self.area[1] + 0.5 * self.area[3];
        DVec2::new(cx + (p.x - c.x) * self.scale, cy - (p.y - c.y) * self.scale)
    }

    /// The mesh-coordinate rectangle actually visible in the drawing area (at least the
    /// window; more along the axis the aspect ratio leaves room on).
    pub fn visible(&self) -> Window {
        let c = self.window.center();
        let half = DVec2::new(self.area[2], self.area[3]) / (2.0 * self.scale);
        Window {
            min: c - half,
            max: c + half,
        }
    }
}

/// Padding around the drawing area, pixels.
const PAD: f64 = 8.0;

fn text_scale(height: u32) -> u32 {
    (height / 400).clamp(1, 4)
}

/// Height of the title strip for a picture of this height (0 without a title).
fn title_strip(height: u32, title: bool) -> f64 {
    if title {
        (8 * text_scale(height) + 8) as f64
    } else {
        0.0
    }
}

fn check_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(Error::Unsupported(format!(
            "picture size {width}×{height}: each side must be 1..={MAX_SIDE} pixels"
        )));
    }
    Ok(())
}

fn check_mesh(mesh: &Mesh) -> Result<()> {
    if mesh.dim != 2 {
        return Err(Error::Unsupported(format!(
            "pictures are of 2D meshes; this one is {}D",
            mesh.dim
        )));
    }
    mesh.check_consistency().map_err(Error::InvalidMesh)
}

/// The window shown when the options name none: the mesh's bounding box plus 3 %.
pub fn default_window(mesh: &Mesh) -> Window {
    Window::of_points(mesh.points.iter().map(|p| p.truncate()))
        .unwrap_or(Window::new(0.0, 0.0, 1.0, 1.0))
        .expanded(0.03)
}

/// The viewport [`render_png`] uses for `mesh` under `opts`.
pub fn viewport(mesh: &Mesh, opts: &PictureOptions) -> Viewport {
    panel_viewport(mesh, opts, 0.0, opts.width, opts.height, opts.view)
}

fn panel_viewport(
    mesh: &Mesh,
    opts: &PictureOptions,
    left: f64,
    width: u32,
    height: u32,
    view: Option<Window>,
) -> Viewport {
    let top = title_strip(height, opts.title.is_some());
    let window = view.unwrap_or_else(|| default_window(mesh));
    Viewport::new(
        window,
        [
            left + PAD,
            top + PAD,
            (width as f64 - 2.0 * PAD).max(1.0),
            (height as f64 - top - 2.0 * PAD).max(1.0),
        ],
    )
}

/// Draws `mesh` into a PNG at `path` (written atomically: on error no file is left).
pub fn render_png(mesh: &Mesh, path: &Path, opts: &PictureOptions) -> Result<()> {
    check_size(opts.width, opts.height)?;
    check_mesh(mesh)?;
    if let Some(w) = opts.view {
        check_window(&w)?;
    }
    let mut pm = new_pixmap(opts.width, opts.height, opts.background)?;
    let vp = viewport(mesh, opts);
    let style = Style::new(mesh, opts);
    draw_mesh(&mut pm, mesh, &vp, opts, &style);
    clear_margins(&mut pm, &vp, opts.background);
    if let Some(t) = &opts.title {
        draw_title(&mut pm, 0, t);
    }
    if opts.legend {
        draw_legend(&mut pm, mesh, &style, opts, opts.width as f64);
    }
    save(&pm, path)
}

/// The two viewports of [`render_overview_and_zoom_png`]: the whole mesh (left panel) and
/// the zoom window (right panel).
pub fn overview_and_zoom_viewports(
    mesh: &Mesh,
    zoom: Window,
    opts: &PictureOptions,
) -> [Viewport; 2] {
    let half = opts.width / 2;
    let titled = PictureOptions {
        title: Some(String::new()),
        ..opts.clone()
    };
    [
        panel_viewport(mesh, &titled, 0.0, half, opts.height, opts.view),
        panel_viewport(
            mesh,
            &titled,
            half as f64,
            opts.width - half,
            opts.height,
            Some(zoom),
        ),
    ]
}

/// Two panels side by side in one PNG of `opts.width × opts.height`: the whole mesh (or
/// `opts.view`) with the zoom window framed, and the zoom window itself (e.g. the gap
/// region), each with a title; the legend goes on the overview panel.
pub fn render_overview_and_zoom_png(
    mesh: &Mesh,
    path: &Path,
    zoom: Window,
    opts: &PictureOptions,
) -> Result<()> {
    check_size(opts.width, opts.height)?;
    if opts.width < 2 {
        return Err(Error::Unsupported(
            "a two-panel picture needs a width of at least 2 pixels".into(),
        ));
    }
    check_mesh(mesh)?;
    check_window(&zoom)?;
    if let Some(w) = opts.view {
        check_window(&w)?;
    }
    let style = Style::new(mesh, opts);
    let [vp0, vp1] = overview_and_zoom_viewports(mesh, zoom, opts);
    let half = opts.width / 2;
    let mut pm = new_pixmap(opts.width, opts.height, opts.background)?;

    let mut left = new_pixmap(half, opts.height, opts.background)?;
    draw_mesh(&mut left, mesh, &vp0, opts, &style);
    clear_margins(&mut left, &vp0, opts.background);
    draw_frame(&mut left, &vp0, &zoom);
    let base = opts
        .title
        .as_deref()
        .map(|t| format!("{t}: "))
        .unwrap_or_default();
    draw_title(&mut left, 0, &format!("{base}whole mesh"));
    if opts.legend {
        draw_legend(&mut left, mesh, &style, opts, half as f64);
    }
    pm.draw_pixmap(
        0,
        0,
        left.as_ref(),
        &PixmapPaint::default(),
        Transform::identity(),
        None,
    );

    let mut right = new_pixmap(opts.width - half, opts.height, opts.background)?;
    // Drawn in its own pixmap, so the panel's coordinates start at 0.
    let mut vp1_local = vp1;
    vp1_local.area[0] -= half as f64;
    draw_mesh(&mut right, mesh, &vp1_local, opts, &style);
    clear_margins(&mut right, &vp1_local, opts.background);
    draw_title(
        &mut right,
        0,
        &format!(
            "zoom [{}, {}] x [{}, {}]",
            short(zoom.min.x),
            short(zoom.max.x),
            short(zoom.min.y),
            short(zoom.max.y)
        ),
    );
    pm.draw_pixmap(
        half as i32,
        0,
        right.as_ref(),
        &PixmapPaint::default(),
        Transform::identity(),
        None,
    );
    // A separator between the panels.
    fill_rect(
        &mut pm,
        half as f32 - 1.0,
        0.0,
        1.0,
        opts.height as f32,
        [150; 3],
    );
    save(&pm, path)
}

/// Bounding box (grown by `margin` of its size) of the cells whose `field` equals `value`,
/// e.g. the gap fill of a merged mesh for the zoom panel; `None` if there are none.
pub fn cells_window(mesh: &Mesh, field: &str, value: f64, margin: f64) -> Option<Window> {
    let f = mesh.cell_field(field)?;
    if f.components == 0 {
        return None;
    }
    let pts = (0..mesh.cells.len())
        .filter(|&i| f.data[i * f.components] == value)
        .flat_map(|i| mesh.cells.nodes(i).iter())
        .map(|&n| mesh.points[n as usize].truncate());
    Window::of_points(pts).map(|w| w.expanded(margin))
}

fn short(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

fn check_window(w: &Window) -> Result<()> {
    if !w.is_usable() {
        return Err(Error::Unsupported(format!(
            "picture window [{}, {}] x [{}, {}] is empty or not finite",
            w.min.x, w.max.x, w.min.y, w.max.y
        )));
    }
    Ok(())
}

fn new_pixmap(w: u32, h: u32, bg: [u8; 3]) -> Result<Pixmap> {
    let mut pm = Pixmap::new(w, h)
        .ok_or_else(|| Error::Unsupported(format!("cannot allocate a {w}×{h} picture")))?;
    pm.fill(Color::from_rgba8(bg[0], bg[1], bg[2], 255));
    Ok(pm)
}

fn save(pm: &Pixmap, path: &Path) -> Result<()> {
    let bytes = pm
        .encode_png()
        .map_err(|e| Error::Unsupported(format!("{}: PNG encoding failed: {e}", path.display())))?;
    atomic_write(path, |w| w.write_all(&bytes))
}

fn paint(c: [u8; 3], alpha: u8) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color_rgba8(c[0], c[1], c[2], alpha);
    p.anti_alias = true;
    p
}

fn fill_rect(pm: &mut Pixmap, x: f32, y: f32, w: f32, h: f32, c: [u8; 3]) {
    if let Some(r) = Rect::from_xywh(x, y, w, h) {
        let mut p = paint(c, 255);
        p.anti_alias = false;
        pm.fill_rect(r, &p, Transform::identity(), None);
    }
}

/// How cells are coloured: per cell an index into `colours`.
#[derive(Debug)]
struct Style {
    /// Per cell: index into `colours`.
    cell_colour: Vec<u32>,
    colours: Vec<[u8; 3]>,
    /// Legend entries for fills: (colour index, label); in legend order.
    entries: Vec<(u32, String)>,
}

/// Number of steps of the continuous colour ramp.
const RAMP_STEPS: usize = 32;

impl Style {
    fn new(mesh: &Mesh, opts: &PictureOptions) -> Style {
        let field = opts
            .fill_field
            .as_deref()
            .and_then(|n| mesh.cell_field(n))
            .filter(|f| f.components > 0);
        let Some(field) = field else {
            return Style::by_kind(mesh);
        };
        let nc = field.components;
        let values: Vec<f64> = (0..mesh.cells.len()).map(|i| field.data[i * nc]).collect();
        let mut distinct: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        let integral = distinct.iter().all(|v| v.fract() == 0.0);
        if integral && distinct.len() <= MAX_CATEGORIES {
            Style::categorical(&values, &distinct, &field.name, opts)
        } else {
            Style::ramp(&values, &distinct, &field.name)
        }
    }

    fn by_kind(mesh: &Mesh) -> Style {
        let kinds = [CellKind::Triangle, CellKind::Quad, CellKind::Polygon];
        let slot = |k: CellKind| kinds.iter().position(|&x| x == k).unwrap_or(2) as u32;
        let cell_colour: Vec<u32> = mesh.cells.kinds().iter().map(|&k| slot(k)).collect();
        let mut used = [false; 3];
        for &c in &cell_colour {
            used[c as usize] = true;
        }
        let entries = (0..3)
            .filter(|&i| used[i])
            .map(|i| (i as u32, format!("{}s", kinds[i].name())))
            .collect();
        Style {
            cell_colour,
            colours: kinds.iter().map(|&k| kind_colour(k)).collect(),
            entries,
        }
    }

    fn categorical(values: &[f64], distinct: &[f64], name: &str, opts: &PictureOptions) -> Style {
        let mut colours = vec![NAN_FILL];
        let mut entries = Vec::new();
        let mut spare = FILLS
            .iter()
            .filter(|c| !opts.categories.iter().any(|k| k.colour == **c))
            .cycle();
        let mut value_slot: Vec<(f64, u32)> = Vec::new();
        for &v in distinct {
            let (colour, label) = match opts.categories.iter().find(|c| c.value == v) {
                Some(c) => (c.colour, c.label.clone()),
                None => (
                    *spare.next().unwrap_or(&FILLS[0]),
                    format!("{name} = {}", short(v)),
                ),
            };
            colours.push(colour);
            let slot = colours.len() as u32 - 1;
            entries.push((slot, label));
            value_slot.push((v, slot));
        }
        let cell_colour: Vec<u32> = values
            .iter()
            .map(|v| {
                value_slot
                    .binary_search_by(|(x, _)| x.total_cmp(v))
                    .map(|k| value_slot[k].1)
                    .unwrap_or(0)
            })
            .collect();
        if cell_colour.contains(&0) {
            entries.push((0, format!("{name} undefined")));
        }
        Style {
            cell_colour,
            colours,
            entries,
        }
    }

    fn ramp(values: &[f64], distinct: &[f64], name: &str) -> Style {
        let (lo, hi) = match (distinct.first(), distinct.last()) {
            (Some(&a), Some(&b)) => (a, b),
            _ => (0.0, 1.0),
        };
        let mut colours = vec![NAN_FILL];
        colours.extend((0..RAMP_STEPS).map(|k| ramp_colour(k as f64 / (RAMP_STEPS - 1) as f64)));
        let cell_colour = values
            .iter()
            .map(|&v| {
                if !v.is_finite() {
                    0
                } else {
                    let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.0 };
                    1 + (t * (RAMP_STEPS - 1) as f64).round() as u32
                }
            })
            .collect();
        Style {
            cell_colour,
            colours,
            entries: vec![
                (1, format!("{name} = {}", short(lo))),
                (RAMP_STEPS as u32, format!("{name} = {}", short(hi))),
            ],
        }
    }
}

/// A light blue → yellow → red ramp (lightened so that edges stay visible over it).
fn ramp_colour(t: f64) -> [u8; 3] {
    let stops = [
        [49.0, 54.0, 149.0],
        [255.0, 255.0, 191.0],
        [165.0, 0.0, 38.0],
    ];
    let t = t.clamp(0.0, 1.0) * 2.0;
    let (a, b, f) = if t <= 1.0 {
        (stops[0], stops[1], t)
    } else {
        (stops[1], stops[2], t - 1.0)
    };
    let mut c = [0u8; 3];
    for k in 0..3 {
        let v = a[k] + (b[k] - a[k]) * f;
        c[k] = (0.45 * v + 0.55 * 255.0).round() as u8;
    }
    c
}

/// Fills, edges and boundary of the cells visible in `vp`.
fn draw_mesh(pm: &mut Pixmap, mesh: &Mesh, vp: &Viewport, opts: &PictureOptions, style: &Style) {
    let visible = vp.visible();
    let pts = &mesh.points;
    let px: Vec<DVec2> = pts.par_iter().map(|p| vp.to_pixel(p.truncate())).collect();
    let cells = &mesh.cells;
    let shown: Vec<bool> = (0..cells.len())
        .into_par_iter()
        .map(|i| {
            let nodes = cells.nodes(i);
            if nodes.len() < 3 {
                return false;
            }
            let mut lo = DVec2::INFINITY;
            let mut hi = DVec2::NEG_INFINITY;
            for &n in nodes {
                let p = pts[n as usize].truncate();
                lo = lo.min(p);
                hi = hi.max(p);
            }
            lo.is_finite() && hi.is_finite() && visible.intersects(lo, hi)
        })
        .collect();

    // One path per colour: adjacent cells of a colour then show no seams between them.
    let mut builders: Vec<PathBuilder> = (0..style.colours.len())
        .map(|_| PathBuilder::new())
        .collect();
    for i in (0..cells.len()).filter(|&i| shown[i]) {
        let b = &mut builders[style.cell_colour[i] as usize];
        let nodes = cells.nodes(i);
        let p0 = px[nodes[0] as usize];
        b.move_to(p0.x as f32, p0.y as f32);
        for &n in &nodes[1..] {
            let p = px[n as usize];
            b.line_to(p.x as f32, p.y as f32);
        }
        b.close();
    }
    for (k, b) in builders.into_iter().enumerate() {
        if let Some(path) = b.finish() {
            pm.fill_path(
                &path,
                &paint(style.colours[k], 255),
                FillRule::Winding,
                Transform::identity(),
                None,
            );
        }
    }

    // Each edge once, whichever cells share it.
    let mut edges: Vec<u64> = (0..cells.len())
        .into_par_iter()
        .filter(|&i| shown[i])
        .flat_map_iter(|i| {
            let nodes = cells.nodes(i);
            let n = nodes.len();
            (0..n).filter_map(move |k| {
                let (a, b) = (nodes[k], nodes[(k + 1) % n]);
                let (a, b) = (a.min(b), a.max(b));
                (a != b).then_some(((a as u64) << 32) | b as u64)
            })
        })
        .collect();
    edges.par_sort_unstable();
    edges.dedup();
    // Dense edges are drawn fainter, so that a region too fine to resolve shows as a grey
    // of its fill rather than a black blob.
    const FADE: [(f64, u8); 7] = [
        (0.5, 20),
        (1.0, 35),
        (2.0, 60),
        (3.0, 100),
        (5.0, 160),
        (8.0, 210),
        (f64::INFINITY, 255),
    ];
    let mut builders: Vec<PathBuilder> = FADE.iter().map(|_| PathBuilder::new()).collect();
    for e in edges {
        let p = px[(e >> 32) as usize];
        let q = px[(e & 0xffff_ffff) as usize];
        let len = (q - p).length();
        // NaN lengths (points at infinity) are skipped too.
        if len.is_nan() || len < MIN_EDGE_PX {
            continue;
        }
        let k = FADE
            .iter()
            .position(|&(l, _)| len < l)
            .unwrap_or(FADE.len() - 1);
        builders[k].move_to(p.x as f32, p.y as f32);
        builders[k].line_to(q.x as f32, q.y as f32);
    }
    let stroke = Stroke {
        width: opts.edge_width,
        ..Stroke::default()
    };
    for (k, b) in builders.into_iter().enumerate() {
        if let Some(path) = b.finish() {
            pm.stroke_path(
                &path,
                &paint(opts.edge_colour, FADE[k].1),
                &stroke,
                Transform::identity(),
                None,
            );
        }
    }

    // Boundary by marker, in marker order, unmarked first (so markers win where they meet).
    let mut by_marker: Vec<(u32, PathBuilder)> = Vec::new();
    for (j, nodes) in mesh.boundary.iter().map(|(_, n)| n).enumerate() {
        if nodes.len() < 2 {
            continue;
        }
        let lo = nodes
            .iter()
            .map(|&n| pts[n as usize].truncate())
            .fold(DVec2::INFINITY, DVec2::min);
        let hi = nodes
            .iter()
            .map(|&n| pts[n as usize].truncate())
            .fold(DVec2::NEG_INFINITY, DVec2::max);
        if !(lo.is_finite() && hi.is_finite() && visible.intersects(lo, hi)) {
            continue;
        }
        let m = mesh.boundary_marker[j];
        let slot = match by_marker.iter().position(|(x, _)| *x == m) {
            Some(s) => s,
            None => {
                by_marker.push((m, PathBuilder::new()));
                by_marker.len() - 1
            }
        };
        let b = &mut by_marker[slot].1;
        let p = px[nodes[0] as usize];
        b.move_to(p.x as f32, p.y as f32);
        for &n in &nodes[1..] {
            let q = px[n as usize];
            b.line_to(q.x as f32, q.y as f32);
        }
    }
    by_marker.sort_by_key(|(m, _)| m.wrapping_add(1));
    let stroke = Stroke {
        width: opts.boundary_width,
        line_cap: LineCap::Round,
        ..Stroke::default()
    };
    for (m, b) in by_marker {
        if let Some(path) = b.finish() {
            pm.stroke_path(
                &path,
                &paint(marker_colour(m), 255),
                &stroke,
                Transform::identity(),
                None,
            );
        }
    }
}

/// Paints over what was drawn outside the viewport's drawing area (cells straddling its
/// edge), so the title strip and the padding stay clean.
fn clear_margins(pm: &mut Pixmap, vp: &Viewport, bg: [u8; 3]) {
    let (w, h) = (pm.width() as f32, pm.height() as f32);
    let [x, y, aw, ah] = vp.area.map(|v| v as f32);
    fill_rect(pm, 0.0, 0.0, w, y, bg);
    fill_rect(pm, 0.0, y + ah, w, h - y - ah, bg);
    fill_rect(pm, 0.0, y, x, ah, bg);
    fill_rect(pm, x + aw, y, w - x - aw, ah, bg);
}

/// The zoom window's outline on the overview.
fn draw_frame(pm: &mut Pixmap, vp: &Viewport, w: &Window) {
    let a = vp.to_pixel(w.min);
    let b = vp.to_pixel(w.max);
    let (x0, x1) = (a.x.min(b.x), a.x.max(b.x));
    let (y0, y1) = (a.y.min(b.y), a.y.max(b.y));
    if let Some(r) = Rect::from_ltrb(x0 as f32, y0 as f32, x1 as f32, y1 as f32) {
        let path = PathBuilder::from_rect(r);
        let stroke = Stroke {
            width: 2.0,
            ..Stroke::default()
        };
        pm.stroke_path(
            &path,
            &paint(FRAME_COLOUR, 255),
            &stroke,
            Transform::identity(),
            None,
        );
    }
}

fn draw_title(pm: &mut Pixmap, y: u32, text: &str) {
    if text.is_empty() {
        return;
    }
    let s = text_scale(pm.height());
    draw_text(pm, PAD as i64, (y + 4) as i64, s, text, [0, 0, 0]);
}

/// Legend in the top-right corner of the panel: fill categories, then boundary markers.
fn draw_legend(pm: &mut Pixmap, mesh: &Mesh, style: &Style, opts: &PictureOptions, width: f64) {
    let s = text_scale(pm.height());
    let line = (8 * s + 6) as f64;
    let mut markers: Vec<u32> = mesh.boundary_marker.clone();
    markers.sort_unstable();
    markers.dedup();
    let marker_name = |m: u32| {
        mesh.marker_name(m)
            .map(str::to_string)
            .unwrap_or_else(|| "unmarked".into())
    };
    let labels: Vec<String> = style
        .entries
        .iter()
        .map(|(_, l)| l.clone())
        .chain(markers.iter().map(|&m| marker_name(m)))
        .collect();
    if labels.is_empty() {
        return;
    }
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let swatch = (16 * s) as f64;
    let w = PAD + swatch + 6.0 + (chars as u32 * 8 * s) as f64 + PAD;
    let h = PAD + labels.len() as f64 * line + PAD - 6.0;
    let x0 = (width - w - PAD).max(0.0);
    let y0 = title_strip(pm.height(), true) + PAD;
    if let Some(r) = Rect::from_xywh(x0 as f32, y0 as f32, w as f32, h as f32) {
        pm.fill_rect(r, &paint(opts.background, 225), Transform::identity(), None);
        let path = PathBuilder::from_rect(r);
        pm.stroke_path(
            &path,
            &paint([120; 3], 255),
            &Stroke::default(),
            Transform::identity(),
            None,
        );
    }
    let mut y = y0 + PAD;
    let glyph = (8 * s) as f64;
    for (slot, label) in &style.entries {
        let c = style.colours[*slot as usize];
        fill_rect(
            pm,
            (x0 + PAD) as f32,
            y as f32,
            swatch as f32,
            glyph as f32,
            opts.edge_colour,
        );
        fill_rect(
            pm,
            (x0 + PAD + 1.0) as f32,
            (y + 1.0) as f32,
            (swatch - 2.0) as f32,
            (glyph - 2.0) as f32,
            c,
        );
        draw_text(
            pm,
            (x0 + PAD + swatch + 6.0) as i64,
            y as i64,
            s,
            label,
            [0; 3],
        );
        y += line;
    }
    for &m in &markers {
        let band = (opts.boundary_width as f64).max(2.0);
        fill_rect(
            pm,
            (x0 + PAD) as f32,
            (y + 0.5 * glyph - 0.5 * band) as f32,
            swatch as f32,
            band as f32,
            marker_colour(m),
        );
        draw_text(
            pm,
            (x0 + PAD + swatch + 6.0) as i64,
            y as i64,
            s,
            &marker_name(m),
            [0; 3],
        );
        y += line;
    }
}

/// ASCII text in 8×8 glyphs scaled by `scale`, top-left at (x, y); clipped to the pixmap.
fn draw_text(pm: &mut Pixmap, x: i64, y: i64, scale: u32, text: &str, c: [u8; 3]) {
    let (w, h) = (pm.width() as i64, pm.height() as i64);
    let colour = PremultipliedColorU8::from_rgba(c[0], c[1], c[2], 255)
        .unwrap_or(PremultipliedColorU8::TRANSPARENT);
    let s = scale as i64;
    let pixels = pm.pixels_mut();
    for (k, ch) in text.chars().enumerate() {
        let code = if ch.is_ascii() {
            ch as usize
        } else {
            b'?' as usize
        };
        let glyph = font8x8::legacy::BASIC_LEGACY[code];
        let gx = x + k as i64 * 8 * s;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) == 0 {
                    continue;
                }
                for dy in 0..s {
                    for dx in 0..s {
                        let px = gx + col as i64 * s + dx;
                        let py = y + row as i64 * s + dy;
                        if (0..w).contains(&px) && (0..h).contains(&py) {
                            pixels[(py * w + px) as usize] = colour;
                        }
                    }
                }
            }
        }
    }
}

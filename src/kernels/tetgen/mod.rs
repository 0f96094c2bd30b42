//! TetGen 1.5 backend of [`PlcTetrahedralizer`] (Debian libtet1.5-dev, through a cxx bridge;
//! C++ side in `cpp/tetgen_shim.cpp`).
//!
//! # Failure path
//!
//! TetGen reports errors by calling `terminatetetgen()`, which throws an `int` code. Debian's
//! libtet 1.5.0 frees the mesh there and unwinding frees it again: a double free that kills
//! the process. `cpp/tetgen_terminate.cpp` defines a replacement that only throws, which
//! interposes on libtet's copy when the executable exports it (build.rs passes
//! `--export-dynamic-symbol` for this package's binaries and tests; a downstream binary must
//! do the same). [`failure_path_is_safe`] checks at run time that the dynamic linker really
//! binds libtet's calls to the replacement, and [`TetGen::tetrahedralize`] refuses to run
//! ([`KernelError::UnsafeToRun`]) when it does not, rather than risk the crash.
//!
//! TetGen also has live `assert()`s: an internal TetGen bug aborts the process and cannot be
//! caught here. (Running TetGen in a child process is left to a later issue.)
//!
//! # Switches
//!
//! The caller's switches are checked against a safe subset (see [`ALLOWED_SWITCHES`]); the
//! backend always adds `p` (the input is a PLC), `z` (zero-based), `Q` (quiet), `J` (no
//! vertex is renumbered, so the input points stay first and in order) and `A` when regions are
//! given. Switches that would read or write files, prompt, print, or change the output layout
//! (`k`, `g`, `v`, `h`, `r`, `i`, `f`, `e`, `n`, `o2`, `B`, `N`, `E`, `F`, ...) are
//! rejected with [`KernelError::InvalidInput`]. Region seeds' `max_volume` needs a bare `a`
//! (TetGen's switch for region limits); a limit without it is an error, not silently ignored.
//!
//! `m` applies [`Plc::point_sizes`] as TetGen's point metric (`tetgenio::pointmtrlist` with
//! `numberofpointmtrs = 1`, no background mesh): TetGen 1.5 splits a tetrahedron whose
//! circumradius exceeds the size at one of its vertices (`checktet4split`), rejects Steiner
//! points inside a vertex's protecting ball of that radius, and gives each new point the size
//! interpolated in the tetrahedron it falls in (`getpointmeshsize`). `m` and point sizes go
//! together: one without the other is an error (TetGen would otherwise read no metric, or
//! silently ignore the sizes).
//!
//! Without `M`, TetGen merges neighbouring facets with the same marker that are coplanar within
//! its angle tolerance (0.1° unless given after `p`); the merged facet is then meshed as one
//! plane and the boundary may leave the input surface slightly. Pass `M` (or distinct markers)
//! to keep every facet exactly.
//!
//! # Output
//!
//! TetGen lists a tetrahedron (p0, p1, p2, p3) with p3 on the side from which (p0, p1, p2)
//! turn counter-clockwise (Shewchuk's `orient3d < 0`): VTK's positive orientation already, so
//! the order is kept (the tests check every volume).
//! Boundary triangles are the subfaces on input facets, each oriented outward from the
//! tetrahedron it bounds; a triangle on an internal facet (two tetrahedra) is oriented outward
//! from the tetrahedron with the smaller region attribute (the first one listed on a tie).

use std::collections::{HashMap, HashSet};
use std::sync::{Mutex, OnceLock};

use glam::DVec3;

use super::ffi_support::{decode_exception, Library};
use super::{KernelResult, Plc, PlcTetrahedralizer, Tetrahedralization};
use crate::error::{KernelError, TetGenFailure};

#[cxx::bridge(namespace = "overmend::tetgen")]
mod ffi {
    /// TetGen's output, flat: 3 coordinates per point, 4 zero-based indices per tetrahedron
    /// (TetGen's order), `attributes_per_tet` values per tetrahedron, 3 indices per boundary
    /// triangle and one marker each.
    struct TetMesh {
        points: Vec<f64>,
        tetrahedra: Vec<i32>,
        attributes_per_tet: i32,
        attributes: Vec<f64>,
        triangles: Vec<i32>,
        triangle_markers: Vec<i32>,
    }

    unsafe extern "C++" {
        include!("overmend/cpp/tetgen_shim.h");

        fn tetrahedralize(
            points: &[f64],
            facet_polygon_counts: &[i32],
            polygon_sizes: &[i32],
            polygon_vertices: &[i32],
            facet_hole_counts: &[i32],
            facet_holes: &[f64],
            facet_markers: &[i32],
            holes: &[f64],
            regions: &[f64],
            point_sizes: &[f64],
            switches: &str,
        ) -> Result<TetMesh>;

        fn terminate_override_in_effect() -> bool;
    }
}

/// TetGen's mangled name for `terminatetetgen(tetgenmesh*, int)`, the symbol we replace.
pub const TERMINATE_SYMBOL: &str = "_Z15terminatetetgenP10tetgenmeshi";

/// The switches accepted from callers, with the parameters TetGen parses after each:
/// `p[angle]`, `q[ratio][/dihedral][/maxdihedral]`, `a[volume]`, `A`, `Y[n][/n]`, `D[1-3]`,
/// `M[0|1][/0|1]`, `X[1]`, `T[tolerance]`, `S[count]`, `O[level][/scheme]`, `x[block size]`,
/// `m` (point sizes, see the module doc), `l`, `L`, and the ones the backend adds anyway
/// (`z`, `Q`, `J`).
pub const ALLOWED_SWITCHES: &str = "pqaAYDMXTSOxmlLzQJ";

/// The TetGen tetrahedralizer. Calls are serialised: TetGen keeps global state (its exact
/// predicates' error bounds).
#[derive(Debug, Clone, Copy, Default)]
pub struct TetGen;

/// True when TetGen's failure path is safe in this process: libtet's calls to
/// `terminatetetgen` are bound to overmend's replacement, which throws without freeing. When
/// false, a TetGen error would crash the process with a double free, so
/// [`TetGen::tetrahedralize`] refuses to run.
pub fn failure_path_is_safe() -> bool {
    static SAFE: OnceLock<bool> = OnceLock::new();
    *SAFE.get_or_init(ffi::terminate_override_in_effect)
}

static TETGEN_LOCK: Mutex<()> = Mutex::new(());

impl PlcTetrahedralizer for TetGen {
    fn tetrahedralize(&self, plc: &Plc, switches: &str) -> KernelResult<Tetrahedralization> {
        let parsed = parse_switches(switches)?;
        let input = flatten(plc)?;
        if plc.regions.iter().any(|r| volume_limit(r.max_volume) > 0.0) && !parsed.region_volumes {
            return Err(KernelError::InvalidInput(
                "a region seed has a max_volume, but switch 'a' without a number (which \
                 applies region volume limits) is not in the switches"
                    .into(),
            ));
        }
        let has_sizes = !plc.point_sizes.is_empty();
        if parsed.metric != has_sizes {
            return Err(KernelError::InvalidInput(if parsed.metric {
                "switch 'm' (point sizes) is given but the PLC has no point sizes".into()
            } else {
                "the PLC has point sizes but switch 'm', which applies them, is not in the \
                 switches"
                    .into()
            }));
        }
        if !failure_path_is_safe() {
            return Err(KernelError::UnsafeToRun(format!(
                "TetGen cannot run safely in this process: libtet's terminatetetgen() is not \
                 replaced by overmend's, so any TetGen error would crash it with a double free \
                 (the executable must export {TERMINATE_SYMBOL}; link it with \
                 -Wl,--export-dynamic-symbol={TERMINATE_SYMBOL})"
            )));
        }
        let mut full = String::with_capacity(switches.len() + 5);
        if !parsed.plc {
            full.push('p');
        }
        full.push_str(switches);
        full.push_str("zQJ");
        if !plc.regions.is_empty() && !parsed.region_attributes {
            full.push('A');
        }

        let out = {
            let _guard = TETGEN_LOCK.lock().unwrap_or_else(|e| e.into_inner());
            ffi::tetrahedralize(
                &input.points,
                &input.facet_polygon_counts,
                &input.polygon_sizes,
                &input.polygon_vertices,
                &input.facet_hole_counts,
                &input.facet_holes,
                &input.facet_markers,
                &input.holes,
                &input.regions,
                &plc.point_sizes,
                &full,
            )
        }
        .map_err(|e| decode_exception(Library::TetGen, "tetrahedralize", &e))?;
        convert(plc, out)
    }
}

/// What the backend needs to know about the caller's switches.
#[derive(Debug, Default)]
struct Switches {
    plc: bool,
    region_attributes: bool,
    /// A bare `a`: region seeds' volume limits apply.
    region_volumes: bool,
    /// `m`: the PLC's point sizes apply.
    metric: bool,
}

fn bad_switch(switches: &str, msg: String) -> KernelError {
    KernelError::InvalidInput(format!("TetGen switches \"{switches}\": {msg}"))
}

/// Checks `switches` against [`ALLOWED_SWITCHES`], consuming each switch's parameters exactly
/// as TetGen 1.5's parser does, so that what TetGen sees is what was checked.
fn parse_switches(switches: &str) -> KernelResult<Switches> {
    let s = switches.as_bytes();
    let mut out = Switches::default();
    let mut i = 0;
    let num_start = |c: Option<&u8>| c.is_some_and(|c| c.is_ascii_digit() || *c == b'.');
    let sep = |c: Option<&u8>| matches!(c, Some(b'/') | Some(b','));
    // TetGen's two number scanners: plain [0-9.]* and the exponent-friendly [0-9.e+-]*.
    let take = |i: &mut usize, exp: bool| -> &str {
        let start = *i;
        while *i < s.len()
            && (s[*i].is_ascii_digit()
                || s[*i] == b'.'
                || (exp && matches!(s[*i], b'e' | b'+' | b'-')))
        {
            *i += 1;
        }
        &switches[start..*i]
    };
    let number = |letter: char, text: &str| -> KernelResult<()> {
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 => Ok(()),
            _ => Err(bad_switch(
                switches,
                format!("'{text}' after '{letter}' is not a positive number"),
            )),
        }
    };
    let integer = |letter: char, text: &str| -> KernelResult<()> {
        text.parse::<u32>().map(|_| ()).map_err(|_| {
            bad_switch(
                switches,
                format!("'{text}' after '{letter}' is not a count"),
            )
        })
    };
    while i < s.len() {
        let c = s[i];
        i += 1;
        match c {
            b'p' => {
                out.plc = true;
                if num_start(s.get(i)) {
                    let t = take(&mut i, false);
                    number('p', t)?;
                }
            }
            b'q' => {
                for k in 0..3 {
                    if k > 0 {
                        if !sep(s.get(i)) {
                            break;
                        }
                        i += 1;
                    }
                    if num_start(s.get(i)) {
                        let t = take(&mut i, false);
                        number('q', t)?;
                    }
                }
            }
            b'a' => {
                if num_start(s.get(i)) {
                    let t = take(&mut i, true);
                    number('a', t)?;
                } else {
                    out.region_volumes = true;
                }
            }
            b'T' => {
                if num_start(s.get(i)) {
                    let t = take(&mut i, true);
                    number('T', t)?;
                }
            }
            b'S' | b'x' => {
                if num_start(s.get(i)) {
                    let t = take(&mut i, true);
                    integer(c as char, t)?;
                }
            }
            b'Y' | b'O' | b'M' => {
                // One digit, then optionally a separator and one digit.
                let (first, second): (&[u8], &[u8]) = match c {
                    b'Y' => (b"0123456789", b"0123456789"),
                    b'O' => (b"0123456789", b"01234567"),
                    _ => (b"01", b"01"),
                };
                if s.get(i).is_some_and(|d| first.contains(d)) {
                    i += 1;
                }
                if sep(s.get(i)) {
                    i += 1;
                    if s.get(i).is_some_and(|d| second.contains(d)) {
                        i += 1;
                    }
                }
            }
            b'D' => {
                if s.get(i).is_some_and(|d| (b'1'..=b'3').contains(d)) {
                    i += 1;
                }
            }
            b'X' => {
                if s.get(i) == Some(&b'1') {
                    i += 1;
                }
            }
            b'A' => out.region_attributes = true,
            b'm' => out.metric = true,
            b'l' | b'L' | b'z' | b'Q' | b'J' => {}
            _ => {
                let what = match c {
                    b'-' if i == 1 => "give the switches without the leading '-'".to_string(),
                    b'k' | b'g' => format!("'{}' writes files", c as char),
                    b'v' => "'v' (Voronoi output) is not supported".into(),
                    b'h' | b'H' | b'?' => format!("'{}' prints help", c as char),
                    b'V' | b'C' => format!("'{}' prints to the terminal", c as char),
                    b'r' | b'i' | b'w' | b's' => format!(
                        "'{}' needs input this backend does not pass (a mesh, extra points, \
                         weights or a parametric surface)",
                        c as char
                    ),
                    b'R' => "'R' (coarsening) may remove points".into(),
                    b'b' => "'b' (point sorting parameters) is not supported".into(),
                    b'f' | b'e' | b'n' | b'o' | b'B' | b'N' | b'E' | b'F' | b'I' | b'c' | b'd' => {
                        format!(
                            "'{}' changes TetGen's output, which this backend fixes",
                            c as char
                        )
                    }
                    c if c.is_ascii_digit() || matches!(c, b'.' | b'/' | b',' | b'+' | b'-') => {
                        format!("'{}' at byte {} belongs to no switch", c as char, i - 1)
                    }
                    // Every byte before this one was ASCII, so a char starts here.
                    _ => format!(
                        "unknown switch '{}'",
                        switches[i - 1..].chars().next().unwrap_or('?')
                    ),
                };
                return Err(bad_switch(
                    switches,
                    format!("{what} (allowed: {ALLOWED_SWITCHES})"),
                ));
            }
        }
    }
    Ok(out)
}

/// The PLC as the bridge's flat arrays.
#[derive(Debug, Default)]
struct FlatPlc {
    points: Vec<f64>,
    facet_polygon_counts: Vec<i32>,
    polygon_sizes: Vec<i32>,
    polygon_vertices: Vec<i32>,
    facet_hole_counts: Vec<i32>,
    facet_holes: Vec<f64>,
    facet_markers: Vec<i32>,
    holes: Vec<f64>,
    regions: Vec<f64>,
}

fn invalid(msg: String) -> KernelError {
    KernelError::InvalidInput(msg)
}

/// TetGen's "no limit" is -1; a non-positive or infinite limit means none.
fn volume_limit(v: f64) -> f64 {
    if v > 0.0 && v.is_finite() {
        v
    } else {
        -1.0
    }
}

fn finite_point(p: DVec3, what: impl FnOnce() -> String) -> KernelResult<()> {
    if p.is_finite() {
        Ok(())
    } else {
        Err(invalid(format!(
            "{} has a non-finite coordinate {p}",
            what()
        )))
    }
}

fn count(n: usize, what: &str) -> KernelResult<i32> {
    i32::try_from(n).map_err(|_| invalid(format!("too many {what} for TetGen ({n})")))
}

/// Validates the PLC (TetGen trusts its input) and flattens it.
/// TetGen 1.5's exactinit() asserts (aborting the process) that the points' bounding box
/// has a positive extent along x, y and z; a coplanar PLC in a tilted plane fails TetGen's own
/// way (an error code). Both are refused here, before the call.
fn flat_check(points: &[DVec3]) -> KernelResult<()> {
    let (lo, hi) = points
        .iter()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    let ext = hi - lo;
    // The points are finite here (checked before), so the extents are numbers.
    if let Some(axis) = (0..3).find(|&k| ext[k] <= 0.0) {
        return Err(invalid(format!(
            "the PLC is flat: every point has {} = {:e}, it encloses no volume",
            ["x", "y", "z"][axis],
            lo[axis]
        )));
    }
    let p0 = points[0];
    let far = |q: &DVec3| (*q - p0).length_squared();
    let p1 = *points
        .iter()
        .max_by(|a, b| far(a).total_cmp(&far(b)))
        .unwrap_or(&p0);
    let line = |q: &DVec3| (*q - p0).cross(p1 - p0).length_squared();
    let p2 = *points
        .iter()
        .max_by(|a, b| line(a).total_cmp(&line(b)))
        .unwrap_or(&p0);
    let coplanar = points
        .iter()
        .all(|&q| robust::orient3d(coord(p0), coord(p1), coord(p2), coord(q)) == 0.0);
    if coplanar {
        return Err(invalid(
            "the PLC is flat: all its points lie in one plane, it encloses no volume".into(),
        ));
    }
    Ok(())
}

fn coord(p: DVec3) -> robust::Coord3D<f64> {
    robust::Coord3D {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

fn flatten(plc: &Plc) -> KernelResult<FlatPlc> {
    let n = plc.points.len();
    count(n, "points")?;
    if n < 4 {
        return Err(invalid(format!(
            "a PLC needs at least 4 points, this one has {n}"
        )));
    }
    if plc.facets.is_empty() {
        return Err(invalid("the PLC has no facets".into()));
    }
    count(plc.facets.len(), "facets")?;
    let mut f = FlatPlc::default();
    f.points.reserve(3 * n);
    for (i, p) in plc.points.iter().enumerate() {
        finite_point(*p, || format!("point {i}"))?;
        f.points.extend_from_slice(&p.to_array());
    }
    for (fi, facet) in plc.facets.iter().enumerate() {
        if facet.polygons.is_empty() {
            return Err(invalid(format!("facet {fi} has no polygon")));
        }
        f.facet_polygon_counts
            .push(count(facet.polygons.len(), "polygons in a facet")?);
        for (pi, polygon) in facet.polygons.iter().enumerate() {
            if polygon.is_empty() {
                return Err(invalid(format!("polygon {pi} of facet {fi} is empty")));
            }
            f.polygon_sizes
                .push(count(polygon.len(), "vertices in a polygon")?);
            for &v in polygon {
                if v as usize >= n {
                    return Err(invalid(format!(
                        "polygon {pi} of facet {fi} refers to point {v}, but there are {n} points"
                    )));
                }
                f.polygon_vertices.push(v as i32);
            }
        }
        f.facet_hole_counts
            .push(count(facet.holes.len(), "holes in a facet")?);
        for (hi, h) in facet.holes.iter().enumerate() {
            finite_point(*h, || format!("hole {hi} of facet {fi}"))?;
            f.facet_holes.extend_from_slice(&h.to_array());
        }
        f.facet_markers.push(facet.marker);
    }
    count(f.polygon_sizes.len(), "polygons")?;
    count(f.polygon_vertices.len(), "polygon vertices")?;
    count(plc.holes.len(), "holes")?;
    for (hi, h) in plc.holes.iter().enumerate() {
        finite_point(*h, || format!("hole {hi}"))?;
        f.holes.extend_from_slice(&h.to_array());
    }
    count(plc.regions.len(), "regions")?;
    for (ri, r) in plc.regions.iter().enumerate() {
        finite_point(r.point, || format!("region seed {ri}"))?;
        if !r.attribute.is_finite() || r.max_volume.is_nan() {
            return Err(invalid(format!(
                "region seed {ri} has attribute {} and max_volume {}; the attribute must be \
                 finite and the volume a number",
                r.attribute, r.max_volume
            )));
        }
        f.regions.extend_from_slice(&r.point.to_array());
        f.regions
            .extend_from_slice(&[r.attribute, volume_limit(r.max_volume)]);
    }
    if !plc.point_sizes.is_empty() {
        if plc.point_sizes.len() != n {
            return Err(invalid(format!(
                "{} point sizes for {n} points",
                plc.point_sizes.len()
            )));
        }
        if let Some(i) = plc
            .point_sizes
            .iter()
            .position(|h| !(h.is_finite() && *h > 0.0))
        {
            return Err(invalid(format!(
                "point {i} has size {}; sizes must be positive and finite",
                plc.point_sizes[i]
            )));
        }
    }
    // After the finite checks: NaN would read as a zero extent.
    flat_check(&plc.points)?;
    Ok(f)
}

/// Checks TetGen's output, reorients it and reshapes it.
fn convert(plc: &Plc, out: ffi::TetMesh) -> KernelResult<Tetrahedralization> {
    // Not the caller's fault: TetGen returned something this backend does not expect.
    let broken = |_what: String| KernelError::TetGen(TetGenFailure::InternalError);
    let np = out.points.len() / 3;
    let points: Vec<DVec3> = out
        .points
        .chunks_exact(3)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect();
    // With `J` no vertex is jettisoned, so the input points come back first and unchanged.
    if np < plc.points.len() || points[..plc.points.len()] != plc.points[..] {
        return Err(broken(
            "TetGen did not return the input points first and in order".into(),
        ));
    }
    let index = |v: i32| -> KernelResult<u32> {
        if v >= 0 && (v as usize) < np {
            Ok(v as u32)
        } else {
            Err(broken(format!("TetGen returned point index {v} of {np}")))
        }
    };

    let mut tetrahedra = Vec::with_capacity(out.tetrahedra.len() / 4);
    for t in out.tetrahedra.chunks_exact(4) {
        tetrahedra.push([index(t[0])?, index(t[1])?, index(t[2])?, index(t[3])?]);
    }
    let na = usize::try_from(out.attributes_per_tet).unwrap_or(0);
    let attributes: Vec<f64> = if na == 0 {
        Vec::new()
    } else {
        // The region attribute is the last one TetGen lists.
        out.attributes.chunks_exact(na).map(|a| a[na - 1]).collect()
    };
    if !attributes.is_empty() && attributes.len() != tetrahedra.len() {
        return Err(broken(
            "TetGen returned too few tetrahedron attributes".into(),
        ));
    }

    let nb = out.triangles.len() / 3;
    if out.triangle_markers.len() != nb {
        return Err(broken("TetGen returned no boundary markers".into()));
    }
    // Each face of each tetrahedron, oriented outward, keyed by its sorted vertices.
    let mut outward: HashMap<[u32; 3], ([u32; 3], usize)> = HashMap::with_capacity(2 * nb);
    let mut needed: HashSet<[u32; 3]> = HashSet::with_capacity(nb);
    for t in out.triangles.chunks_exact(3) {
        needed.insert(sorted([index(t[0])?, index(t[1])?, index(t[2])?]));
    }
    let attr = |t: usize| attributes.get(t).copied().unwrap_or(0.0);
    for (ti, t) in tetrahedra.iter().enumerate() {
        let [a, b, c, d] = *t;
        for face in [[a, c, b], [a, b, d], [b, c, d], [a, d, c]] {
            let key = sorted(face);
            if !needed.contains(&key) {
                continue;
            }
            match outward.get(&key) {
                Some(&(_, other)) if attr(other) <= attr(ti) => {}
                _ => {
                    outward.insert(key, (face, ti));
                }
            }
        }
    }
    let mut boundary_triangles = Vec::with_capacity(nb);
    for t in out.triangles.chunks_exact(3) {
        let key = sorted([t[0] as u32, t[1] as u32, t[2] as u32]);
        match outward.get(&key) {
            Some(&(face, _)) => boundary_triangles.push(face),
            None => {
                return Err(broken(format!(
                    "TetGen's boundary triangle {key:?} bounds no tetrahedron"
                )))
            }
        }
    }
    Ok(Tetrahedralization {
        points,
        tetrahedra,
        attributes,
        boundary_triangles,
        boundary_markers: out.triangle_markers,
    })
}

fn sorted(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

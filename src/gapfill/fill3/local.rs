//! The local refill of a 3D gap after the clean-up gave way ([`super::refill_gap3`]). Removing
//! a few kept cells changes the hull only around them, so the previous fill is kept
//! everywhere else and TetGen meshes only a cavity: the previous fill's tetrahedra at a point
//! of a hull face that appeared or vanished, at the apex of a pyramid that goes or is erected
//! anew (a vertex of its quad changed), or at a vertex of one of its slivers, and
//! [`CAVITY_RINGS`] vertex rings more, with the removed cells' volume. The cavity's boundary is the hull triangles no kept
//! tetrahedron stands on and the kept tetrahedra's faces off the hull; TetGen keeps them
//! (`Y`), so the refill stays conformal with the kept fill, and only the cavity's new points
//! are smoothed (a kept point's other tetrahedra are not judged again). The statistics and
//! the sliver diagnosis are made over the whole fill, as for a full fill.
//!
//! Any failure (a pyramid that would have to move a kept apex, TetGen's error, a boundary or
//! volume check) is an error the caller answers with a full fill.

use super::*;

/// Vertex rings of the previous fill's tetrahedra around the change that the local refill
/// meshes anew: room for TetGen's grading and for the smoothing.
const CAVITY_RINGS: usize = 2;

fn unsupported(what: &str) -> Error {
    Error::Unsupported(format!("3D local refill: {what}"))
}

/// Outward faces of a positive tetrahedron.
fn tet_faces([a, b, c, d]: [u32; 4]) -> [[u32; 3]; 4] {
    [[a, c, b], [a, b, d], [b, c, d], [a, d, c]]
}

fn sorted3(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

pub(super) fn refill(
    prev: &GapFill3,
    topo: [&Topo3; 2],
    keeps: [&[bool]; 2],
    opts: &Fill3Options,
    backend: Backend,
    shared: Option<&SharedFill3>,
) -> Result<GapFill3> {
    let (hull, boundary_faces) = build_hull(topo, keeps, opts, shared)?;
    let meshes = [topo[0].mesh(), topo[1].mesh()];
    let h = HullPlc::new(&hull, combined_coord(meshes));
    let (nh, nq) = (h.nh(), h.quads.len());
    let np = nh + nq;

    // 1. What changed: the points of the hull faces only one of the two hulls has (the same
    //    nodes in the same order, bounding the same kept cell).
    let total = meshes[0].points.len() + meshes[1].points.len();
    let mut old_face: FastMap<FaceKey, u32> = FastMap::default();
    for (f, face) in prev.hull.iter().enumerate() {
        if old_face.insert(face_key(&face.nodes), f as u32).is_some() {
            return Err(unsupported("a hull face repeats"));
        }
    }
    let mut changed = vec![false; total];
    let mut new_of_old = vec![u32::MAX; prev.hull.len()];
    for (f, face) in hull.iter().enumerate() {
        match old_face.get(&face_key(&face.nodes)) {
            Some(&o) if prev.hull[o as usize] == *face && new_of_old[o as usize] == u32::MAX => {
                new_of_old[o as usize] = f as u32;
            }
            _ => face.nodes.iter().for_each(|&g| changed[g as usize] = true),
        }
    }
    for (o, face) in prev.hull.iter().enumerate() {
        if new_of_old[o] == u32::MAX {
            face.nodes.iter().for_each(|&g| changed[g as usize] = true);
        }
    }

    // 2. The cavity.
    let (onh, on) = (prev.global.len(), prev.points.len());
    let mut seed = vec![false; on];
    for (i, &g) in prev.global.iter().enumerate() {
        seed[i] = changed[g as usize];
    }
    if !seed.iter().any(|&s| s) {
        return Err(unsupported("the hull did not change"));
    }
    let mut quad_of_face = vec![u32::MAX; hull.len()];
    for (k, &f) in h.quads.iter().enumerate() {
        quad_of_face[f] = k as u32;
    }
    // New pyramid k → the previous pyramid it keeps as it was.
    let mut kept_pyramid = vec![u32::MAX; nq];
    for (ok, &of) in prev.quads.iter().enumerate() {
        let nf = new_of_old[of];
        let stays = nf != u32::MAX && !prev.hull[of].nodes.iter().any(|&g| changed[g as usize]);
        if stays {
            kept_pyramid[quad_of_face[nf as usize] as usize] = ok as u32;
        } else {
            seed[onh + ok] = true;
        }
    }
    let mut start = vec![0u32; on + 1];
    for t in &prev.tets {
        for &v in t {
            start[v as usize + 1] += 1;
        }
    }
    for i in 0..on {
        start[i + 1] += start[i];
    }
    let mut fill_at = start.clone();
    let mut star = vec![0u32; 4 * prev.tets.len()];
    for (i, t) in prev.tets.iter().enumerate() {
        for &v in t {
            star[fill_at[v as usize] as usize] = i as u32;
            fill_at[v as usize] += 1;
        }
    }
    let star_of = |v: u32| &star[start[v as usize] as usize..start[v as usize + 1] as usize];
    // The previous fill's slivers are meshed anew too: the cells that gave way were picked
    // for them, and a sliver the kept fill held would stay whatever gave way.
    for &t in &prev.sliver_tets {
        for &v in &prev.tets[t as usize] {
            seed[v as usize] = true;
        }
    }
    let mut in_cavity = vec![false; prev.tets.len()];
    let mut seen = seed.clone();
    let mut ring: Vec<u32> = (0..on as u32).filter(|&v| seed[v as usize]).collect();
    for r in 0..=CAVITY_RINGS {
        let mut next = Vec::new();
        for &v in &ring {
            for &t in star_of(v) {
                if std::mem::replace(&mut in_cavity[t as usize], true) || r == CAVITY_RINGS {
                    continue;
                }
                for &w in &prev.tets[t as usize] {
                    if !std::mem::replace(&mut seen[w as usize], true) {
                        next.push(w);
                    }
                }
            }
        }
        ring = next;
    }

    // 3. The new numbering: hull points, apexes, then the kept tetrahedra's Steiner points.
    let onp = onh + prev.pyramids.len();
    let mut map = vec![u32::MAX; on];
    for (i, &g) in prev.global.iter().enumerate() {
        if let Some(&l) = h.local.get(&g) {
            map[i] = l;
        }
    }
    let mut all_pts = h.pts.clone();
    all_pts.resize(np, DVec3::ZERO);
    let mut heights: Vec<f64> = h
        .quad_geom
        .iter()
        .map(|g| opts.pyramid_height * g.2)
        .collect();
    let mut records = vec![PyramidRecord::default(); nq];
    let mut free = vec![true; nq];
    for (k, &ok) in kept_pyramid.iter().enumerate() {
        if ok != u32::MAX {
            let ok = ok as usize;
            map[onh + ok] = (nh + k) as u32;
            all_pts[nh + k] = prev.points[onh + ok];
            heights[k] = prev.heights[ok];
            records[k] = prev.records[ok];
            free[k] = false;
        }
    }
    let mut steiner: Vec<DVec3> = Vec::new();
    let mut kept: Vec<[u32; 4]> = Vec::new();
    for (t, tet) in prev.tets.iter().enumerate() {
        if in_cavity[t] {
            continue;
        }
        let mut out = [0u32; 4];
        for (o, &v) in out.iter_mut().zip(tet) {
            let v = v as usize;
            if map[v] == u32::MAX {
                if v < onp {
                    return Err(unsupported("a kept tetrahedron on a changed point"));
                }
                map[v] = (np + steiner.len()) as u32;
                steiner.push(prev.points[v]);
            }
            *o = map[v];
        }
        kept.push(out);
    }

    // 4. Pyramids: the kept ones as they were, the others erected and lowered as in a full
    //    fill, against the kept tetrahedra's points too. A kept apex the new points crowd
    //    would have to be lowered, which the kept fill cannot follow.
    lower_pyramids(
        &h,
        &mut heights,
        &free,
        &mut all_pts,
        &steiner,
        opts,
        &mut records,
    )?;
    {
        let new_pts: Vec<DVec3> = (0..nh)
            .filter(|&i| changed[h.global[i] as usize])
            .map(|i| all_pts[i])
            .chain((0..nq).filter(|&k| free[k]).map(|k| all_pts[nh + k]))
            .collect();
        let grid = PointGrid::new(&new_pts, h.cell_size);
        // A kept quad's vertices did not change, so none of them is among the new points.
        for k in (0..nq).filter(|&k| !free[k]) {
            if grid.any_within(&new_pts, all_pts[nh + k], heights[k] * 0.999, &[]) {
                return Err(unsupported("a new point crowds a kept pyramid's apex"));
            }
        }
    }
    let mut fill_pts = all_pts.clone();
    fill_pts.extend_from_slice(&steiner);

    // 5. The cavity's boundary, each face oriented into the cavity: the hull triangles no
    //    kept tetrahedron stands on, and the kept tetrahedra's faces off the hull.
    let mut kept_faces: FastMap<[u32; 3], u32> = FastMap::default();
    for &t in &kept {
        for f in tet_faces(t) {
            *kept_faces.entry(sorted3(f)).or_default() += 1;
        }
    }
    let mut on_hull: FastMap<[u32; 3], ()> = FastMap::default();
    let mut cav_tris: Vec<[u32; 3]> = Vec::new();
    for tri in &h.tris {
        let key = sorted3(*tri);
        on_hull.insert(key, ());
        match kept_faces.get(&key) {
            None => cav_tris.push(*tri),
            Some(1) => {}
            Some(_) => return Err(unsupported("a hull triangle inside the kept fill")),
        }
    }
    for &t in &kept {
        for f in tet_faces(t) {
            let key = sorted3(f);
            if kept_faces[&key] == 1 && !on_hull.contains_key(&key) {
                cav_tris.push(f);
            }
        }
    }
    if cav_tris.is_empty() {
        return Err(unsupported("an empty cavity"));
    }

    // 6. The cavity's PLC: its boundary's points in order of appearance, sized as the full
    //    fill sizes the hull's (a kept Steiner point by its boundary edges), graded.
    let mut plc_of = vec![u32::MAX; fill_pts.len()];
    let mut plc_idx: Vec<u32> = Vec::new();
    let plc_tris: Vec<[u32; 3]> = cav_tris
        .iter()
        .map(|tri| {
            tri.map(|v| {
                let slot = &mut plc_of[v as usize];
                if *slot == u32::MAX {
                    *slot = plc_idx.len() as u32;
                    plc_idx.push(v);
                }
                *slot
            })
        })
        .collect();
    let plc_pts: Vec<DVec3> = plc_idx.iter().map(|&v| fill_pts[v as usize]).collect();
    let hull_sizes = plc_sizes(&all_pts, &h.tri_edges, opts.grading);
    let cav_edges = edge_triangles(&plc_tris);
    let mut edges: Vec<(u32, u32)> = cav_edges.keys().copied().collect();
    edges.sort_unstable();
    let mut sizes: Vec<f64> = plc_idx
        .iter()
        .map(|&v| hull_sizes.get(v as usize).copied().unwrap_or(0.0))
        .collect();
    let mut counts = vec![0usize; plc_idx.len()];
    for &(a, b) in &edges {
        let l = (plc_pts[a as usize] - plc_pts[b as usize]).length();
        for v in [a, b] {
            if plc_idx[v as usize] as usize >= np {
                sizes[v as usize] += l;
                counts[v as usize] += 1;
            }
        }
    }
    for (v, s) in sizes.iter_mut().enumerate() {
        if plc_idx[v] as usize >= np {
            *s /= counts[v].max(1) as f64;
        }
    }
    grade_sizes(&mut sizes, &plc_pts, &edges, opts.grading);
    // One gap seed per connected piece of the boundary, off its largest triangle.
    let comp = components(&plc_tris, &cav_edges);
    let ncomp = comp.iter().copied().max().map_or(0, |c| c + 1);
    let mut largest: Vec<Option<(f64, usize)>> = vec![None; ncomp];
    for (t, tri) in plc_tris.iter().enumerate() {
        let [a, b, c] = tri.map(|v| plc_pts[v as usize]);
        let area = (b - a).cross(c - a).length();
        let l = &mut largest[comp[t]];
        if l.map_or(true, |(best, _)| area > best) {
            *l = Some((area, t));
        }
    }
    let regions = largest
        .iter()
        .flatten()
        .map(|&(_, t)| gap_seed(&plc_pts, &plc_tris[t]))
        .collect();
    let plc = Plc {
        points: plc_pts,
        facets: triangle_facets(&plc_tris),
        holes: Vec::new(),
        regions,
        point_sizes: sizes,
    };
    let (out_points, cav_local) = tetrahedralize_gap(&plc, opts, backend)?;
    check_fill_boundary(&cav_local, &plc_tris, &out_points)?;
    // The cavity's tetrahedra fill its boundary's volume (a boundary that crossed itself
    // would not be filled so).
    let origin = plc.points[0];
    let enclosed: f64 = plc_tris
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| plc.points[v as usize] - origin);
            -a.dot(b.cross(c)) / 6.0
        })
        .sum();
    let filled: f64 = cav_local
        .iter()
        .map(|t| {
            let [a, b, c, d] = t.map(|v| out_points[v as usize]);
            (b - a).dot((c - a).cross(d - a)) / 6.0
        })
        .sum();
    if !(filled > 0.0 && (filled - enclosed).abs() <= 1e-9 * filled) {
        return Err(unsupported("the cavity's tetrahedra do not fill it"));
    }

    // 7. The cavity's tetrahedra in the fill's numbering; only its new points move.
    let base = fill_pts.len() as u32;
    let nplc = plc_idx.len();
    fill_pts.extend_from_slice(&out_points[nplc..]);
    let to_fill = |v: u32| -> u32 {
        if (v as usize) < nplc {
            plc_idx[v as usize]
        } else {
            base + (v - nplc as u32)
        }
    };
    let mut cav_tets: Vec<[u32; 4]> = cav_local.iter().map(|t| t.map(to_fill)).collect();
    let pyramids: Vec<[u32; 5]> = (0..nq).map(|k| h.pyramid_nodes(k)).collect();
    let movable: Vec<bool> = (0..fill_pts.len())
        .map(|v| v >= base as usize || (v >= nh && v < np && free[v - nh]))
        .collect();
    let mut stats = initial_stats(&hull, boundary_faces, opts);
    stats.smoothed_points = smooth_free_points(
        &mut fill_pts,
        &cav_tets,
        &pyramids,
        nh,
        &movable,
        opts.sliver_target_deg + SMOOTH_MARGIN_DEG,
    );
    let boundary_edges: FastMap<(u32, u32), ()> = cav_tris
        .iter()
        .flat_map(|t| (0..3).map(move |i| (edge_key(t[i], t[(i + 1) % 3]), ())))
        .collect();
    stats.split_edges = split_sliver_edges(
        &mut fill_pts,
        &mut cav_tets,
        &|e| boundary_edges.contains_key(&e) || h.tri_edges.contains_key(&e),
        opts.sliver_target_deg,
    );
    thesis_split_measure(&hull, &meshes, &mut stats);
    stats.local_refills = 1;
    stats.refilled_tetrahedra = cav_tets.len();
    let mut fill_tets = kept;
    fill_tets.extend_from_slice(&cav_tets);
    // The cavity's checks and the kept fill's faces make the whole fill's boundary the hull;
    // checked whole where it costs nothing that matters.
    debug_assert!(check_fill_boundary(&fill_tets, &h.tris, &fill_pts).is_ok());
    let r = finish_fill(h, hull, fill_pts, fill_tets, heights, records, opts, stats);
    Ok(r)
}

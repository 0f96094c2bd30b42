"""The 30P30N meshes of scripts/validate-solver.sh (issue 12), imported by validate_solver.py.

Components: the bundled fixtures' recipe (tests/fixtures/30p30n/elements/make_geo.py) with
every length divided by R**level: wall points (each stretch between two sharp corners
resampled on a smooth curve through the .dat points, so the corners and the clustering stay), first
boundary-layer height (layers added so that the layer keeps at least its thickness),
fringe-circle and background sizes. Level 0 is the bundled fixtures' recipe exactly.

Single-domain mesh: gmsh 4.8.4 cannot put the three boundary layers into one surface (one
BoundaryLayer field over the three walls folds cells at the main and flap trailing-edge fans;
three fields fail with "Edge not recovered"), so the single mesh takes each component's
boundary layer as gmsh made it (its quads and the fan and corner triangles on the wall; the
slat turned as case.toml turns it) and gmsh meshes the rest of the disc with triangles,
sized as the overmend merge of the same components is (merged_sizes): the two meshes of a
level have the same resolution, so their forces differ by how they are built. The single mesh thus has the components'
wall spacing and boundary layer by construction, as the NACA0012 single mesh has.
"""
import json
import math
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
FIXTURE = os.path.join(ROOT, "tests", "fixtures", "30p30n")
R = math.sqrt(2.0)
ELEMENTS = ("slat", "main", "flap")
# Stowed chord (metres, as the .dat coordinates), the forces' reference length.
CHORD = 0.5588


def make_geo():
    sys.path.insert(0, os.path.join(FIXTURE, "elements"))
    import make_geo as mg
    return mg


def slat_motion():
    """The slat's (angle in degrees, pivot) from the bundled case.toml."""
    text = open(os.path.join(FIXTURE, "case.toml")).read()
    block = text[text.index('name = "slat"'):]
    line = [l for l in block.splitlines() if l.startswith("motion")][0]
    angle = float(line.split("angle =")[1].split(",")[0])
    pivot = [float(v) for v in line.split("[")[1].split("]")[0].split(",")]
    return angle, pivot


def turn(points, angle_deg, pivot):
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    px, py = pivot
    return [(px + c * (x - px) - s * (y - py), py + s * (x - px) + c * (y - py))
            for x, y in points]


def catmull_rom(p0, p1, p2, p3, t):
    """The centripetal Catmull-Rom curve through p1 (t = 0) and p2 (t = 1)."""
    def knot(k, a, b):
        return k + max(math.dist(a, b), 1e-300) ** 0.5

    t0 = 0.0
    t1 = knot(t0, p0, p1)
    t2 = knot(t1, p1, p2)
    t3 = knot(t2, p2, p3)
    u = t1 + t * (t2 - t1)

    def lerp(a, b, ta, tb):
        w = (u - ta) / (tb - ta)
        return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]))

    a1, a2, a3 = lerp(p0, p1, t0, t1), lerp(p1, p2, t1, t2), lerp(p2, p3, t2, t3)
    b1, b2 = lerp(a1, a2, t0, t2), lerp(a2, a3, t1, t3)
    return lerp(b1, b2, t1, t2)


def resample(pts, turns, factor, corner_deg):
    """`factor` times the points of the closed polyline `pts`: each stretch between two
    corners (|turn| > corner_deg) gets round(factor * its segments) segments at even steps
    of the old point index (the old clustering is kept), on a centripetal Catmull-Rom curve
    through the old points. (Points on the old segments would be collinear with their
    neighbours, on which gmsh 4.8.4's boundary layer segfaults.) factor 1: `pts` itself."""
    if factor == 1:
        return list(pts)
    n = len(pts)
    corners = [i for i in range(n) if abs(turns[i]) > corner_deg] or [0]
    out = []
    for k, c0 in enumerate(corners):
        c1 = corners[(k + 1) % len(corners)]
        m = (c1 - c0) % n or n
        run = [pts[(c0 + i) % n] for i in range(m + 1)]
        # Beyond a corner the curve continues straight (the stretch ends there).
        ext = [(2 * run[0][0] - run[1][0], 2 * run[0][1] - run[1][1])] + run + [
            (2 * run[-1][0] - run[-2][0], 2 * run[-1][1] - run[-2][1])]
        new = max(1, int(round(m * factor)))
        for j in range(new):
            s = j * m / new
            i, t = int(math.floor(s)), s - math.floor(s)
            out.append(run[i] if t == 0 else catmull_rom(ext[i], ext[i + 1], ext[i + 2],
                                                        ext[i + 3], t))
    return out


def params(level):
    mg = make_geo()
    f = R ** level
    els = {}
    for name, p in mg.ELEMENTS.items():
        q = dict(p)
        thick = p["h1"] * (p["ratio"] ** p["layers"] - 1) / (p["ratio"] - 1)
        q["h1"] = p["h1"] / f
        q["lc"] = p["lc"] / f
        layers = p["layers"]
        while q["h1"] * (q["ratio"] ** layers - 1) / (q["ratio"] - 1) * 1.0001 < thick:
            layers += 1
        q["layers"] = layers
        els[name] = q
    box = dict(mg.BOX)
    box["size"] = mg.BOX["size"] / f
    box["far"] = mg.BOX["far"] / f
    return mg, els, box


def gmsh(geo_path):
    """gmsh -2 on geo_path: True when it wrote the mesh (gmsh 4.8.4's boundary layer
    fails on some inputs with "Edge not recovered" or a segmentation fault)."""
    msh = geo_path[:-4] + ".msh"
    with open(geo_path[:-4] + ".log", "w") as log:
        rc = subprocess.run(["gmsh", "-2", "-format", "msh22", geo_path, "-o", msh],
                            stdout=log, stderr=subprocess.STDOUT).returncode
    return rc == 0 and os.path.exists(msh)


# Tried in turn until gmsh meshes an element: (fan elements, factor on the wall points).
# Level 0 (the fixtures' recipe) takes the first; gmsh 4.8.4's boundary layer fails on
# some finer walls for one fan count or one point count and not for its neighbours.
VARIANTS = [(5, 1.0), (4, 1.0), (6, 1.0), (5, 1.03), (4, 1.03), (5, 0.97), (4, 0.97)]


def geo(level, out_dir):
    """The components' .geo and .msh of one level, the single-domain single.msh, and
    case.toml, in out_dir."""
    mg, els, box = params(level)
    read_loop = mg.read_loop
    # make_geo's background() reads the module's BOX; params() scales from it, so it must
    # be the fixtures' again afterwards.
    fixture_box, mg.BOX = mg.BOX, box
    with open(os.path.join(out_dir, "30p30n_background.geo"), "w") as f:
        f.write(mg.background())
    mg.BOX = fixture_box
    if not gmsh(os.path.join(out_dir, "30p30n_background.geo")):
        raise SystemExit("validate_30p30n.py: gmsh failed on the background (level %d)" % level)
    used = {}
    for name in ELEMENTS:
        path = os.path.join(out_dir, "30p30n_%s.geo" % name)
        for fans, more in VARIANTS:
            pts = read_loop(name)
            pts = resample(pts, mg.turns(pts), R ** level * more, mg.FAN_TURN_DEG)
            mg.read_loop = lambda _name, pts=pts: pts
            text = mg.nearbody(name, els[name]).replace(
                "Mesh.BoundaryLayerFanElements = 5;", "Mesh.BoundaryLayerFanElements = %d;" % fans)
            mg.read_loop = read_loop
            with open(path, "w") as f:
                f.write(text)
            if gmsh(path):
                break
        else:
            raise SystemExit("validate_30p30n.py: gmsh failed on the %s at level %d with every "
                             "variant of VARIANTS" % (name, level))
        used[name] = dict(wall_points=len(pts), fan_elements=fans, first_height=els[name]["h1"],
                          layers=els[name]["layers"], fringe_size=els[name]["lc"])
        print("30p30n L%d %s: %d wall points, first height %.3g, %d layers, fringe size %.3g, "
              "%d fan elements" % (level, name, len(pts), els[name]["h1"], els[name]["layers"],
                                   els[name]["lc"], fans))
    case = open(os.path.join(FIXTURE, "case.toml")).read()
    with open(os.path.join(out_dir, "case.toml"), "w") as f:
        f.write(case.replace("elements/", ""))
    with open(os.path.join(out_dir, "level.json"), "w") as f:
        json.dump({"case": "30p30n", "level": level, "elements": used}, f, indent=1)
    single(out_dir)


def read_msh22(path):
    lines = open(path).read().split("\n")
    i = lines.index("$Nodes")
    nodes = {}
    for l in lines[i + 2:i + 2 + int(lines[i + 1])]:
        a = l.split()
        nodes[int(a[0])] = (float(a[1]), float(a[2]))
    i = lines.index("$Elements")
    elements = []
    for l in lines[i + 2:i + 2 + int(lines[i + 1])]:
        a = [int(v) for v in l.split()]
        elements.append((a[1], a[3], a[3 + a[2]:]))
    names = {}
    if "$PhysicalNames" in lines:
        i = lines.index("$PhysicalNames")
        for l in lines[i + 2:i + 2 + int(lines[i + 1])]:
            a = l.split(None, 2)
            names[a[2].strip('"')] = int(a[1])
    return nodes, elements, names


def enclosed(cells, fringe):
    """The cells of `cells` in edge-connected groups with no vertex in `fringe`."""
    by_edge = {}
    for i, v in enumerate(cells):
        for k in range(len(v)):
            by_edge.setdefault((min(v[k], v[k - 1]), max(v[k], v[k - 1])), []).append(i)
    seen = [False] * len(cells)
    out = []
    for i0 in range(len(cells)):
        if seen[i0]:
            continue
        group, stack, seen[i0] = [], [i0], True
        while stack:
            i = stack.pop()
            group.append(i)
            v = cells[i]
            for k in range(len(v)):
                for j in by_edge[(min(v[k], v[k - 1]), max(v[k], v[k - 1]))]:
                    if not seen[j]:
                        seen[j] = True
                        stack.append(j)
        if not any(x in fringe for i in group for x in cells[i]):
            out += [cells[i] for i in group]
    return out


def boundary_layer(path, motion=None):
    """A component's boundary layer: its quads, the cells with a wall vertex (fan and
    corner triangles) and the triangles on its outer edge. Returns (points, cells, wall
    edges, outer loop as point indices)."""
    nodes, elements, names = read_msh22(path)
    wall_tag = names["wall"]
    wall_edges = [tuple(v) for t, tag, v in elements if t == 1 and tag == wall_tag]
    on_wall = {v for e in wall_edges for v in e}
    walls = {(min(e), max(e)) for e in wall_edges}

    def outer_edges(cells):
        count = {}
        for c in cells:
            for k in range(len(c)):
                e = (c[k], c[(k + 1) % len(c)])
                key = (min(e), max(e))
                count[key] = count.get(key, []) + [e]
        return [es[0] for key, es in count.items() if len(es) == 1 and key not in walls]

    cells = [v for t, _, v in elements if (t == 3) or (t == 2 and any(x in on_wall for x in v))]
    # Plus the triangles on the layer's outer edge: gmsh puts a fan's outer nodes on one
    # straight line, along which a fill mesher makes flat triangles (checkMesh: open cells).
    edge = {(min(e), max(e)) for e in outer_edges(cells)}
    taken = {tuple(c) for c in cells}
    cells += [v for t, _, v in elements if t == 2 and tuple(v) not in taken and any(
        (min(v[k], v[k - 1]), max(v[k], v[k - 1])) in edge for k in range(3))]
    # Where the edge touches itself at a node, the triangles around that node too, and the
    # cells left out that this encloses (only those that reach the fringe stay out).
    triangles = [v for t, _, v in elements if t == 2]
    fringe = {x for t, tag, v in elements if t == 1 and tag != wall_tag for x in v}
    for _ in range(10):
        starts = {}
        for a, _b in outer_edges(cells):
            starts[a] = starts.get(a, 0) + 1
        pinched = {a for a, n in starts.items() if n > 1}
        if not pinched:
            break
        taken = {tuple(c) for c in cells}
        cells += [v for v in triangles if tuple(v) not in taken and pinched & set(v)]
        taken = {tuple(c) for c in cells}
        cells += enclosed([v for v in triangles if tuple(v) not in taken], fringe)
    outer = outer_edges(cells)
    nxt = {}
    for a, b in outer:
        if a in nxt:
            raise SystemExit("%s: the boundary layer's outer edge touches itself at node %d"
                             % (path, a))
        nxt[a] = b
    start = min(nxt)
    ring, v = [start], nxt[start]
    while v != start:
        ring.append(v)
        v = nxt[v]
    if len(ring) != len(outer):
        raise SystemExit("%s: the boundary layer's outer edge is %d loops, not one"
                         % (path, 1 + len(outer) - len(ring)))
    pts = dict(nodes)
    if motion:
        ids = sorted(pts)
        moved = turn([pts[i] for i in ids], *motion)
        pts = dict(zip(ids, moved))
    return pts, cells, wall_edges, ring


def merged_sizes(geo_dir):
    """sizes.pos in geo_dir: the overmend merge of the level's case.toml as a gmsh view of
    target edge lengths on its triangles (at each node the mean length of the triangle edges
    there; the layers' quads carry no size: the single mesh keeps the layers as they are).
    The binary is $OVERMEND, else the release build."""
    exe = os.environ.get("OVERMEND") or os.path.join(ROOT, "target", "release", "overmend")
    su2 = os.path.join(geo_dir, "sizes_merged.su2")
    rc = subprocess.run([exe, "merge", "--case", os.path.join(geo_dir, "case.toml"), "-o", su2,
                         "--quiet"]).returncode
    if rc != 0:
        raise SystemExit("validate_30p30n.py: %s merge of %s/case.toml failed (%d)"
                         % (exe, geo_dir, rc))
    lines = open(su2).read().split("\n")
    find = lambda key: next(i for i, l in enumerate(lines) if l.startswith(key))
    i = find("NELEM=")
    tris = [tuple(map(int, l.split()[1:4])) for l in lines[i + 1:i + 1 + int(lines[i].split()[1])]
            if l.split()[0] == "5"]
    i = find("NPOIN=")
    xy = [tuple(map(float, l.split()[:2])) for l in lines[i + 1:i + 1 + int(lines[i].split()[1])]]
    total = [0.0] * len(xy)
    count = [0] * len(xy)
    for t in tris:
        for k in range(3):
            a, b = t[k], t[k - 1]
            d = math.dist(xy[a], xy[b])
            for v in (a, b):
                total[v] += d
                count[v] += 1
    size = [total[v] / count[v] if count[v] else 0.0 for v in range(len(xy))]
    path = os.path.join(geo_dir, "sizes.pos")
    with open(path, "w") as f:
        f.write('View "merged mesh sizes" {\n')
        for a, b, c in tris:
            f.write("ST(%.12g,%.12g,0,%.12g,%.12g,0,%.12g,%.12g,0){%.6g,%.6g,%.6g};\n"
                    % (*xy[a], *xy[b], *xy[c], size[a], size[b], size[c]))
        f.write("};\n")
    os.remove(su2)
    return os.path.basename(path)


def single(geo_dir):
    """single.msh in geo_dir from the components' .msh there (see the module doc)."""
    level = json.load(open(os.path.join(geo_dir, "level.json")))["level"]
    mg, _, box = params(level)
    motion = slat_motion()
    layers = {name: boundary_layer(os.path.join(geo_dir, "30p30n_%s.msh" % name),
                                   motion if name == "slat" else None) for name in ELEMENTS}
    out = ["// 30P30N single domain outside the components' boundary layers (validate_30p30n.py)",
           "SetFactory(\"Built-in\");", "Mesh.MeshSizeFromCurvature = 0;", "Mesh.Algorithm = 6;"]
    pt = cu = 1
    loops = []
    for name in ELEMENTS:
        pts, _, _, ring = layers[name]
        n = len(ring)
        xy = [pts[v] for v in ring]
        for i in range(n):
            lc = 0.5 * (math.dist(xy[i - 1], xy[i]) + math.dist(xy[i], xy[(i + 1) % n]))
            out.append("Point(%d) = {%.17g, %.17g, 0, %.6g};" % (pt + i, xy[i][0], xy[i][1], lc))
        for i in range(n):
            out.append("Line(%d) = {%d, %d};" % (cu + i, pt + i, pt + (i + 1) % n))
        out.append("Transfinite Curve{%d:%d} = 2;" % (cu, cu + n - 1))
        loops.append(len(loops) + 2)
        out.append("Curve Loop(%d) = {%d:%d};" % (loops[-1], cu, cu + n - 1))
        pt += n
        cu += n
    arcs = mg.circle(out, pt, cu, mg.FAR_CENTER, mg.FAR_RADIUS, box["far"])
    # The far field as the disc has it (its four quarter circles meshed alike): the sizes
    # of the merged mesh would put other nodes on the circle, and another polygon.
    _, disc, names = read_msh22(os.path.join(geo_dir, "30p30n_background.msh"))
    far = sum(1 for t, tag, _ in disc if t == 1 and tag == names["farfield"])
    if far % 4:
        raise SystemExit("validate_30p30n.py: the disc's far field has %d edges, not four "
                         "equal quarters" % far)
    out.append("Transfinite Curve{%s} = %d;" % (", ".join(map(str, arcs)), far // 4 + 1))
    out.append("Curve Loop(1) = {%s};" % ", ".join(map(str, arcs)))
    out.append("Plane Surface(1) = {1, %s};" % ", ".join(map(str, loops)))
    # The sizes the merged mesh has (sizes.pos, from merged_sizes()): the two meshes of a
    # level then differ by how they are built, not by their resolution. (Before, a Threshold
    # from each layer's edge to its fringe size at half the fringe radius, a box and balls:
    # at level 1 the single mesh had 53 % more cells than the merged one, finer near the
    # bodies, and CL 2.3 % apart where level 0 agreed to 0.13 %.)
    out.append("Mesh.MeshSizeExtendFromBoundary = 0;")
    out += ["Merge \"%s\";" % merged_sizes(geo_dir), "Field[1] = PostView;",
            "Field[1].ViewIndex = 0;", "Background Field = 1;",
            "Physical Curve(\"farfield\") = {%s};" % ", ".join(map(str, arcs)),
            "Physical Surface(\"fluid\") = {1};"]
    fill_geo = os.path.join(geo_dir, "single_fill.geo")
    with open(fill_geo, "w") as f:
        f.write("\n".join(out) + "\n")
    fill_msh = fill_geo[:-4] + ".msh"
    if not gmsh(fill_geo):
        raise SystemExit("validate_30p30n.py: gmsh failed on %s" % fill_geo)
    fnodes, felements, fnames = read_msh22(fill_msh)
    # One numbering: the fill's nodes, then the layers' (the shared outer-edge nodes by
    # their coordinates, which gmsh kept as written).
    key = lambda p: (round(p[0], 11), round(p[1], 11))
    ids, xy = {}, []

    def node(p):
        k = key(p)
        if k not in ids:
            ids[k] = len(xy) + 1
            xy.append(p)
        return ids[k]

    fmap = {i: node(p) for i, p in sorted(fnodes.items())}
    lines, cells = [], []
    far = fnames["farfield"]
    for t, tag, v in felements:
        if t == 1 and tag == far:
            lines.append((2, [fmap[x] for x in v]))
        elif t == 2:
            cells.append((2, [fmap[x] for x in v]))
    for name in ELEMENTS:
        pts, lcells, wall_edges, ring = layers[name]
        before = len(xy)
        lmap = {i: node(pts[i]) for i in sorted({v for c in lcells for v in c})}
        if len(xy) - before != len(lmap) - len(ring):
            raise SystemExit("%s: %d of the %s layer's %d outer nodes match no fill node"
                             % (fill_msh, len(ring) - (len(lmap) - (len(xy) - before)), name,
                                len(ring)))
        lines += [(1, [lmap[x] for x in e]) for e in wall_edges]
        cells += [(3 if len(c) == 4 else 2, [lmap[x] for x in c]) for c in lcells]
    out = ["$MeshFormat", "2.2 0 8", "$EndMeshFormat", "$PhysicalNames", "3",
           '1 1 "wall"', '1 2 "farfield"', '2 3 "fluid"', "$EndPhysicalNames",
           "$Nodes", str(len(xy))]
    out += ["%d %.17g %.17g 0" % (i + 1, x, y) for i, (x, y) in enumerate(xy)]
    out += ["$EndNodes", "$Elements", str(len(lines) + len(cells))]
    k = 0
    for tag, v in lines:
        k += 1
        out.append("%d 1 2 %d %d %s" % (k, tag, tag, " ".join(map(str, v))))
    for t, v in cells:
        k += 1
        out.append("%d %d 2 3 1 %s" % (k, t, " ".join(map(str, v))))
    out.append("$EndElements")
    with open(os.path.join(geo_dir, "single.msh"), "w") as f:
        f.write("\n".join(out) + "\n")
    print("30p30n L%d single: %d nodes, %d cells (%d in the components' boundary layers)"
          % (level, len(xy), len(cells),
             sum(len(layers[n][1]) for n in ELEMENTS)))


def chimera_meshes(geo_dir):
    """The components for Chimera as they are, background first: (path, is a near-body mesh).
    The slat is written turned as case.toml turns it (30p30n_slat_turned.msh), since
    overSimpleFoam takes the meshes where they lie."""
    angle, pivot = slat_motion()
    src = os.path.join(geo_dir, "30p30n_slat.msh")
    lines = open(src).read().split("\n")
    i = lines.index("$Nodes")
    for k in range(i + 2, i + 2 + int(lines[i + 1])):
        a = lines[k].split()
        x, y = turn([(float(a[1]), float(a[2]))], angle, pivot)[0]
        lines[k] = "%s %.17g %.17g %s" % (a[0], x, y, a[3])
    turned = os.path.join(geo_dir, "30p30n_slat_turned.msh")
    with open(turned, "w") as f:
        f.write("\n".join(lines))
    return [(os.path.join(geo_dir, "30p30n_background.msh"), False), (turned, True),
            (os.path.join(geo_dir, "30p30n_main.msh"), True),
            (os.path.join(geo_dir, "30p30n_flap.msh"), True)]

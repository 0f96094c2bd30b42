#!/usr/bin/env python3
"""Helper of scripts/validate-solver.sh: mesh recipes, OpenFOAM case files, and the report.

    validate_solver.py geo CASE LEVEL OUT_DIR      .geo files of one refinement level
    validate_solver.py foamcase CASE_DIR ITER CASE [chimera]
                                                   0/, constant/, system/ for simpleFoam
                                                   (or overSimpleFoam on two zones)
    validate_solver.py chimera CASE GEO_DIR CASE_DIR the components merged into one polyMesh
                                                   for overSimpleFoam, and zones.json
    validate_solver.py iters CASE                    the iteration budget of CASE (FLOW)
    validate_solver.py settings CASE                 the solver settings of CASE ($SETTINGS or its own)
    validate_solver.py setspan CASE_DIR T [PATCH]  slab of span T; PATCH becomes type overset
    validate_solver.py report RUN_ROOT OUT_DIR     validation.json, VALIDATION.md, plots

Grid families: level L (0 = coarsest, the bundled fixtures) divides every length of the
recipe (wall point spacing, first boundary-layer height, triangle sizes) by R**L with
R = sqrt(2), so each level has about twice the cells of the one before. The boundary
layer keeps its ratio and at least its total thickness, so it gains layers with the level.

Only the standard library is needed; matplotlib, when installed, draws the plots.
"""
import glob
import json
import math
import os
import re
import shutil
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
R = math.sqrt(2.0)  # refinement ratio between levels (lengths)

# Flow of the airFoil2D tutorial: |U| = 26 m/s at 8 degrees; NACA0012 with its nu = 1e-5 on
# chord 1 (Re 2.6e6); 30P30N at Re 1e6 on its stowed chord (issue 12), whose wall-resolved
# layers (first cell y+ about 1) the tutorial's SIMPLE does not take on any mesh, single or
# merged (validate_30p30n.py): its default settings are SIMPLEC. Forces: lRef = the chord,
# moments about the quarter chord.
ALPHA_DEG = 8.0
U_INF = 26.0
FLOW = {
    "naca0012": dict(chord=1.0, nu=1.0e-5, settings="tutorial"),
    # 6000 iterations: on level 2 (136 000 cells merged) CL still drifts by 1.5 % between
    # iterations 3000 and 4000 and settles after about 4500.
    "30p30n": dict(chord=0.5588, nu=U_INF * 0.5588 / 1.0e6, settings="simplec", iters=6000),
    # 3D: the bundled sphere (diameter 1) in its box, laminar at Re 100 (steady and
    # axisymmetric up to Re ~ 210; drag coefficient about 1.09 in free flow), reference area
    # the sphere's cross-section.
    "sphere": dict(chord=1.0, nu=U_INF * 1.0 / 100.0, settings="tutorial", laminar=True,
                   area=math.pi / 4.0, lifts=False),
}


def nutilda_inf(nu):
    """Spalart-Allmaras free stream nuTilda = 3 nu (NASA TMR) instead of the tutorial's 0.14,
    which is nut/nu = 14000 and swamps the boundary layer."""
    return 3.0 * nu


# ---------------------------------------------------------------- meshes
def naca_module(level):
    sys.path.insert(0, os.path.join(ROOT, "tests", "fixtures", "naca0012"))
    import make_geo as mg
    f = R ** level
    base_thick = mg.bl_thickness()
    mg.N_SIDE = int(round(80 * f))
    mg.H_FRINGE = 0.04 / f
    mg.BL_FIRST = 1.0e-3 / f
    layers = 12
    while mg.BL_FIRST * (mg.BL_RATIO ** layers - 1) / (mg.BL_RATIO - 1) * 1.0001 < base_thick:
        layers += 1
    mg.BL_LAYERS = layers
    far_lc = 1.0 / f
    orig_circle = mg.circle

    def circle(lines, first_pt, first_curve, c, r, lc):
        return orig_circle(lines, first_pt, first_curve, c, r, far_lc if r == mg.R_FAR else lc)

    mg.circle = circle
    return mg, far_lc


def naca_single(mg, far_lc):
    """One gmsh domain: the near-body component's surface as it is (wall, boundary layer,
    trailing-edge fan, triangles out to the fringe circle, which becomes an interior curve)
    and an annulus out to the background's far field, sized from the fringe circle's and the
    far field's points. So the single mesh has the components' wall spacing and boundary
    layer by construction. (A single surface with the background's box size field folds a
    triangle into the trailing-edge fan at level 2 with gmsh 4.8.4, whatever the fan count,
    smoothing or layer thickness.)"""
    text = mg.nearbody()
    n = 2 * mg.N_SIDE
    out = [l for l in text.splitlines() if not l.startswith("Physical Curve(\"overset\")")]
    _, arcs = mg.circle(out, n + 6, n + 5, mg.CENTER, mg.R_FAR, far_lc)
    out += [
        "Curve Loop(3) = {%s};" % ", ".join(map(str, arcs)),
        "Plane Surface(2) = {3, 2};",
        "Physical Curve(\"farfield\") = {%s};" % ", ".join(map(str, arcs)),
    ]
    out = [l.replace("Physical Surface(\"fluid\") = {1};", "Physical Surface(\"fluid\") = {1, 2};")
           for l in out]
    return "// single-domain NACA0012 (validate_solver.py)\n" + "\n".join(out) + "\n"


def sphere_geo(level, out_dir):
    """The 3D sphere case: the bundled fixtures' .geo (tests/fixtures/sphere) meshed by gmsh
    -3 with every cell size divided by R**level (the prism layer's heights and count stay,
    as in scripts/bench3d_meshes.sh): nearbody = sphere_overset (prism layer, fringe sphere),
    background = box_tet (tetrahedral box, no holes), single = sphere_single (the same sphere,
    prism layer and box as one domain)."""
    src = os.path.join(ROOT, "tests", "fixtures", "sphere")
    for name, geo_name in (("nearbody", "sphere_overset"), ("background", "box_tet"),
                           ("single", "sphere_single")):
        msh = os.path.join(out_dir, name + ".msh")
        with open(os.path.join(out_dir, name + ".log"), "w") as log:
            subprocess.run(["gmsh", "-3", "-format", "msh22", "-setnumber", "scale",
                            "%.10g" % R ** level, os.path.join(src, geo_name + ".geo"),
                            "-o", msh], stdout=log, stderr=subprocess.STDOUT, check=True)
    print("sphere level %d: sizes divided by %.4g" % (level, R ** level))


def geo(case, level, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    if case == "sphere":
        return sphere_geo(level, out_dir)
    if case == "30p30n":
        sys.path.insert(0, HERE)
        import validate_30p30n
        return validate_30p30n.geo(level, out_dir)
    if case != "naca0012":
        raise SystemExit("validate_solver.py: no recipe for case %r" % case)
    mg, far_lc = naca_module(level)
    files = {
        "nearbody.geo": mg.nearbody(),
        "background.geo": mg.background().replace(
            "Field[1].VOut = 1.0;", "Field[1].VOut = %r;" % far_lc),
        "single.geo": naca_single(mg, far_lc),
    }
    for name, text in files.items():
        with open(os.path.join(out_dir, name), "w") as f:
            f.write(text)
    print("level %d: N_SIDE %d, first height %.3g, %d layers, fringe size %.3g, far size %.3g"
          % (level, mg.N_SIDE, mg.BL_FIRST, mg.BL_LAYERS, mg.H_FRINGE, far_lc))


# ---------------------------------------------------------------- OpenFOAM case
HEADER = """FoamFile
{
    version     2.0;
    format      ascii;
    class       %s;
    object      %s;
}
"""


def patches(case_dir):
    text = open(os.path.join(case_dir, "constant", "polyMesh", "boundary")).read()
    return re.findall(r"^\s*(\w+)\s*\n\s*\{\s*\n\s*type\s+(\w+);", text, re.M)


def span(case_dir):
    zs = set()
    with open(os.path.join(case_dir, "constant", "polyMesh", "points")) as f:
        for line in f:
            m = re.match(r"\(\S+ \S+ (\S+)\)", line)
            if m:
                zs.add(float(m.group(1)))
    return max(zs) - min(zs)


def field(name, cls, dims, internal, bc):
    if not internal.startswith("nonuniform"):
        internal = "uniform " + internal
    body = HEADER % (cls, name) + "dimensions %s;\ninternalField %s;\nboundaryField\n{\n" % (
        dims, internal)
    for patch, text in bc:
        body += "    %s\n    {\n%s    }\n" % (patch, "".join("        %s\n" % t for t in text))
    return body + "}\n"


def setspan(case_dir, t, overset_patch=None):
    """Puts a slab's top points at z = t: Chimera's components must have one span, which
    overmend's slabs (one median edge thick) do not."""
    poly = os.path.join(case_dir, "constant", "polyMesh")
    path = os.path.join(poly, "points")
    out = []
    for line in open(path):
        m = re.match(r"\((\S+) (\S+) (\S+)\)$", line.strip())
        if m:
            z = float(m.group(3))
            line = "(%s %s %.10g)\n" % (m.group(1), m.group(2), t if z > 0 else 0.0)
        out.append(line)
    with open(path, "w") as f:
        f.write("".join(out))
    if overset_patch:
        path = os.path.join(poly, "boundary")
        text = open(path).read()
        text = re.sub(r"(\n\s*%s\s*\n\s*\{\s*\n\s*type\s+)\w+;" % overset_patch, r"\1overset;", text)
        open(path, "w").write(text)


def poly_cells(case_dir):
    """The cell count of a case's polyMesh, from its owner file's header note."""
    owner = open(os.path.join(case_dir, "constant", "polyMesh", "owner")).read(4000)
    return int(re.search(r"nCells:\s*(\d+)", owner).group(1))


# Chimera's slabs: one span for every component (overmend's slabs are one median edge thick).
SPAN = 0.1


def chimera(case, geo_dir, case_dir):
    """overSimpleFoam's mesh in case_dir: the case's components as they are (background
    first), each converted by overmend to a slab of span SPAN with its near-body outer
    boundary of type overset, merged into one polyMesh by mergeMeshes (each added mesh's
    cells after those before it), and zones.json: the cells of each zone in that order, and
    the inverseDistance search box (NACA0012: the airFoil2D-sized box of 2 cm voxels the
    first harness used; 30P30N: the near-body meshes' box, voxels of 4e-4, for with 2 cm
    voxels 30 911 of its 49 994 level-0 cells came out as holes)."""
    exe = os.environ.get("OVERMEND") or os.path.join(ROOT, "target", "release", "overmend")
    if case == "30p30n":
        sys.path.insert(0, HERE)
        import validate_30p30n
        meshes = validate_30p30n.chimera_meshes(geo_dir)
    else:
        meshes = [(os.path.join(geo_dir, "background.msh"), False),
                  (os.path.join(geo_dir, "nearbody.msh"), True)]
    cells, lo, hi = [], [math.inf] * 2, [-math.inf] * 2
    for k, (msh, overset) in enumerate(meshes):
        part = case_dir if k == 0 else os.path.join(case_dir, "zone%d" % k)
        subprocess.run([exe, "convert", msh, part + "/"], check=True, stdout=subprocess.DEVNULL)
        setspan(part, SPAN, "overset" if overset else None)
        cells.append(poly_cells(part))
        if overset:
            text = open(os.path.join(part, "constant", "polyMesh", "points")).read()
            for m in re.finditer(r"\((\S+) (\S+) \S+\)", text):
                x, y = float(m.group(1)), float(m.group(2))
                lo, hi = [min(lo[0], x), min(lo[1], y)], [max(hi[0], x), max(hi[1], y)]
        if k > 0:
            with open(os.path.join(case_dir, "log.mergeMeshes"), "a") as log:
                subprocess.run(["nice", "-n", os.environ.get("NICE", "19"), "mergeMeshes",
                                "-overwrite", case_dir, part], check=True, stdout=log,
                               stderr=subprocess.STDOUT)
            shutil.rmtree(part)
    merged = poly_cells(case_dir)
    if merged != sum(cells):
        raise SystemExit("validate_solver.py: mergeMeshes gave %d cells, the zones %s"
                         % (merged, cells))
    if case == "30p30n":
        pad = 0.01
        box = [lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad]
        div = [max(1, round((box[2] - box[0]) / 4e-4)), max(1, round((box[3] - box[1]) / 4e-4))]
    else:
        box, div = [-10, -10.5, 11, 10.5], [1000, 1000]
    with open(os.path.join(case_dir, "zones.json"), "w") as f:
        json.dump({"cells": cells, "box": box, "divisions": div}, f)


def foamcase(case_dir, iters, case, chimera=False, settings=None):
    flow = FLOW[case]
    settings = settings or flow["settings"]
    nu, nt = flow["nu"], nutilda_inf(flow["nu"])
    a = math.radians(ALPHA_DEG)
    u = "(%.10g %.10g 0)" % (U_INF * math.cos(a), U_INF * math.sin(a))
    ps = patches(case_dir)
    walls = [p for p, t in ps if t == "wall"]
    kinds = {}
    for p, t in ps:
        kinds[p] = t if t in ("empty", "wall", "overset") else "far"
    if not walls or "far" not in kinds.values():
        raise SystemExit("validate_solver.py: %s has no wall or no far-field patch: %s"
                         % (case_dir, ps))

    def bcs(far, wall):
        return [(p, {"empty": ["type empty;"], "overset": ["type overset;", "value $internalField;"], "wall": wall,
                     "far": far}[k]) for p, k in kinds.items()]

    files = {
        "0/U": field("U", "volVectorField", "[0 1 -1 0 0 0 0]", u, bcs(
            ["type freestreamVelocity;", "freestreamValue uniform %s;" % u, "value uniform %s;" % u],
            ["type noSlip;"])),
        "0/p": field("p", "volScalarField", "[0 2 -2 0 0 0 0]", "0", bcs(
            ["type freestreamPressure;", "freestreamValue uniform 0;", "value uniform 0;"],
            ["type zeroGradient;"])),
        "0/nuTilda": field("nuTilda", "volScalarField", "[0 2 -1 0 0 0 0]", "%g" % nt, bcs(
            ["type freestream;", "freestreamValue uniform %g;" % nt],
            ["type fixedValue;", "value uniform 0;"])),
        "0/nut": field("nut", "volScalarField", "[0 2 -1 0 0 0 0]", "0", bcs(
            ["type calculated;", "value uniform 0;"],
            ["type nutUSpaldingWallFunction;", "value uniform 0;"])),
        "constant/transportProperties": HEADER % ("dictionary", "transportProperties")
        + "transportModel Newtonian;\nnu %.8g;\n" % nu,
        "constant/turbulenceProperties": HEADER % ("dictionary", "turbulenceProperties")
        + ("simulationType laminar;\n" if flow.get("laminar") else
           "simulationType RAS;\nRAS\n{\n    RASModel SpalartAllmaras;\n    turbulence on;\n"
           "    printCoeffs on;\n}\n"),
        "system/controlDict": HEADER % ("dictionary", "controlDict") + CONTROL % dict(
            iters=iters, walls=" ".join(walls), lift="(%.10g %.10g 0)" % (-math.sin(a), math.cos(a)),
            drag="(%.10g %.10g 0)" % (math.cos(a), math.sin(a)), uinf=U_INF,
            aref="%.10g" % (flow["area"] if "area" in flow else span(case_dir) * flow["chord"]),
            lref="%.10g" % flow["chord"],
            cofr="(%.10g 0 0)" % (0.25 * flow["chord"])),
        "system/fvSchemes": HEADER % ("dictionary", "fvSchemes") + SCHEMES,
        "system/fvSolution": HEADER % ("dictionary", "fvSolution") + SOLUTION[settings],
    }
    if chimera:
        chimera_files(case_dir, files, bcs)
    for rel, text in files.items():
        path = os.path.join(case_dir, rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as f:
            f.write(text)


def chimera_files(case_dir, files, bcs):
    """overSimpleFoam's additions, after the aeroFoil overset tutorial: the zone of every cell
    (0 background, 1 near-body), a static overset mesh, inverse-distance interpolation, and a
    non-symmetric p solver (GAMG does not take the overset matrix). Schemes and relaxation
    stay those of the other kinds."""
    zones = json.load(open(os.path.join(case_dir, "zones.json")))
    ids = " ".join("%d" % k for k, n in enumerate(zones["cells"]) for _ in range(n))
    files["0/zoneID"] = field(
        "zoneID", "volScalarField", "[0 0 0 0 0 0 0]",
        "nonuniform List<scalar> %d (%s)" % (sum(zones["cells"]), ids),
        bcs(["type zeroGradient;"], ["type zeroGradient;"]))
    files["0/pointDisplacement"] = field(
        "pointDisplacement", "pointVectorField", "[0 1 0 0 0 0 0]", "(0 0 0)",
        [("\".*\"", ["type uniformFixedValue;", "uniformValue (0 0 0);"]),
         ("frontAndBack", ["type empty;"])])
    files["constant/dynamicMeshDict"] = HEADER % ("dictionary", "dynamicMeshDict") + (
        "dynamicFvMesh dynamicOversetFvMesh;\nmotionSolverLibs (fvMotionSolvers);\n"
        "solver displacementLaplacian;\n"
        "displacementLaplacianCoeffs { diffusivity uniform 1; }\n")
    files["system/fvSchemes"] += """fluxRequired { default no; pcorr; p; }
oversetInterpolation
{
    method inverseDistance;
    searchBox (%s %s -0.01) (%s %s %s);
    searchBoxDivisions (%d %d 1);
}
oversetInterpolationSuppressed {}
""" % (*zones["box"][:2], *zones["box"][2:], 1.1 * SPAN, *zones["divisions"])
    files["system/fvSolution"] = re.sub(
        r"p \{ solver GAMG; tolerance 1e-06; relTol (\S+); smoother GaussSeidel; \}",
        r"p { solver PBiCGStab; preconditioner DILU; tolerance 1e-06; relTol \1; }\n"
        "    pcorr { solver PBiCGStab; preconditioner DILU; tolerance 1e-06; relTol 0; }\n"
        "    cellDisplacement { solver PCG; preconditioner DIC; tolerance 1e-06; relTol 0; }",
        files["system/fvSolution"]).replace(
        "nNonOrthogonalCorrectors 0;", "nNonOrthogonalCorrectors 0;\n    oversetAdjustPhi true;")
    files["system/controlDict"] = files["system/controlDict"].replace(
        "application simpleFoam;", "application overSimpleFoam;").replace(
        "libs (\"libforces.so\");", "libs (\"libforces.so\");\n        // the near-body wall only: "
        "the background has none")


CONTROL = """application simpleFoam;
startFrom startTime;
startTime 0;
stopAt endTime;
endTime %(iters)d;
deltaT 1;
writeControl timeStep;
writeInterval %(iters)d;
purgeWrite 1;
writeFormat binary;
writePrecision 8;
writeCompression off;
timeFormat general;
timePrecision 8;
runTimeModifiable false;
functions
{
    forces
    {
        type forceCoeffs;
        libs ("libforces.so");
        writeControl timeStep;
        writeInterval 1;
        log false;
        patches (%(walls)s);
        rho rhoInf;
        rhoInf 1;
        liftDir %(lift)s;
        dragDir %(drag)s;
        CofR %(cofr)s;
        pitchAxis (0 0 1);
        magUInf %(uinf)g;
        lRef %(lref)s;
        Aref %(aref)s;
    }
}
"""

# The airFoil2D tutorial's schemes; its wallDist method.
SCHEMES = """ddtSchemes { default steadyState; }
gradSchemes { default Gauss linear; }
divSchemes
{
    default none;
    div(phi,U) bounded Gauss linearUpwind grad(U);
    div(phi,nuTilda) bounded Gauss linearUpwind grad(nuTilda);
    div((nuEff*dev2(T(grad(U))))) Gauss linear;
}
laplacianSchemes { default Gauss linear corrected; }
interpolationSchemes { default linear; }
snGradSchemes { default corrected; }
wallDist { method meshWave; }
"""

# The airFoil2D tutorial's solvers and SIMPLE (p relaxed 0.3, U and nuTilda 0.7): the settings
# a user starts from. SETTINGS=simplec selects SIMPLEC (consistent, p relTol 0.01, U and
# nuTilda relaxed 0.7), with which the 30P30N meshes converge where the tutorial's SIMPLE
# diverges. (30P30N level 0: with U and nuTilda at 0.9 CD swings by 0.38 % from one iteration
# to the next on the single mesh; at 0.8 the single mesh is steady, but the merged one's CD
# swings by 0.37 % in the main element's wall-resolved layer over its leading edge (its
# own quads; the same cells are in the single mesh) and nuTilda falls 2.8 orders; at 0.7 both
# meshes' CD is steady to 0.11 % and the merged one's residuals all fall 3 orders.) But
# overSimpleFoam (v1912) diverges with it from the second iteration on the NACA0012 Chimera
# components, so a case that runs Chimera keeps the tutorial's SIMPLE.
SOLUTION = {
    "tutorial": """solvers
{
    p { solver GAMG; tolerance 1e-06; relTol 0.1; smoother GaussSeidel; }
    U { solver smoothSolver; smoother GaussSeidel; nSweeps 2; tolerance 1e-08; relTol 0.1; }
    nuTilda { solver smoothSolver; smoother GaussSeidel; nSweeps 2; tolerance 1e-08; relTol 0.1; }
}
SIMPLE
{
    nNonOrthogonalCorrectors 0;
    residualControl { p 1e-5; U 1e-5; nuTilda 1e-5; }
}
relaxationFactors
{
    fields { p 0.3; }
    equations { U 0.7; nuTilda 0.7; }
}
""",
    "simplec": """solvers
{
    p { solver GAMG; tolerance 1e-06; relTol 0.01; smoother GaussSeidel; }
    U { solver smoothSolver; smoother GaussSeidel; nSweeps 2; tolerance 1e-08; relTol 0.1; }
    nuTilda { solver smoothSolver; smoother GaussSeidel; nSweeps 2; tolerance 1e-08; relTol 0.1; }
}
SIMPLE
{
    nNonOrthogonalCorrectors 0;
    consistent yes;
    residualControl { p 1e-5; U 1e-5; nuTilda 1e-5; }
}
relaxationFactors
{
    equations { U 0.7; nuTilda 0.7; }
}
""",
}


# ---------------------------------------------------------------- report
def parse_log(path):
    """Initial residuals per field per iteration, and whether simpleFoam converged itself."""
    res = {}
    it = 0
    fpe = False
    converged_msg = False
    for line in open(path, errors="replace"):
        if line.startswith("Time = "):
            it = int(float(line.split()[2]))
        m = re.search(r"Solving for (\w+), Initial residual = (\S+),", line)
        if m:
            # The first solve of a field in an iteration (p is solved once with SIMPLEC).
            res.setdefault(m.group(1), {}).setdefault(it, float(m.group(2).rstrip(",")))
        # Not the banner "Floating point exception trapping enabled".
        if (line.startswith("#") and "sigFpe" in line) or re.search(r"\bnan\b", line, re.I):
            fpe = True
        # v1912 prints "SIMPLE solution converged in N iterations" when residualControl stops it.
        if "reached convergence" in line or "solution converged in" in line:
            converged_msg = True
    return res, it, fpe, converged_msg


def parse_forces(case_dir):
    files = sorted(glob.glob(os.path.join(case_dir, "postProcessing", "forces", "*", "*.dat")))
    rows = []
    for path in files:
        head = None
        for line in open(path):
            if line.startswith("#"):
                if "Cd" in line and "Cl" in line:
                    head = line[1:].split()
                continue
            if head:
                v = line.split()
                rows.append({k: float(x) for k, x in zip(head, v)})
    return rows


def band(values):
    tail = values[-max(1, len(values) // 10):]
    return sum(tail) / len(tail), max(tail) - min(tail)


def checkmesh_verdict(path):
    if not os.path.exists(path):
        return "not run"
    text = open(path, errors="replace").read()
    if "Mesh OK." in text:
        return "OK"
    m = re.search(r"Failed (\d+) mesh checks", text)
    return "FAILED %s checks" % m.group(1) if m else "error"


def checkmesh_cells(path):
    m = re.search(r"^\s*cells:\s+(\d+)", open(path, errors="replace").read(), re.M) \
        if os.path.exists(path) else None
    return int(m.group(1)) if m else None


def richardson(levels):
    """Three levels (coarse, medium, fine) -> (extrapolated value, observed order p).

    With ratio R between consecutive levels and f1 the finest value:
        p     = ln((f3 - f2) / (f2 - f1)) / ln R       (f3 coarsest)
        f_ext = f1 + (f1 - f2) / (R**p - 1)
    Undefined (None) when the differences change sign (no asymptotic convergence)."""
    if len(levels) < 3:
        return None, None
    f3, f2, f1 = levels[-3:]
    d32, d21 = f3 - f2, f2 - f1
    if d21 == 0 or d32 == 0 or (d32 > 0) != (d21 > 0):
        return None, None
    p = math.log(d32 / d21) / math.log(R)
    if p <= 0:
        # The differences grow with refinement: no limit to extrapolate to.
        return None, p
    return f1 + (f1 - f2) / (R ** p - 1), p


def report(run_root, out_dir):
    records = []
    for meta_path in sorted(glob.glob(os.path.join(run_root, "*", "*", "*", "run.json"))):
        meta = json.load(open(meta_path))
        d = os.path.dirname(meta_path)
        rec = dict(case=meta["case"], kind=meta["kind"], level=meta["level"],
                   wall_time_s=meta.get("wall_time_s"), iter_budget=meta.get("iter"),
                   settings=meta.get("settings"),
                   checkmesh=checkmesh_verdict(os.path.join(d, "log.checkMesh")),
                   cells=checkmesh_cells(os.path.join(d, "log.checkMesh")))
        log = os.path.join(d, "log.simpleFoam")
        rec.update(cl=None, cd=None, converged=False, iterations=0)
        if os.path.exists(log):
            res, it, fpe, conv_msg = parse_log(log)
            rec["iterations"] = it
            rec["fpe_or_nan"] = fpe
            res = {k: v for k, v in res.items() if v and not k.startswith("cellDisplacement")}
            rec["final_residuals"] = {k: v[max(v)] for k, v in res.items()}
            rec["residual_drop_orders"] = {
                k: round(math.log10(max(v.values()) / v[max(v)]), 2)
                for k, v in res.items() if v[max(v)] > 0}
            forces = parse_forces(d)
            if forces and not fpe:
                cl, cl_band = band([r["Cl"] for r in forces])
                cd, cd_band = band([r["Cd"] for r in forces])
                rec.update(cl=cl, cd=cd, cl_band=cl_band, cd_band=cd_band)
                # A body without lift: CL is round-off about zero, its band is no measure.
                lifts = FLOW.get(meta["case"], {}).get("lifts", True)
                steady = (cl_band <= 1e-3 * abs(cl) or not lifts) and cd_band <= 1e-3 * abs(cd)
                drop3 = all(o >= 3 for o in rec["residual_drop_orders"].values())
                # Residuals measured from their largest can fall 3 orders while the forces
                # still wander (30P30N level 2: CL bands of 5-7 %), so that criterion also
                # needs the forces steady to 0.5 %.
                near = (cl_band <= 5e-3 * abs(cl) or not lifts) and cd_band <= 5e-3 * abs(cd)
                rec["converged"] = bool(conv_msg or steady or (drop3 and near))
                rec["history"] = [(r["Time"] if "Time" in r else i, r["Cl"], r["Cd"])
                                  for i, r in enumerate(forces)]
                rec["cp"] = wall_cp(d)
                m = re.search(r"Aref\s+(\S+);", open(os.path.join(d, "system", "controlDict")).read())
                bodies = body_forces(rec["cp"], float(m.group(1))) if m else None
                if bodies and len(bodies) > 1:
                    rec["bodies_pressure_cl_cd"] = [[round(v, 6) for v in b[1:]] for b in bodies]
        records.append(rec)
    os.makedirs(out_dir, exist_ok=True)
    slim = [{k: v for k, v in r.items() if k not in ("history", "cp")} for r in records]
    with open(os.path.join(out_dir, "validation.json"), "w") as f:
        json.dump(slim, f, indent=1)
        f.write("\n")
    plots = make_plots([r for r in records if not probe(r)], out_dir)
    write_md(records, out_dir, plots)


def foam_list(text, start):
    """The entries of the OpenFOAM list whose count starts at `start`: (items, end)."""
    m = re.compile(r"\s*(\d+)\s*\(").match(text, start)
    n, pos = int(m.group(1)), m.end()
    items = []
    while len(items) < n:
        while text[pos] in " \n\t\r":
            pos += 1
        if text[pos] == "(":
            end = text.index(")", pos)
            items.append(text[pos + 1:end].split())
            pos = end + 1
        else:
            m = re.compile(r"[^\s)]+").match(text, pos)
            items.append(m.group(0))
            pos = m.end()
    return items, pos


def scalar_list(data, pos):
    """The nonuniform scalar list after `pos` in an OpenFOAM field file's bytes, ASCII or
    binary (`writeFormat binary`: the doubles as raw little-endian bytes)."""
    import struct
    m = re.compile(rb"nonuniform\s+List<scalar>\s*(\d+)\s*\(").search(data, pos)
    if not m:
        return None, pos
    n, pos = int(m.group(1)), m.end()
    if re.search(rb"format\s+binary;", data[:2000]):
        return list(struct.unpack("<%dd" % n, data[pos:pos + 8 * n])), pos + 8 * n
    end = data.index(b")", pos)
    return [float(v) for v in data[pos:end].split()], end


def patch_scalars(path, patch, owners):
    """A patch's face values of a scalar field: its own `value` list, or for a patch written
    without one (zeroGradient) the values of the cells `owners` next to its faces."""
    data = open(path, "rb").read()
    internal, _ = scalar_list(data, data.index(b"internalField"))
    m = re.search(rb"boundaryField\s*\{", data)
    m = re.compile(rb"\n\s*" + patch.encode() + rb"\s*\{([^}]*)\}").search(data, m.end())
    if m and b"nonuniform" in m.group(1):
        values, _ = scalar_list(data, m.start(1))
        return values
    if internal is None:
        return None
    return [internal[c] for c in owners]


def wall_cp(case_dir):
    """(x, Cp) at the wall faces of the latest time (ASCII polyMesh and fields; kinematic
    p, so Cp = p / (0.5 |U|^2)); faces of the slab's one-cell span all have the same x."""
    times = [t for t in os.listdir(case_dir) if re.fullmatch(r"\d+", t) and t != "0"]
    if not times:
        return None
    latest = os.path.join(case_dir, max(times, key=int))
    mesh = os.path.join(case_dir, "constant", "polyMesh")
    try:
        bnd = open(os.path.join(mesh, "boundary")).read()
        m = re.search(r"\n\s*(\w+)\s*\{[^}]*type\s+wall;[^}]*nFaces\s+(\d+);[^}]*"
                      r"startFace\s+(\d+);", bnd)
        if not m:
            return None
        name, nfaces, start = m.group(1), int(m.group(2)), int(m.group(3))
        text = open(os.path.join(mesh, "points")).read()
        pts, _ = foam_list(text, re.search(r"\n(\d+)\s*\n\(", text).start())
        pts = [tuple(float(c) for c in p) for p in pts]
        text = open(os.path.join(mesh, "faces")).read()
        body = re.search(r"\n(\d+)\s*\n\(", text)
        faces = []
        pos = body.end()
        count = int(body.group(1))
        for _ in range(count):
            m2 = re.compile(r"\s*(\d+)\(([^)]*)\)").match(text, pos)
            faces.append([int(v) for v in m2.group(2).split()])
            pos = m2.end()
        text = open(os.path.join(mesh, "owner")).read()
        owner_body = re.search(r"\n(\d+)\s*\n\(", text)
        owner = text[owner_body.end():].split(")", 1)[0].split()
        owners = [int(owner[start + k]) for k in range(nfaces)]
        values = patch_scalars(os.path.join(latest, "p"), name, owners)
        if values is None or len(values) != nfaces:
            return None
        out = []
        for k in range(nfaces):
            f = faces[start + k]
            x = sum(pts[v][0] for v in f) / len(f)
            y = sum(pts[v][1] for v in f) / len(f)
            # The face's area vector (out of the fluid, into the body), x and y.
            sx = sy = 0.0
            for a, b in zip(f, f[1:] + f[:1]):
                (ax, ay, az), (bx, by, bz) = pts[a], pts[b]
                sx += 0.5 * (ay * bz - az * by)
                sy += 0.5 * (az * bx - ax * bz)
            out.append((x, y, values[k] / (0.5 * U_INF ** 2), sx, sy, tuple(f)))
        return out
    except (OSError, ValueError, AttributeError, IndexError):
        return None


def body_forces(cp, aref):
    """Pressure CL and CD of each body (reference area `aref`): the wall faces grouped by
    shared points, bodies in order of their leading x; None without wall pressures."""
    if not cp:
        return None
    parent = list(range(len(cp)))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i
    first = {}
    for i, face in enumerate(cp):
        for v in face[5]:
            j = first.setdefault(v, i)
            parent[find(i)] = find(j)
    bodies = {}
    for i, face in enumerate(cp):
        bodies.setdefault(find(i), []).append(face)
    a = math.radians(ALPHA_DEG)
    lift, drag = (-math.sin(a), math.cos(a)), (math.cos(a), math.sin(a))
    out = []
    for faces in sorted(bodies.values(), key=lambda fs: min(f[0] for f in fs)):
        span_area = aref
        fx = sum(f[2] * f[3] for f in faces)
        fy = sum(f[2] * f[4] for f in faces)
        out.append((min(f[0] for f in faces), (fx * lift[0] + fy * lift[1]) / span_area,
                    (fx * drag[0] + fy * drag[1]) / span_area))
    return out


def make_plots(records, out_dir):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    made = []
    for case in sorted({r["case"] for r in records}):
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
        for r in records:
            if r["case"] == case and r.get("history"):
                t = [h[0] for h in r["history"]]
                label = "%s L%d" % (r["kind"], r["level"])
                axes[0].plot(t, [h[1] for h in r["history"]], label=label)
                axes[1].plot(t, [h[2] for h in r["history"]], label=label)
        # The start-up transient (CL of +-15) would flatten the curves: the axes show the
        # range of the last 80 % of every run.
        for ax, col in ((axes[0], 1), (axes[1], 2)):
            tail = [h[col] for r in records if r["case"] == case and r.get("history")
                    for h in r["history"][len(r["history"]) // 5:]]
            if tail:
                lo, hi = min(tail), max(tail)
                pad = 0.05 * (hi - lo) or 0.01 * abs(hi) or 1e-3
                ax.set_ylim(lo - pad, hi + pad)
            ax.grid(True, alpha=0.3)
        axes[0].set_ylabel("CL")
        axes[1].set_ylabel("CD")
        axes[1].set_xlabel("iteration")
        axes[0].set_title("%s: force convergence, every mesh kind and level" % case)
        axes[0].legend(fontsize="small", ncol=3)
        name = "forces_%s.png" % case
        fig.savefig(os.path.join(out_dir, name), dpi=100)
        made.append(name)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(7, 5))
        drawn = False
        for r in records:
            if r["case"] == case and r.get("cp"):
                pts = sorted(r["cp"])
                ax.plot([p[0] for p in pts], [p[2] for p in pts], ".", ms=2.5,
                        label="%s L%d" % (r["kind"], r["level"]))
                drawn = True
        if drawn:
            ax.invert_yaxis()
            ax.set_xlabel("x")
            ax.set_ylabel("Cp at the wall (zeroGradient p: the wall cells), last iteration")
            ax.set_title("%s: wall pressure, every mesh kind and level" % case)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize="small", ncol=3, markerscale=3)
            name = "cp_%s.png" % case
            fig.savefig(os.path.join(out_dir, name), dpi=100)
            made.append(name)
        plt.close(fig)
    return made


def fmt(x, spec="%.5f"):
    return "-" if x is None else spec % x


def chimera_failed(record):
    """A Chimera run that stopped without forces (overSimpleFoam diverged): evidence that
    Chimera does not run on that case, not an unconverged result."""
    return record["kind"] == "chimera" and (record.get("fpe_or_nan") or record["cl"] is None)


def probe(record):
    """A run with the tutorial's settings on a case whose own settings differ: evidence of
    where those settings fail, not a result."""
    return record["kind"].endswith("-tutorial")


def write_md(records, out_dir, plots):
    meta = {}
    mp = os.path.join(out_dir, "run-info.json")
    if os.path.exists(mp):
        meta = json.load(open(mp))
    out = ["# Flow-solver validation (issue 12)", ""]
    # Judged from the runs themselves (the shell's flag only knows its own command).
    runs = [r for r in records if not probe(r)]
    why = []
    few = sorted(c for c in {r["case"] for r in runs}
                 if len({r["level"] for r in runs if r["case"] == c}) < 3)
    if few:
        why.append("fewer than three levels (no extrapolation): %s" % ", ".join(few))
    if any((r.get("iter_budget") or 0) < 3000 for r in runs):
        why.append("an iteration budget under 3000")
    missing = sorted({"naca0012", "30p30n", "sphere"} - {r["case"] for r in runs})
    if missing:
        why.append("case(s) not run: %s" % ", ".join(missing))
    if any(not r["converged"] and not chimera_failed(r) for r in runs):
        why.append("unconverged runs (their forces are not results)")
    if why or not meta:
        out += ["**PARTIAL RUN: not the full validation of issue 12.** Reduced: %s."
                % "; ".join(why or ["no run-info.json"]), ""]
    out += ["- date: %s" % meta.get("date", "?"),
            "- machine: %s; load average at start: %s" % (meta.get("machine", "?"),
                                                          meta.get("load", "?")),
            "- command: `%s`" % meta.get("command", "?"),
            "- solver: %s" % meta.get("solver", "simpleFoam (OpenFOAM v1912)"),
            "- flow: |U| %g m/s at %g deg, Spalart-Allmaras, nutUSpaldingWallFunction; the "
            "airFoil2D tutorial's schemes (Chimera: p by PBiCGStab, GAMG does not take the "
            "overset matrix)" % (U_INF, ALPHA_DEG)]
    for case in sorted({r["case"] for r in records}):
        flow = FLOW[case]
        sets = sorted({r.get("settings") or flow["settings"] for r in records
                       if r["case"] == case and not probe(r)})
        out.append("- %s: chord %g (lRef), nu %.6g (Re %.3g), solver settings: %s"
                   % (case, flow["chord"], flow["nu"], U_INF * flow["chord"] / flow["nu"],
                      ", ".join(sets)))
    out += [
            "- CL, CD: mean over the last 10 % of iterations; band = max - min there",
            "- converged: simpleFoam's residualControl (1e-5) met, or CL and CD bands under "
            "0.1 %, or every initial residual down 3 orders from its largest with CL and CD "
            "bands under 0.5 %", ""]
    out += ["| case | kind | level | cells | checkMesh | iterations | final residuals (p, Ux, nuTilda) "
            "| drop, orders (p, Ux, nuTilda) | CL | CL band | CD | CD band | converged "
            "| wall time s |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        fr = r.get("final_residuals", {})
        dr = r.get("residual_drop_orders", {})
        out.append("| %s | %s | %d | %s | %s | %s / %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            r["case"], r["kind"], r["level"], r["cells"], r["checkmesh"], r["iterations"],
            r.get("iter_budget"), ", ".join("%.2e" % fr[k] for k in ("p", "Ux", "nuTilda") if k in fr),
            ", ".join("%.1f" % dr[k] for k in ("p", "Ux", "nuTilda") if k in dr),
            fmt(r["cl"]), fmt(r.get("cl_band"), "%.2e"), fmt(r["cd"]),
            fmt(r.get("cd_band"), "%.2e"), "yes" if r["converged"] else "**no**",
            fmt(r["wall_time_s"], "%.0f")))
    out += ["", "## Richardson extrapolation (ratio sqrt(2) per level; three finest levels)", "",
            "| case | kind | CL ext | order | CD ext | order |", "|---|---|---|---|---|---|"]
    notes = []
    for case in sorted({r["case"] for r in records}):
        ext = {}
        for kind in sorted({r["kind"] for r in records if r["case"] == case and not probe(r)}):
            rs = sorted((r for r in records if r["case"] == case and r["kind"] == kind
                         and r["cl"] is not None and r["converged"]), key=lambda r: r["level"])
            cl = richardson([r["cl"] for r in rs])
            cd = richardson([r["cd"] for r in rs])
            ext[kind] = (cl[0], cd[0])
            out.append("| %s | %s | %s | %s | %s | %s |" % (
                case, kind, fmt(cl[0]), fmt(cl[1], "%.2f"), fmt(cd[0]), fmt(cd[1], "%.2f")))
        ref = ext.get("single", (None, None))
        for kind, (cl, cd) in sorted(ext.items()):
            if kind == "single":
                continue
            if FLOW[case].get("lifts", True) and None not in (cl, ref[0]):
                notes.append("- %s, extrapolated, %s against single: CL %+.2f %%"
                             % (case, kind, 100 * (cl / ref[0] - 1)))
            if None not in (cd, ref[1]):
                notes.append("- %s, extrapolated, %s against single: CD %+.2f %%"
                             % (case, kind, 100 * (cd / ref[1] - 1)))
    if any(r.get("residual_drop_orders", {}).get("nuTilda", 9) < 3 and r["converged"]
           for r in records):
        notes.append("- The nuTilda initial residual stalls (drop under 3 orders) on these runs "
                     "while p and U fall 5-7 orders and CL, CD are steady: they count as "
                     "converged by the force criterion.")
    notes.append("- An observed order far from the schemes' 2 (say outside 1-3) means the "
                 "levels are not in the asymptotic range and the extrapolation is not reliable; "
                 "'-' where the differences change sign.")
    out += [""] + notes + [""]
    out += ["## Against the single-domain mesh of the same level (issue 12: CL within 1 %, CD within "
            "5 %)", "", "| case | level | kind | CL diff % | CD diff % |", "|---|---|---|---|---|"]
    for r in records:
        ref = [q for q in records if q["case"] == r["case"] and q["level"] == r["level"]
               and q["kind"] == "single" and q["cl"] is not None]
        if r["kind"] != "single" and not probe(r) and ref and r["cl"] is not None:
            # A body without lift (the sphere): CL is round-off about zero, not compared.
            lifts = FLOW[r["case"]].get("lifts", True)
            out.append("| %s | %d | %s | %s | %+.2f |" % (
                r["case"], r["level"], r["kind"],
                "%+.2f" % (100 * (r["cl"] / ref[0]["cl"] - 1)) if lifts else "-",
                100 * (r["cd"] / ref[0]["cd"] - 1)))
    out.append("")
    multi = [r for r in records if r.get("bodies_pressure_cl_cd") and not probe(r)]
    if multi:
        out += ["## Pressure lift and drag per body (bodies in order of their leading edge; "
                "CL, CD from the wall pressure alone, last iteration)", "",
                "| case | level | kind | per body: CLp / CDp | CLp against single, % |",
                "|---|---|---|---|---|"]
        for r in multi:
            ref = [q for q in multi if q["case"] == r["case"] and q["level"] == r["level"]
                   and q["kind"] == "single"]
            b = r["bodies_pressure_cl_cd"]
            diff = "-"
            if ref and r["kind"] != "single" and len(ref[0]["bodies_pressure_cl_cd"]) == len(b):
                diff = ", ".join("%+.2f" % (100 * (x[0] / y[0] - 1))
                                 for x, y in zip(b, ref[0]["bodies_pressure_cl_cd"]))
            out.append("| %s | %d | %s | %s | %s |" % (
                r["case"], r["level"], r["kind"],
                ", ".join("%.4f / %.4f" % (x[0], x[1]) for x in b), diff))
        out.append("")
    if len({r["level"] for r in records}) < 3:
        out += ["Fewer than three levels ran: no extrapolation.", ""]
    if plots is None:
        out += ["Plots: matplotlib is not installed, none drawn.", ""]
    else:
        out += ["![%s](%s)" % (p, p) for p in plots] + [""]
    failed = [r for r in runs if chimera_failed(r)]
    if failed:
        out += ["Chimera did not run (overSimpleFoam diverged; no Chimera figures there, as "
                "issue 12 asks for them where Chimera runs): " + "; ".join(
                    "%s level %d, %s at iteration %d" % (
                        r["case"], r["level"], "floating-point exception" if r.get("fpe_or_nan")
                        else "no forces", r["iterations"]) for r in failed) + ".", ""]
    if any(r["case"] == "30p30n" and r["kind"] == "chimera" for r in failed):
        out += ["30P30N Chimera (scripts/validate_solver.py `chimera`: the four components "
                "as slabs of one span, the slat turned, mergeMeshes, zoneID by each "
                "component's cells, the inverseDistance search box around the near-body "
                "meshes with voxels of 4e-4; level 0: 1475 hole and 756 interpolated cells) "
                "diverges in overSimpleFoam v1912's p solve (PBiCGStab) within about 30 "
                "iterations with SIMPLEC, as it did by hand with the tutorial's SIMPLE and, at "
                "137, with SIMPLE relaxed to p 0.2, U 0.5 (session 8).", ""]
    out += ["Open for Chimera: the wall distance (meshWave, as on the other meshes) walks faces, "
            "so the background zone, which has no wall of its own, may not see the near-body "
            "wall; its Spalart-Allmaras destruction term would then be off there.", ""]
    with open(os.path.join(out_dir, "VALIDATION.md"), "w") as f:
        f.write("\n".join(out))


if __name__ == "__main__":
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "geo":
        geo(sys.argv[2], int(sys.argv[3]), sys.argv[4])
    elif cmd == "foamcase":
        foamcase(sys.argv[2], int(sys.argv[3]), sys.argv[4], "chimera" in sys.argv[5:],
                 os.environ.get("SETTINGS") or None)
    elif cmd == "chimera":
        chimera(sys.argv[2], sys.argv[3], sys.argv[4])
    elif cmd == "iters":
        print(FLOW[sys.argv[2]].get("iters", 3000))
    elif cmd == "settings":
        print(os.environ.get("SETTINGS") or FLOW[sys.argv[2]]["settings"])
    elif cmd == "setspan":
        setspan(sys.argv[2], float(sys.argv[3]), sys.argv[4] if len(sys.argv) > 4 else None)
    elif cmd == "report":
        report(sys.argv[2], sys.argv[3])
    else:
        raise SystemExit(__doc__)

"""The built-in capabilities: one declaration each (see :mod:`stelaevis.registry`).

Every default, unit, range and help text of a parameter is written here once; the public
function's signature, the VTK filter, the CLI subcommand, the GUI forms, the batch step and
the accessor are generated from, or checked against, these declarations (tests/core,
tests/filters, tests/cli). Standard library only: the functions are ``"module:attr"`` strings.

To add a capability, append one :class:`~stelaevis.registry.Capability` to :data:`BUILTIN` (or
:func:`stelaevis.registry.register` it from elsewhere) and write its tests.
"""

from __future__ import annotations

from stelaevis._core import names as N
from stelaevis._core.declaration import REQUIRED, Capability, Param, Preset

# --- shared parameter texts -----------------------------------------------------------------
_UNITS = Param("units", "str", "auto", label="Units", metavar="UNIT",
               help="Unit of the file's coordinates: auto (the unit the file states when the "
                    "size is plausible, else a guess from the size, announced), um (µm), mm, "
                    "cm, m, or a scale factor in mm per file unit (e.g. 0.0102)")
_MESH_PATH = Param("path", "str", REQUIRED, positional=True, label="File", filter="FileName",
                   cli=False, gui=False, help="Mesh file (PLY, OBJ, STL, OFF, VTP/VTK/VTU, "
                                              "glTF/GLB)")
_SEED = Param("seed", "int", 0, minimum=0, maximum=2**31 - 1, label="Sampling pattern",
              help="Number of the random sampling pattern (the seed): the same number gives "
                   "the same result.")
_POINT = "int or (3,) point"
#: The version of the renames of issue 13 (the old names warn until the next release).
_SINCE = "0.2"


def _vec(name: str, default=None, help: str = "", *, unit: str = "mm", metavar="X,Y,Z",
         **kw) -> Param:
    """A 3-vector (a point in mm, or a direction with ``unit=""``), X,Y,Z on the command line."""
    return Param(name, "vector", default, size=3, unit=unit, optional=default is None,
                 metavar=metavar, gui=False, help=help, **kw)


# --- files ----------------------------------------------------------------------------------
READ = Capability(
    "read", "stelaevis.io.files:read", kind="surface", inputs=0, accessor=False,
    group="Files", label="Read a mesh", vtk_class="MeshReader",
    description="Read PLY/OBJ/STL/OFF/VTK/VTP/VTU/glTF/GLB into a PolyData in mm.",
    params=(
        _MESH_PATH,
        _UNITS,
        Param("verbose", "bool", False, filter=False, cli=False,
              help="Print what was read and the unit decision"),
        Param("triangulate", "bool", True, filter=False, cli=False,
              help="Fan-triangulate polygons (cell arrays follow their polygon)"),
    ),
)

WRITE = Capability(
    "write", "stelaevis.io.files:write", kind="document", group="Files",
    label="Write a mesh", description="Write a mesh atomically (PLY, VTP, GLB, OBJ, STL, OFF).",
    params=(
        Param("path", "str", REQUIRED, positional=True, label="File", gui=False,
              help="Output file: .ply keeps scalars and colours; also .vtp, .glb, .obj, .stl, "
                   ".off"),
        Param("overwrite", "bool", False, help="Replace an existing file"),
        Param("binary", "bool", True, help="Binary PLY/STL (else ASCII)"),
    ),
)

VALIDATE = Capability(
    "validate", "stelaevis.io.files:validate", kind="info", group="Files",
    label="Validation report", description="Check a surface mesh and report its defects.",
)

CLEAN = Capability(
    "clean", "stelaevis.io.files:clean", kind="surface", group="Files", label="Clean a mesh",
    cli="clean", batch=True,
    description="Merge duplicates, drop degenerate faces, repair non-manifold edges and "
                "vertices, drop unreferenced vertices, orient faces consistently outward.",
    params=(
        Param("merge_duplicates", "bool", True, cli="--keep-duplicates",
              help="Merge vertices at exactly the same position"),
        Param("drop_degenerate", "bool", True, cli="--keep-degenerate",
              help="Remove faces with a repeated vertex or zero area"),
        Param("repair_non_manifold", "bool", True, cli="--keep-non-manifold",
              help="Split non-manifold vertices and edges into their sheets (an edge of "
                   "three or more faces that cannot be split keeps two), drop repeated faces"),
        Param("drop_unreferenced", "bool", True, cli="--keep-unreferenced",
              help="Remove vertices no face uses"),
        Param("orient", "bool", True, cli="--no-orient",
              help="Orient faces consistently across manifold edges and outward"),
        Param("seed", "int", 0, cli=False,
              help="Seed of the ray directions of the orientation vote"),
    ),
)

RESCALE = Capability(
    "rescale", "stelaevis.io.files:rescale", kind="surface", group="Files",
    label="Rescale a mesh", cli="rescale", batch=True,
    description="Scale a mesh whose unit was wrong: by a factor, or from two points and "
                "their true distance.",
    params=(
        Param("factor", "float", None, optional=True, none_label="from a known distance",
              minimum=1e-9, maximum=1e9, decimals=6,
              help="Multiply every coordinate by this (e.g. 0.001: the file was in µm)"),
        _vec("a", help="First point of a known distance (mm, as the mesh is now)"),
        _vec("b", help="Second point of a known distance (mm, as the mesh is now)"),
        Param("length", "float", None, optional=True, unit="mm", minimum=1e-9,
              help="True distance between a and b in mm (the factor is length / |b - a|)"),
    ),
)

# --- occlusion ------------------------------------------------------------------------------
OCCLUSION_METHODS = ("ao_sphere", "ao_hemisphere", "ao_hemisphere_bfrp", "svf", "po", "no", "vo",
                     "vo_positive", "vo_negative", "gi", "vo_exact")
_R = Param("radius", "float", 10.0, unit="mm", minimum=0.01, maximum=1000.0, step=0.5,
           label="Radius",
           help="Analysis radius r in mm. Part II used r = 10 mm on deer stones; choose 1-3 "
                "times the groove width.")
_AZ = Param("azimuths", "int", 8, minimum=1, maximum=360, label="Azimuths",
            help="k azimuth directions in the best-fit plane for svf/po/no (Part II: 8).")
_EL = Param("elevations", "int", 18, minimum=2, maximum=360, label="Elevation samples",
            help="j samples per meridian from the horizon to the zenith for svf/po/no "
                 "(18 = 5° steps).")
_HALF_BALL = "Points sampled in the half ball (Part II comparison: 200)."


def _occ(id_, short, label, method, show, outputs, description, overrides=None, fixed=None,
         invert=False) -> Preset:
    return Preset(id_, label=label, short=short, fixed={"method": method, **(fixed or {})},
                  show=show, overrides=overrides or {}, outputs=outputs, invert=invert,
                  description=description)


def _samples(default: int, help: str) -> dict:
    return {"samples": {"default": default, "help": help, "optional": False}}


AMBIENT_OCCLUSION = Capability(
    "ambient_occlusion", "stelaevis.occlusion.ambient:ambient_occlusion", kind="scalar",
    group="Occlusion", label="Ambient occlusion family", vtk_class="AmbientOcclusionFilter",
    cli="ao", batch=True, tiles="stelaevis.tiles.capabilities:AMBIENT_OCCLUSION",
    description="Ambient occlusion, sky visibility or volumetric obscurance at every vertex "
                "(Part II), with a decile-clipped grey colour (carvings dark).",
    outputs=(N.VO, N.VO_FRACTION, N.AO_SPHERE, N.AO_HEMISPHERE, N.AO_HEMISPHERE_BFRP,
             N.VO_POSITIVE, N.VO_NEGATIVE, N.SVF, N.PO, N.NO, N.GI, N.OPEN_BORDER, N.GREY,
             N.RGB),
    renamed={"normal": "frame"}, since=_SINCE,
    params=(
        Param("method", "choice", "vo", choices=OCCLUSION_METHODS, gui=False, label="Method",
              help="Method: vo = volumetric obscurance (default; exact unless samples are "
                   "given), vo_exact = the exact VO whatever the samples, ao_sphere / "
                   "ao_hemisphere / ao_hemisphere_bfrp = Crytek "
                   "AO, svf = sky-view factor, po / no = positive / negative openness, gi = "
                   "global illumination; the function also takes a list"),
        _R,
        Param("samples", "int", None, minimum=1, maximum=100000, optional=True,
              none_label="exact", label="Samples",
              help="Samples per vertex. exact (default): vo is the exact VO (no sampling) and "
                   "the other Monte Carlo methods draw 16. A number: the sampled VO of Part II "
                   "and that many samples for ao_* and vo_positive/negative (16 fast, 200 = the "
                   "paper's comparison); ignored by vo_exact"),
        _SEED,
        Param("frame", "choice", None, choices=("bfrp", "vertex"), optional=True,
              none_label="auto", gui=False, label="Frame",
              help="Normal of the local frame: the best-fit plane within r (default) or the "
                   "vertex normal (default for ao_hemisphere)"),
        _AZ,
        _EL,
        Param("lights", "int", 1024, minimum=16, maximum=100000, label="Lights",
              help="Number of distant point lights on a sphere for gi (Part II: 1024 at "
                   "100 m)."),
        Param("light_distance", "float", 1e5, unit="mm", minimum=1.0, maximum=1e9, decimals=0,
              step=1000.0, cli=False, label="Light distance",
              help="Distance of the lights (Part II: 100 m = 1e5 mm)."),
        Param("light_domain", "choice", "sphere", choices=("sphere", "hemisphere"), gui=False,
              label="Light domain", help="gi lights on a sphere (paper) or the upper hemisphere"),
        Param("epsilon", "float", None, optional=True, none_label="auto", minimum=0.0,
              cli=False, gui=False, label="Ray offset",
              help="Ray-origin offset in mean edge lengths (auto: 1e-3)"),
        Param("mask_border", "bool", True, cli=False, gui=False, label="Mask open borders",
              help="Flag vertices within r of an open edge in open_border and leave them out "
                   "of the grey-scale limits"),
        Param("grey", "bool", True, cli=False, gui=False, label="Grey colour",
              help="Add grey (uint8, decile-clipped, carvings dark) and RGB for the first "
                   "method"),
    ),
    presets=(
        _occ("vo", "VO", "Volumetric obscurance (VO)", "vo", ("radius", "samples", "seed"),
             (N.VO, N.VO_FRACTION, N.OPEN_BORDER),
             "Free over solid volume of the ball of radius r around each vertex (plane = 1, "
             "carvings < 1), computed exactly (no sampling, no noise), right up to open "
             "borders; untick exact for the sampled VO of Part II.",
             {"samples": {"default": None, "optional": True, "suggest": 16,
                          "help": "exact (default): the exact VO, no sampling. A number: the "
                                  "sampled VO of Part II with that many line samples (10-16 "
                                  "fast, 200 the paper's comparison)."},
              "seed": {"needs": "samples"}}),
        _occ("vo_sampled", "VO sampled", "VO, sampled (paper)", "vo",
             ("radius", "samples", "seed"), (N.VO, N.VO_FRACTION, N.OPEN_BORDER),
             "The Monte-Carlo VO of Part II: exact segment lengths along line samples through "
             "the ball (the fast preset, for comparisons with the paper).",
             _samples(16, "Line samples through the ball. 10-16 is the paper's fast preset "
                          "(Part II found 10 enough for VO).")),
        _occ("vo_paper", "VO 200", "VO, sampled (paper comparison, 200)", "vo",
             ("radius", "samples", "seed"), (N.VO, N.VO_FRACTION, N.OPEN_BORDER),
             "The Monte-Carlo VO of Part II with the paper's comparison preset of 200 line "
             "samples.",
             _samples(200, "Line samples through the ball (Part II comparison: 200).")),
        _occ("ao_sphere", "AO sphere", "AO, spherical sampling (Crytek)", "ao_sphere",
             ("radius", "samples", "seed"), (N.AO_SPHERE, N.OPEN_BORDER),
             "Fraction of the ball of radius r outside the object (plane = 0.5, carvings "
             "darker).",
             _samples(200, "Points sampled in the ball (Part II comparison: 200).")),
        _occ("ao_hemisphere", "AO hemisphere", "AO, hemisphere on the vertex normal",
             "ao_hemisphere", ("radius", "samples", "seed"), (N.AO_HEMISPHERE, N.OPEN_BORDER),
             "Fraction of the half ball above the vertex normal that is free (plane = 1).",
             _samples(200, _HALF_BALL)),
        _occ("ao_hemisphere_bfrp", "AO hemisphere BFRP", "AO, hemisphere on the best-fit plane",
             "ao_hemisphere_bfrp", ("radius", "samples", "seed"),
             (N.AO_HEMISPHERE_BFRP, N.OPEN_BORDER),
             "As the hemispherical AO, oriented by the best-fit regression plane within r: more "
             "robust than noisy photogrammetric normals.",
             _samples(200, _HALF_BALL)),
        _occ("vo_positive", "VO upper", "VO, upper half ball", "vo_positive",
             ("radius", "samples", "seed"), (N.VO_POSITIVE, N.OPEN_BORDER),
             "Free fraction of the half ball above the best-fit plane (plane = 1).",
             _samples(16, "Line samples through the half ball above the best-fit plane.")),
        _occ("vo_negative", "VO lower", "VO, lower half ball", "vo_negative",
             ("radius", "samples", "seed"), (N.VO_NEGATIVE, N.OPEN_BORDER),
             "Solid fraction of the half ball below the best-fit plane (plane = 1; shown "
             "inverted so that carvings are dark).",
             _samples(16, "Line samples through the half ball below the best-fit plane."),
             invert=True),
        _occ("svf", "SVF", "Sky-view factor (3D)", "svf", ("radius", "azimuths", "elevations"),
             (N.SVF, N.OPEN_BORDER),
             "1 - mean sine of the horizon elevation over 8 azimuths, rays of length r "
             "(plane = 1)."),
        _occ("po", "Openness +", "Positive openness (3D)", "po",
             ("radius", "azimuths", "elevations"), (N.PO, N.OPEN_BORDER),
             "Mean zenith angle to the first blocked direction over 8 azimuths, radians "
             "(plane = pi/2, carvings smaller)."),
        _occ("no", "Openness -", "Negative openness (3D)", "no",
             ("radius", "azimuths", "elevations"), (N.NO, N.OPEN_BORDER),
             "Openness seen from below the surface, radians (plane = pi/2; shown inverted so "
             "that carvings are dark).", invert=True),
        _occ("gi", "GI", "Global illumination", "gi", ("lights", "light_distance"),
             (N.GI, N.OPEN_BORDER),
             "Fraction of 1024 distant lights (sphere of 100 m) visible from each vertex "
             "(plane = 0.5)."),
    ),
)

GREY_MAP = Capability(
    "grey_map", "stelaevis.occlusion.ambient:grey_map", kind="info", accessor=False,
    group="Occlusion", label="Grey map",
    description="Grey levels 0-255 clipped at the lower and upper quantiles (Part II).",
    params=(
        Param("lower", "float", 0.1, minimum=0.0, maximum=1.0, help="Lower clipping quantile"),
        Param("upper", "float", 0.9, minimum=0.0, maximum=1.0, help="Upper clipping quantile"),
        Param("mask", "any", None, optional=True,
              help="Reliable vertices the quantiles are taken over (default all)"),
        Param("invert", "bool", False, help="Flip dark and light"),
    ),
)

_BLEND_SUN = dict(unit="°", minimum=0.0, maximum=360.0, step=5.0)

BLEND = Capability(
    "blend", "stelaevis.occlusion.blend:blend", kind="scalar", group="Occlusion",
    label="Blend (RVT / VAT)", vtk_class="BlendFilter", cli="blend", batch=True,
    description="A stack of visualisation layers blended per vertex (RVT's blender): the VAT "
                "recipe (sky-view factor, positive openness, slope, hillshade; Kokalj & Somrak "
                "2019) or any point arrays with multiply, screen, overlay, soft light, "
                "luminosity or normal modes and opacities.",
    outputs=(N.BLEND, N.SVF, N.PO, N.SLOPE, N.HILLSHADE, N.OPEN_BORDER),
    params=(
        Param("layers", "str", "vat", label="Layers",
              help="'vat' (RVT: svf multiply 25 % 0.7-1, po overlay 50 % 68-93°, slope "
                   "luminosity 50 % 0-50° inverted, hillshade normal 100 % 0-1), or a stack, "
                   "top first: array:mode:opacity[:min:max][:invert],... (modes normal, "
                   "multiply, screen, overlay, soft_light, luminosity; opacity in %; min/max "
                   "in the array's unit, auto = deciles)"),
        _R.but(help="Analysis radius r in mm: ray length of svf/po/no and the best-fit planes "
                    "that slope and hillshade are measured against."),
        _AZ,
        _EL,
        Param("sun_azimuth", "float", 315.0, **_BLEND_SUN, label="Sun azimuth",
              help="Hillshade light azimuth, degrees clockwise from up (RVT: 315°)"),
        Param("sun_elevation", "float", 35.0, **{**_BLEND_SUN, "maximum": 90.0},
              label="Sun elevation",
              help="Hillshade light elevation above the local base plane, degrees (RVT: 35°)"),
        _vec("up", None, "Up of the object X,Y,Z: the hillshade's north (default: the long "
                         "principal axis)", unit=""),
    ),
    presets=(
        Preset("blend_vat", label="Blend: VAT (RVT archaeological)", short="VAT",
               fixed={"layers": "vat"}, show=("radius", "sun_azimuth", "sun_elevation"),
               display=N.BLEND,
               description="RVT's Visualisation for Archaeological Topography on the mesh: "
                           "3D sky-view factor, positive openness, slope and hillshade "
                           "blended per vertex (carvings dark)."),
        Preset("blend_layers", label="Blend layers…", short="Blend",
               show=("layers", "radius"), display=N.BLEND,
               overrides={"layers": {"default": "vo:multiply:50,curvature_color:normal:100"}},
               description="Blend any layers already computed (top first): "
                           "array:mode:opacity[:min:max][:invert]."),
    ),
)

# --- D.o.R. ---------------------------------------------------------------------------------
_FIT_RADIUS = dict(type="float", default=None, optional=True, none_label="auto", unit="mm",
                   minimum=0.05, maximum=200.0, step=0.25, label="Fit radius")
_BASE_SCALE = dict(type="float", default=None, optional=True, none_label="auto", unit="mm",
                    minimum=0.0, maximum=2000.0, step=1.0, label="Base scale")

CURVATURE = Capability(
    "curvature", "stelaevis.dor.curvatures:curvature", kind="scalar", group="D.o.R.",
    label="Curvature tensors", vtk_class="CurvatureFilter", cli="curvature", batch=True,
    description="Principal curvatures and directions, mean/Gaussian curvature, shape index "
                "and curvedness from a quadric or cubic fit within a radius in mm.",
    outputs=(N.K1, N.K2, N.DIR1, N.DIR2, N.MEAN_CURVATURE, N.GAUSS_CURVATURE, N.SHAPE_INDEX,
             N.CURVEDNESS, N.CURVATURE_DERIVATIVE),
    params=(
        Param("radius", **{**_FIT_RADIUS, "minimum": None, "maximum": None},
              help="Fit radius r in mm (Gaussian weights, sigma = r/2). Auto: 3 mean edge "
                   "lengths."),
        Param("method", "choice", "quadric", choices=("quadric", "cubic", "rusinkiewicz"),
              label="Estimator",
              help="Quadric or cubic jets in the radius, or the faster O(F) rusinkiewicz"),
    ),
)

CURVATURE_COLORING = Capability(
    "curvature_coloring", "stelaevis.dor.curvatures:curvature_coloring", kind="scalar",
    group="D.o.R.", label="Curvature colouring (prominent direction)",
    vtk_class="CurvatureColoringFilter", cli="curvature", batch=True,
    tiles="stelaevis.tiles.capabilities:CURVATURE_COLORING",
    description="Relief curvature along the prominent direction, atan-compressed: concave "
                "dark, convex light (D.o.R., Kolomenkin et al. 2011). Run it on an enhanced "
                "surface to colour the enhanced mesh.",
    outputs=(N.CURVATURE_COLOR, N.PROMINENT_CURVATURE),
    renamed={"base_radius": "base_scale"}, since=_SINCE,
    params=(
        Param("radius", **_FIT_RADIUS,
              help="Scale of the cubic curvature fit in mm: about the width of the carved "
                   "strokes. Auto: 3 mean edge lengths."),
        Param("base_scale", **_BASE_SCALE,
              help="Scale of the base surface whose curvature is removed, above the half-width "
                   "of the widest carving. Auto: 10 x the fit radius; 0 keeps the base."),
        Param("lam", "float", None, optional=True, none_label="auto", unit="mm", minimum=1e-6,
              maximum=1e6, step=1.0, label="Contrast (lambda)",
              help="colour = atan(lambda * kappa_p). Auto: 1.5 / P99(|kappa_p|)."),
        Param("colormap", "choice", "grey", choices=("grey", "diverging"), gui=False,
              label="Colour map",
              help="grey: concave dark, convex light; diverging: concave blue, convex red"),
        Param("reuse", "bool", False, cli=False, gui=False, label="Reuse",
              help="Only recompute the colour of an already coloured mesh with the new "
                   "lambda/colormap"),
        Param("method", "choice", "cubic", choices=("cubic", "rusinkiewicz"), gui=False,
              label="Estimator", help="Estimator of II and C: cubic jets or rusinkiewicz"),
    ),
    presets=(Preset("curvature_coloring", short="Curvature colour"),),
)

RELIEF_EDGES = Capability(
    "relief_edges", "stelaevis.dor.edges:relief_edges", kind="lines", group="D.o.R.",
    label="Relief edges (line drawing)", vtk_class="ReliefEdgesFilter", cli="edges",
    batch=True,
    description="Zero crossings of the relief normal curvature across the prominent "
                "direction, as polylines drawn over the shown layer; File ▸ Save line drawing "
                "writes the SVG archaeologists publish.",
    outputs=(N.EDGE_STRENGTH,),
    renamed={"base_radius": "base_scale"}, since=_SINCE,
    params=(
        Param("radius", **_FIT_RADIUS,
              help="Scale of the cubic curvature fit in mm. Auto: 3 median vertex spacings."),
        Param("base_scale", **_BASE_SCALE,
              help="Scale of the base surface removed (relief edges), above the half-width of "
                   "the widest carving. Auto: 10 x the fit radius."),
        Param("threshold", "float", None, optional=True, none_label="auto", unit="1/mm²",
              minimum=0.0, maximum=1e9, decimals=5, label="Threshold",
              help="Minimum edge strength |C(w,w,w)|; hysteresis keeps weaker points "
                   "connected to strong ones. Auto: 4 x the median strength; short chains "
                   "must be up to twice as strong."),
        Param("hysteresis", "vector", (0.5, 1.0), size=2, cli_nargs=True,
              metavar=("LOW", "HIGH"), gui=False, label="Hysteresis",
              help="Fractions (low, high) of the threshold"),
        Param("min_length", "float", None, optional=True, none_label="auto", unit="mm",
              minimum=0.0, maximum=1000.0, label="Minimum length",
              help="Chains shorter than this are dropped. Auto: the fit radius."),
        Param("kind", "choice", "relief", choices=("relief", "ridges", "valleys", "demarcating"),
              label="Lines",
              help="Relief edges (CVPR 2009), ridges, valleys or demarcating curves "
                   "(SIGGRAPH Asia 2008)."),
        Param("method", "choice", "cubic", choices=("cubic", "rusinkiewicz"), gui=False,
              label="Estimator", help="Curvature estimator (rusinkiewicz: faster O(F))"),
    ),
    presets=(Preset("relief_edges", short="Relief edges"),),
)

ENHANCE = Capability(
    "enhance", "stelaevis.dor.enhancement:enhance", kind="surface", group="D.o.R.",
    label="Enhancement (prominent bilateral + inverse flow)", vtk_class="EnhancementFilter",
    cli="enhance", batch=True,
    description="Removes scanning noise along the carvings and sharpens eroded features; "
                "gives a new surface that the other methods can colour.",
    outputs=(N.ENHANCE_DISPLACEMENT,),
    params=(
        Param("sigma", "float", None, optional=True, none_label="auto", unit="mm", minimum=0.01,
              maximum=100.0, step=0.1, label="Spatial sigma",
              help="sigma_c in mm (neighbourhood 2 sigma_c); sigma_s = 0.5 sigma_c and "
                   "sigma_p = 0.4 sigma_c (IJCV 2011). Auto: 1.3 mean edge lengths."),
        Param("iterations", "int", 5, minimum=1, maximum=100, label="Iterations",
              help="Maximum outer iterations (bilateral step + sharpening flow)."),
        Param("flow_step", "float", None, optional=True, none_label="auto", unit="mm²",
              gui=False, label="Flow step", help="Inverse-flow time of one iteration"),
        Param("flow_time", "float", None, optional=True, none_label="auto", unit="mm²",
              gui=False, label="Flow time",
              help="Total inverse-flow time (auto: r²/8, r the fit radius)"),
        Param("max_displacement", "float", None, optional=True, none_label="auto", unit="mm",
              gui=False, label="Maximum displacement",
              help="Bound on any vertex's displacement (auto: 0.5 sigma)"),
        Param("tol", "float", 0.01, cli=False, gui=False, label="Tolerance",
              help="Stop when the energy grows by less than this fraction in an iteration"),
        Param("bilateral_only", "bool", False, label="Denoise only (no sharpening)",
              help="Only the bilateral steps, no inverse curvature flow."),
        Param("bilateral_iterations", "int", 1, gui=False,
              label="Bilateral iterations", help="Bilateral denoising passes before the flow"),
        Param("radius", "float", None, optional=True, none_label="auto", unit="mm", cli=False,
              gui=False, label="Fit radius",
              help="Fit radius of the curvature and the prominent field (auto: 3 mean edge "
                   "lengths)"),
    ),
    presets=(Preset("enhance", short="Enhanced"),),
)

# --- relief ---------------------------------------------------------------------------------
EXTRACT_RELIEF = Capability(
    "extract_relief", "stelaevis.relief.extraction:extract_relief", kind="scalar",
    group="Relief", label="Relief extraction (height over the base)",
    vtk_class="ReliefExtractionFilter", cli="relief", batch=True,
    tiles="stelaevis.tiles.capabilities:EXTRACT_RELIEF",
    description="Height over a smoothed base by global least squares; relief separated by a "
                "two-component Gaussian mixture (Zatzarinni et al. 2009).",
    outputs=(N.RELIEF_HEIGHT, N.RELIEF_MASK, N.RELIEF_REGION),
    params=(
        Param("base_scale", "float", None, optional=True, none_label="auto", unit="mm",
              minimum=0.1, maximum=1000.0, step=0.5, suggest=8.0, label="Base scale",
              help="Gaussian scale of the base normals in mm: at least the half-width of the "
                   "widest relief element. Auto: chosen from the data (scale-space of the "
                   "relief height, recorded in relief_info)."),
        Param("mode", "choice", "auto", choices=("auto", "raised", "sunken"), label="Relief",
              help="Raised or sunken (carved) relief; auto detects it."),
        Param("min_area", "float", None, optional=True, none_label="auto", unit="mm²",
              minimum=0.0, maximum=1e6, label="Minimum region area",
              help="Regions smaller than this are removed. Auto: a disc of radius 1.5 mean "
                   "edges."),
        Param("two_pass", "bool", True, cli="--single-pass", gui=False, label="Two passes",
              help="Run a second pass that leaves the relief out of the base normals"),
        Param("adaptive", "bool", True, cli=False, gui=False, label="Adaptive scale",
              help="Per-vertex base scale near open borders and curved bases"),
        Param("covariance", "choice", "auto", choices=("auto", "tied", "full"), gui=False,
              label="Mixture variances",
              help="auto (full when the relief's depths spread widely), tied (clean plateaus) "
                   "or full (carvings of many depths on a rough surface)"),
        Param("local_reference", "bool", True, cli=False, gui=False, label="Local reference",
              help="In pass 2, subtract the local base level"),
        Param("crease_angle", "float", 30.0, optional=True, none_label="none", unit="°",
              minimum=0.0, maximum=180.0, cli=False, gui=False, label="Crease angle",
              help="Sharp edges between faces of a squared block (None: no crease test)"),
        Param("solver", "choice", "auto", choices=("auto", "amg", "direct", "cg"), cli=False,
              gui=False, label="Solver", help="Linear solver of the height integration"),
        Param("seed", "int", 0, cli=False, gui=False, label="Seed",
              help="Seed of the area-weighted resampling fed to the mixture"),
        Param("method", "choice", "hysteresis", choices=("hysteresis", "mixture"),
              label="Threshold",
              help="hysteresis (mixture seeds grown to 3 base scatters; default) or mixture "
                   "(the D.o.R. two-Gaussian cut alone)"),
        Param("third_pass", "bool", True, cli="--no-third-pass", gui=False, label="Third pass",
              help="Leave the grown relief out of a third base where pass 2 left it in: truer "
                   "depths of wide carvings and of carvings next to holes; about 1.4x "
                   "the time on a large scan whose carvings cover the face"),
        Param("plateaus", "bool", True, cli="--no-plateaus", gui=False,
              label="Wide shallow plateaus",
              help="Test wide shallow relief that no seed reached at larger base scales "
                   "(with the third pass) and keep the flat-bottomed areas whose depth holds "
                   "(weathered stones); each tested scale is a further base over the whole "
                   "mesh (about 1.3x the time on 1 M vertices)"),
    ),
    presets=(Preset("extract_relief", short="Relief", colormap="coolwarm"),),
)

_AXIS_PARAMS = (
    Param("method", "choice", "normals", choices=("normals",), cli=False, gui=False,
          label="Method", help="Initial estimate from the normal lines (the only method)"),
    Param("refine", "bool", True, cli="--no-refine", label="Refine by circular sections",
          help="Refine the normal-line estimate by fitting circles to sections."),
    Param("normal_radius", "float", None, optional=True, none_label="auto", unit="mm",
          gui=False, label="Normal radius",
          help="Radius of the best-fit planes used as normals (auto: 3 mean edges; 0: vertex "
               "normals)"),
    _vec("up", None, "Rough rim direction in the input frame (default: the wider end up)",
         unit="", cli_nargs=True, metavar=("X", "Y", "Z")),
)

SHERD_AXIS = Capability(
    "sherd_axis", "stelaevis.relief.axis:sherd_axis", kind="surface", group="Relief",
    label="Sherd axis and drawing position", vtk_class="SherdAxisFilter", cli="axis",
    description="Rotation axis of an axially symmetric sherd from its normal lines, refined by "
                "circular sections; the sherd placed axis vertical, rim up.",
    params=_AXIS_PARAMS,
    presets=(Preset("sherd_axis", short="Sherd in drawing position", outputs=()),),
)

FIT_AXIS = Capability(
    "fit_axis", "stelaevis.relief.axis:fit_axis", kind="info", group="Relief", lazy=False,
    label="Rotation axis of a sherd",
    description="Rotation axis of an axially symmetric fragment and its error estimates.",
    params=_AXIS_PARAMS + (
        Param("min_condition", "float", 3.0, help="Ill-posedness limit lambda_1 / lambda_0"),
        Param("min_position_condition", "float", 0.002,
              help="Ill-posedness limit of the axis position"),
        Param("max_angle_error", "float", 2.0, unit="°",
              help="Largest accepted uncertainty of the refined direction"),
        Param("section_step", "float", None, optional=True, none_label="auto", unit="mm",
              help="Height of the section bins (auto: max(2 x mean edge, height / 60))"),
    ),
)

RELIEF_TABLE = Capability(
    "relief_table", "stelaevis.relief.extraction:relief_table", kind="info", group="Relief",
    lazy=False, label="Relief region table",
    description="The region table recorded by extract_relief on its output mesh.",
)

# --- measurement ----------------------------------------------------------------------------
CROSS_SECTION = Capability(
    "cross_section", "stelaevis.measure.section:cross_section", kind="lines",
    group="Measurement", label="Cross-section", vtk_class="CrossSectionFilter", cli="section",
    description="Cut a mesh with a plane into ordered polylines: a true-scale profile.",
    outputs=(N.SECTION_U, N.SECTION_V),
    params=(
        _vec("origin", REQUIRED, "A point of the plane X,Y,Z", initial=(0.0, 0.0, 0.0)),
        _vec("normal", REQUIRED, "Plane normal NX,NY,NZ", unit="", metavar="NX,NY,NZ",
             initial=(0.0, 0.0, 1.0)),
        _vec("up", None, "Direction shown upward in the profile (default +z, or +y for a "
                         "horizontal plane)", unit=""),
    ),
)

SECTION_FROM_LINE = Capability(
    "section_from_line", "stelaevis.measure.section:section_from_line", kind="lines",
    group="Measurement", lazy=False, label="Section along a line", cli="section",
    description="Section along a line drawn in a view: the plane through p0, p1 containing "
                "the viewing direction.",
    renamed={"view_dir": "view_direction"}, since=_SINCE,
    params=(
        _vec("p0", REQUIRED, "Start of a line drawn in a view, X,Y,Z (with --p1 and --view)",
             positional=True),
        _vec("p1", REQUIRED, "End of the line, X,Y,Z", positional=True),
        _vec("view_direction", None, "Viewing direction DX,DY,DZ (from the eye into the scene)",
             unit="", cli="--view", metavar="DX,DY,DZ", positional=True),
        Param("clip", "bool", True, cli=False,
              help="Keep only the part of the cut between p0 and p1"),
    ),
)

PROJECT = Capability(
    "project", "stelaevis.measure.projection:project", kind="raster", group="Measurement",
    label="Orthographic projection", vtk_class="ProjectionFilter", cli="project", batch=True,
    description="Orthographic DEM / mask / layer rasters of the principal sides at a stated "
                "pixel size.",
    params=(
        Param("pixel", "float", 0.5, unit="mm", label="Pixel size",
              help="Pixel size, mm/pixel (0.5 mm = 20 px/cm)"),
        Param("sides", "str", "four", label="Sides",
              help="'all' (6), 'four' (front, back, left, right), 'none' or a comma list of "
                   "front,back,left,right,top,bottom,best (best: the side with the most "
                   "relief)"),
        Param("directions", "any", None, optional=True, cli=False, label="Directions",
              help="Extra viewing directions (3-vectors)"),
        Param("layer", "any", None, optional=True, cli=False, label="Layers",
              help="Point array(s) to project (vo, curvature_color, relief_mask, RGB...)"),
        Param("margin_px", "int", 2, cli="--margin", label="Margin",
              help="Empty pixels around the object"),
        _vec("up", None, "Up hint X,Y,Z (sign of e1; image up of the extra directions)",
             unit=""),
        _vec("front", None, "Outward normal of the front face, X,Y,Z", unit=""),
    ),
)

ROLLOUT = Capability(
    "rollout", "stelaevis.measure.rollout:rollout", kind="raster", group="Measurement",
    label="Rollout (unrolled surface)", cli="rollout",
    description="Unroll the surface around an axis onto a cylinder, a cone or a prism's "
                "developed section: rasters of any layer at a stated pixel size, with per-pixel "
                "areal and linear distortion, the seam where there is least relief.",
    params=(
        Param("surface", "choice", "auto", choices=("auto", "cylinder", "cone", "prism"),
              label="Surface",
              help="Developable reference: auto (a prism when the section's radius varies "
                   "> 4 %, a cone when it tapers > 1°, else a cylinder), cylinder, cone, prism"),
        Param("pixel", "float", 0.5, unit="mm", minimum=1e-3, maximum=100.0, step=0.1,
              decimals=3, label="Pixel size", help="Pixel size of the developed plane, mm/pixel"),
        Param("layer", "any", None, optional=True, cli=False, label="Layers",
              help="Point array(s) rolled out (vo, blend, curvature_color, RGB...)"),
        _vec("axis_point", None, "A point of the axis X,Y,Z (with --axis-direction; default: "
                                 "fitted)"),
        _vec("axis_direction", None, "Axis direction DX,DY,DZ (image up; default: the "
                                     "sherd-axis fit, or the long principal axis for a "
                                     "prism)", unit="", metavar="DX,DY,DZ"),
        _vec("up", None, "Up hint X,Y,Z: the fitted axis is turned toward it (default: the "
                         "rim for the sherd-axis fit, else +z or +y)", unit=""),
        Param("seam", "float", None, optional=True, none_label="least relief", unit="°",
              label="Seam angle",
              help="Seam angle about the axis, degrees from e1 (default: where there is "
                   "least relief)"),
        Param("max_stretch", "float", None, optional=True, none_label="keep all",
              minimum=1.0, label="Max stretch",
              help="Drop triangles whose linear distortion exceeds this (1.05 = 5 %)"),
        Param("margin_px", "int", 2, cli="--margin", minimum=0, label="Margin",
              help="Empty pixels around the development"),
    ),
)

ORIENT = Capability(
    "orient", "stelaevis.measure.orientation:orient", kind="surface", group="Measurement",
    label="Orient (long axis up, carved side to the front)", vtk_class="OrientFilter",
    cli="orient", batch=True, gui=True,
    description="Move the mesh into its object frame: x right, y up (the long axis, or the "
                "normal of a flat base), z the outward normal of the side carrying the most "
                "relief; every choice recorded in field data 'orientation'.",
    params=(
        _vec("up", None, "Up direction X,Y,Z (default: the long axis, a flat base's normal; "
                         "sign from the base or the input's +z/+y)", unit=""),
        _vec("front", None, "Outward normal of the front side X,Y,Z (default: the side of the "
                            "largest relief score)", unit=""),
        Param("layer", "str", None, optional=True, none_label="relief", label="Score layer",
              help="Point array whose spread scores the sides (e.g. vo); default: the RMS of "
                   "each side's high-passed DEM"),
        Param("detail", "float", None, optional=True, none_label="auto", unit="mm",
              minimum=0.001, label="Detail scale",
              help="Sigma of the relief score's low-pass, mm (auto: 2 % of the longest "
                   "extent)"),
    ),
)

PLATE = Capability(
    "plate", "stelaevis.measure.plate:plate", kind="document", group="Documents",
    label="Publication plate", cli="plate", lazy=True,
    description="The standard views (6, or 8 with the obliques) in the unfolded arrangement at "
                "a true scale on paper, with scale bar, up arrow, name and provenance: vector "
                "PDF and SVG with the rasters embedded at the stated DPI, a TIFF, a JSON record.",
    params=(
        Param("path", "str", None, optional=True, positional=True, cli=False, gui=False,
              help="Write the plate there (.pdf, .svg or .tif: the stem of every file)"),
        Param("layers", "any", ("vo", "curvature_color"), cli=False, label="Layers",
              help="Point arrays shown, one set of sheets each; vo and curvature_color are "
                   "computed when missing"),
        Param("views", "choice", "six", choices=("six", "eight", "four", "front"),
              label="Views", help="six (front, sides, back, top, bottom), eight (and the two "
                                  "front obliques), four, front"),
        Param("scale", "float", 0.5, minimum=1e-4, maximum=100.0, label="Scale",
              help="Paper mm per object mm: 1 = 1:1, 0.5 = 1:2, 0.2 = 1:5"),
        Param("paper", "choice", "A4", choices=("A5", "A4", "A3", "A2", "A1", "A0", "letter",
                                                "legal", "tabloid"), label="Paper",
              help="Paper size"),
        Param("orientation", "choice", "auto", choices=("auto", "portrait", "landscape"),
              label="Orientation", help="Sheet orientation (auto: the arrangement on one "
                                        "sheet if it fits, else fewer sheets)"),
        Param("dpi", "float", 300.0, minimum=10.0, maximum=2400.0, label="DPI",
              help="Resolution of the embedded rasters on paper (object pixel = 25.4 / dpi / "
                   "scale mm)"),
        Param("lines", "bool", False, label="Line drawing",
              help="Overlay the visible relief edges"),
        _vec("up", None, "Up direction X,Y,Z (default: stelaevis orient's choice)", unit=""),
        _vec("front", None, "Outward normal of the front X,Y,Z (default: the side of most "
                            "relief)", unit=""),
        Param("name", "str", None, optional=True, label="Object name",
              help="Name printed on the sheets (default: the file's stem)"),
        Param("overwrite", "bool", False, cli=False, gui=False,
              help="Replace existing files"),
    ),
)

TRACE = Capability(
    "trace", "stelaevis.measure.tracing:trace", kind="document", group="Documents",
    label="Tracing of relief regions", cli="trace", lazy=True,
    description="The outlines of the relief regions (or of any 0/1 mask layer) as closed black "
                "lines in an orthographic view of the side they face, at a true scale, "
                "optionally filled and with the relief-edge lines inside, the object's "
                "silhouette, a scale bar and a caption with the provenance: SVG (1 user unit "
                "= 1 paper mm), PNG at the stated dpi, JSON record.",
    params=(
        Param("path", "str", None, optional=True, positional=True, cli=False, gui=False,
              help="Write the tracing there (.svg: the stem of the .svg, .png and .json)"),
        Param("layer", "str", N.RELIEF_MASK, label="Mask layer",
              help="The 0/1 point array traced (relief_mask: the outline follows the relief "
                   "height's threshold crossing; computed with extract_relief's defaults when "
                   "missing on the command line)"),
        Param("side", "choice", "best", choices=("best", "front", "back", "left", "right",
                                                 "top", "bottom"), label="View",
              help="best: the direction facing the kept regions (their outlines' vector "
                   "area); or a principal side"),
        _vec("direction", None, "Viewing direction DX,DY,DZ (overrides --side)", unit="",
             metavar="DX,DY,DZ"),
        _vec("up", None, "Image up X,Y,Z (default +z, or +y when looking along z)", unit=""),
        Param("scale", "float", None, optional=True, none_label="auto", minimum=1e-4,
              maximum=100.0, label="Scale",
              help="Paper mm per object mm (1 = 1:1, 0.5 = 1:2). Auto: the largest of 10:1 "
                   "... 1:1000 at which the drawing fits A4"),
        Param("dpi", "float", 300.0, minimum=10.0, maximum=2400.0, label="DPI",
              help="Resolution of the PNG on paper (object pixel 25.4 / dpi / scale mm; the "
                   "outlines are simplified at half a pixel)"),
        Param("mm_per_pixel", "float", None, optional=True, none_label="from dpi", unit="mm",
              minimum=1e-4, maximum=1000.0, label="Pixel size",
              help="Object mm per PNG pixel instead of --dpi"),
        Param("fill", "choice", "none", choices=("none", "grey", "hatch"), label="Fill",
              help="Fill of the regions"),
        Param("lines", "choice", "none", choices=("none", "relief", "valleys", "ridges"),
              label="Inner lines",
              help="relief_edges lines of that kind (its defaults) drawn inside the regions"),
        Param("outline", "bool", True, cli="--no-outline", label="Object outline",
              help="Draw the object's silhouette (thin grey); the drawing covers the object"),
        Param("largest", "int", None, optional=True, none_label="all", minimum=1,
              maximum=1_000_000, label="Largest regions",
              help="Keep only this many regions, the largest by surface area"),
        Param("min_area", "float", None, optional=True, none_label="all", unit="mm²",
              minimum=0.0, maximum=1e9, label="Minimum area",
              help="Keep only regions of at least this surface area"),
        Param("name", "str", None, optional=True, label="Object name",
              help="Name printed in the caption (default: the file's stem)"),
        Param("overwrite", "bool", False, cli=False, gui=False, help="Replace existing files"),
    ),
)

_REFERENCE = Param("reference", "choice", "plane", choices=("plane", "quadric"),
                   label="Reference",
                   help="Reference surface fitted around the region (quadric for curved stones)")
_RING = Param("ring", "float", None, optional=True, none_label="auto", unit="mm", minimum=0.0,
              label="Ring width",
              help="Width of the annulus of uncarved vertices used for the fit (auto: 1.5 x "
                   "the region's width)")
_MASK = dict(type="any", default=REQUIRED, positional=True, cli=False, gui=False)


def _measure(name: str, label: str, description: str, params=(), cli=None, kind="measurement",
             **kw) -> Capability:
    return Capability(name, f"stelaevis.measure.measurements:{name}", kind=kind,
                      group="Measurement", lazy=False, label=label, description=description,
                      params=params, cli=cli, **kw)


VOLUME = _measure(
    "volume", "Volume", "Enclosed volume of a closed mesh (mm³), with a watertightness check.",
    cli="measure volume",
    params=(
        Param("allow_open", "bool", False,
              help="Cap each hole with a fan to its centroid instead of refusing"),
        Param("plane", "any", None, optional=True, cli=False,
              help="(origin, normal): the volume between the surface and this plane instead"),
    ),
)
GEODESIC_DISTANCE = _measure(
    "geodesic_distance", "Geodesic distance",
    "Geodesic distance between two surface points, with its path on the surface.",
    cli="measure distance",
    params=(
        Param("a", help=f"First point ({_POINT} in mm)", **_MASK),
        Param("b", help=f"Second point ({_POINT} in mm)", **_MASK),
        Param("method", "choice", "exact", choices=("exact", "heat"), label="Method",
              help="Geodesic method: exact (edge-flip polyhedral geodesic) or heat (heat "
                   "method, ~1% near the source)"),
        Param("path", "bool", True, cli=False, help="Also return the path on the surface"),
        Param("t_coef", "float", 1.0, cli=False, help="Heat-method time coefficient"),
        Param("fallback", "bool", True, cli="--no-fallback",
              help="When the exact solver rejects the mesh (non-manifold), answer with the "
                   "heat method (or the graph distance), named in the record"),
    ),
)
EUCLIDEAN_DISTANCE = _measure(
    "euclidean_distance", "Distance", "Straight-line distance between two surface points, mm.",
    cli="measure distance",
    params=(
        Param("a", help=f"First point ({_POINT} in mm)", **_MASK),
        Param("b", help=f"Second point ({_POINT} in mm)", **_MASK),
        Param("snap", "bool", True, cli=False,
              help="Move points to the closest surface point first"),
    ),
)
CARVING_DEPTH = _measure(
    "carving_depth", "Carving depth",
    "Carving depth at a point, or over a region, relative to a robust local reference (mm).",
    cli="measure depth", renamed={"point_or_mask": "region"}, since=_SINCE,
    params=(
        Param("region", help="The region (array name or per-vertex mask), or a vertex id or "
                             "point", **_MASK),
        _REFERENCE,
        # the CLI's --at mode has its own 10 mm default (not the function's 'at least 8 edges')
        Param("radius", "float", None, optional=True, none_label="auto", unit="mm", cli=False,
              help="Point mode: support radius of the reference fit (auto: 10 mm, at least 8 "
                   "edges)"),
        _RING,
        Param("loss", "choice", None, choices=("huber", "tukey"), optional=True, cli=False,
              help="IRLS weights (auto: tukey at a point, huber for regions)"),
    ),
)
CARVING_VOLUME = _measure(
    "carving_volume", "Carving volume",
    "Volume of material removed by a carving (mm³), relative to a fitted reference surface.",
    cli="measure carving-volume", renamed={"region_mask": "region"}, since=_SINCE,
    params=(
        Param("region", help="The carved region (array name or per-vertex mask)", **_MASK),
        _REFERENCE,
        _RING,
        Param("loss", "choice", "huber", choices=("huber", "tukey"), cli=False,
              help="IRLS weights of the robust fit"),
    ),
)
REGION_AREA = _measure(
    "region_area", "Region area", "Surface area of a selected region, mm².",
    cli="measure area", renamed={"mask": "region"}, since=_SINCE,
    params=(Param("region", help="Point-array name or per-vertex mask (non-zero = selected)",
                  **_MASK),),
)
GEODESIC_FIELD = _measure(
    "geodesic_field", "Geodesic distance field",
    "Heat-method geodesic distance (mm) from a source to every vertex.", kind="scalar",
    outputs=(N.GEODESIC_DISTANCE,),
    params=(
        Param("source", help=f"Source vertex id(s) or point(s) ({_POINT})", **_MASK),
        Param("t_coef", "float", 1.0, help="Heat-method time coefficient"),
    ),
)
DEPTH_MAP = _measure(
    "depth_map", "Depth map", "Point array depth (mm below the reference fitted around a "
                              "region).", kind="scalar", outputs=(N.DEPTH,),
    renamed={"mask": "region"}, since=_SINCE,
    params=(
        Param("region", help="The region (array name or per-vertex mask)", **_MASK),
        _REFERENCE,
        _RING,
        Param("loss", "choice", "huber", choices=("huber", "tukey"),
              help="IRLS weights of the robust fit"),
    ),
)

# --- helpers the desktop app checks for (documents, samples) --------------------------------
SAVE_MEASUREMENTS = Capability(
    "save_measurements", "stelaevis.measure.measurements:save_measurements", kind="document",
    group="Measurement", accessor=False, lazy=False, label="Save measurements",
    description="Write measurement records to .json or .csv.",
    params=(Param("path", "str", REQUIRED, positional=True, help="The .json or .csv file"),
            Param("overwrite", "bool", False, help="Replace an existing file")),
)
PLOT_PROFILE = Capability(
    "plot_profile", "stelaevis.measure.section:plot_profile", kind="document",
    group="Measurement", accessor=False, lazy=False, label="Plot a profile",
    description="Plot a section profile at true scale (and its relief profile).",
    params=(
        Param("path", "str", None, optional=True, positional=True,
              help="Save the figure there (PNG, PDF, SVG...)"),
        Param("ax", "any", None, optional=True, help="Matplotlib axes to draw into"),
        Param("relief", "bool", None, optional=True, help="Draw the relief profile"),
        Param("title", "str", None, optional=True, help="Figure title"),
        Param("overwrite", "bool", False, help="Replace an existing file"),
    ),
)
LINES_TO_SVG = Capability(
    "lines_to_svg", "stelaevis.dor.edges:lines_to_svg", kind="document", group="D.o.R.",
    accessor=False, lazy=False, label="SVG line drawing",
    description="Orthographic, true-scale SVG line drawing of 3-D polylines.",
    params=(
        Param("path", "str", REQUIRED, positional=True, help="The .svg file"),
        Param("view", "any", "front",
              help="front/back/left/right/top/bottom or a viewing direction"),
        Param("up", "any", None, optional=True, help="Image up hint"),
        Param("scale", "float", 1.0, help="Paper mm per object mm (1 = 1:1, 0.2 = 1:5)"),
        Param("mesh", "any", None, optional=True,
              help="The surface the lines lie on (its frame fixes the named views)"),
        Param("cull_back", "bool", True, help="Drop segments facing away from the viewer"),
        Param("stroke", "vector", (0.1, 0.5), size=2, unit="mm",
              help="Stroke widths (min, max) in paper mm"),
        Param("margin", "float", 5.0, unit="mm", help="Paper margin"),
        Param("scale_bar", "bool", True, help="Draw a labelled scale bar"),
        Param("overwrite", "bool", False, help="Replace an existing file"),
    ),
)
LOAD_SAMPLE = Capability(
    "load_sample", "stelaevis.samples:load", kind="surface", inputs=0, accessor=False,
    lazy=False, group="Files", label="Open a sample",
    description="Read a committed sample mesh in mm, with its ground truth.",
    params=(Param("name", "choice", REQUIRED, positional=True,
                  choices=("stela_closed", "stela_open", "relief", "sherd"),
                  help="The sample"),),
)

RELIGHT = Capability(
    "relight_to_folder", "stelaevis.relight.files:relight_to_folder", kind="document",
    group="Relighting", label="Raking-light stack and virtual RTI", cli="relight",
    description="Orthographic raking-light renders of a side at a stated pixel size, Lambert "
                "shading with ray-traced cast shadows, written as a multi-page TIFF stack, PNG "
                "images, an .lp light file, a PTM (.ptm) and an HSH (.rti) reflectance model "
                "and the JSON provenance.",
    params=(
        Param("folder", "str", REQUIRED, positional=True, cli=False, gui=False,
              label="Output folder", help="Folder the files are written to (created)"),
        Param("pixel", "float", 0.2, unit="mm", minimum=1e-4, label="Pixel size",
              help="Pixel size, mm/pixel"),
        Param("stem", "str", None, optional=True, label="File stem",
              help="File-name stem (default: <input stem>_<side>)"),
        Param("side", "choice", "front",
              choices=("front", "back", "left", "right", "top", "bottom"), label="Side",
              help="The principal side rendered (PCA frame, as stelaevis project)"),
        Param("azimuths", "int", 16, minimum=1, maximum=360, label="Azimuths",
              help="Light azimuths per elevation, evenly spaced, clockwise from image up"),
        Param("elevations", "any", (10.0, 25.0), cli=False, gui=False, unit="degree",
              label="Elevations", help="Light elevations above the image plane, degrees"),
        Param("shadows", "bool", True, cli="--no-shadows", label="Cast shadows",
              help="Trace cast shadows toward each light"),
        Param("ptm_format", "choice", "LRGB", choices=("LRGB", "RGB"), label="PTM format",
              help="PTM colour layout"),
        Param("hsh_order", "int", 3, minimum=2, maximum=3, label="HSH order",
              help="Order of the hemispherical harmonics fit (2: 4 terms, 3: 9 terms)"),
        Param("tiff_dtype", "choice", "uint16", choices=("uint16", "uint8", "float32"),
              label="TIFF type", help="Sample type of the TIFF stack"),
        Param("overwrite", "bool", False, cli=False, gui=False,
              help="Replace existing files of the same names"),
    ),
)

_SIDES = ("front", "back", "left", "right", "top", "bottom")
_SIDE = Param("side", "choice", "front", choices=_SIDES, label="Side",
              help="The principal side (PCA frame, as stelaevis project) whose raster frame "
                   "the azimuth and elevation are in")
_LIGHT = _vec("light", None, "World direction toward the light, X,Y,Z (replaces azimuth and "
              "elevation; the desktop app fills it from the viewer's light)", unit="",
              metavar="LX,LY,LZ", none_label="from azimuth/elevation")
_LIGHT_AZ = Param("azimuth", "float", 315.0, unit="degree", minimum=0.0, maximum=360.0,
                  label="Azimuth",
                  help="Light azimuth, degrees clockwise from image up in the side's raster "
                       "frame (315 = upper left)")
_LIGHT_EL = Param("elevation", "float", 45.0, unit="degree", minimum=0.0, maximum=90.0,
                  label="Elevation", help="Light elevation above the side's image plane, "
                                          "degrees")

RELIGHT_STACK = Capability(
    "relight", "stelaevis.relight.render:render", kind="raster", group="Relighting",
    label="Raking-light renders", vtk_class="RelightFilter", lazy=False,
    description="Orthographic raking-light renders of a side at a stated pixel size (Lambert "
                "shading, ray-traced cast shadows): a Stack of images and their lights "
                "(mesh.stelaevis.relight; stelaevis.relight is the package).",
    params=(
        Param("pixel", "float", 0.2, unit="mm", minimum=1e-4, label="Pixel size",
              help="Pixel size, mm/pixel"),
        Param("side", "choice", "front", choices=_SIDES, label="Side",
              help="The principal side rendered (PCA frame, as stelaevis project)"),
        Param("azimuths", "any", 16, label="Azimuths",
              help="Light azimuths: a count evenly spaced from 0°, or degrees clockwise from "
                   "image up"),
        Param("elevations", "any", (10.0, 25.0), unit="degree", label="Elevations",
              help="Light elevations above the image plane, degrees (elevation-major stack)"),
        Param("azimuth", "float", None, optional=True, unit="degree", label="Azimuth",
              help="A single light's azimuth instead of the grid (with elevation)"),
        Param("elevation", "float", None, optional=True, unit="degree", label="Elevation",
              help="A single light's elevation instead of the grid (with azimuth)"),
        Param("lights", "any", None, optional=True, label="Lights",
              help="Explicit (azimuth, elevation) pairs in degrees instead of the grid"),
        Param("shadows", "bool", True, label="Cast shadows",
              help="Trace cast shadows toward each light"),
        Param("ambient", "float", 0.0, minimum=0.0, maximum=1.0, label="Ambient",
              help="Fraction of the albedo added uniformly (0: shadows are black)"),
        Param("albedo", "any", "auto", label="Albedo",
              help="'auto' (vertex colours RGB if present, else 1), a point array, a constant "
                   "or None"),
        Param("normals", "choice", "vertex", choices=("vertex", "face"), label="Normals",
              help="Interpolated vertex normals (smooth) or the hit face's normal (flat)"),
        _vec("direction", None, "A viewing direction instead of the side, DX,DY,DZ", unit="",
             metavar="DX,DY,DZ"),
        _vec("up", None, "Up hint X,Y,Z (sign of e1; image up of a direction)", unit=""),
        _vec("front", None, "Outward normal of the front face, X,Y,Z", unit=""),
        Param("margin_px", "int", 2, minimum=0, label="Margin",
              help="Empty pixels around the object"),
        Param("layer", "any", None, optional=True, label="Layers",
              help="Point array(s) projected into the view as well (e.g. carved_mask)"),
    ),
)

EXAGGERATED_SHADING = Capability(
    "exaggerated_shading_layer", "stelaevis.relight.shading:exaggerated_shading_layer",
    kind="scalar", group="Relighting", label="Exaggerated shading (per vertex)",
    vtk_class="ExaggeratedShadingFilter", cli="exaggerated-shading", batch=True,
    description="Multi-scale exaggerated shading (Rusinkiewicz, Burns & DeCarlo 2006) as a "
                "per-vertex layer: normals smoothed at several scales in mm, the light made "
                "grazing to each coarser scale; in the desktop app it follows the viewer's "
                "light.",
    outputs=(N.EXAGGERATED_SHADING,),
    params=(
        _LIGHT, _LIGHT_AZ, _LIGHT_EL, _SIDE,
        Param("scales", "vector", (0.5, 1.0, 2.0, 4.0, 8.0), unit="mm", metavar="S1,S2,...",
              label="Scales", help="Smoothing sigmas of the normals, mm, increasing (about "
                                   "the stroke width up to the stone's undulation)"),
        Param("exaggeration", "float", 5.0, minimum=0.01, maximum=100.0, step=0.5,
              label="Exaggeration",
              help="a: 1 = plain cosines, larger = harder, toon-like transitions"),
        Param("detail", "float", 0.5, minimum=0.0, maximum=4.0, step=0.1, label="Detail",
              help="b: pass weights proportional to sigma^-b (larger = more fine detail)"),
        Param("base", "float", 0.25, minimum=0.0, maximum=1.0, step=0.05, label="Base coat",
              help="Weight of the base coat (the most smoothed normals under the real light)"),
        Param("name", "str", N.EXAGGERATED_SHADING, gui=False, filter=False, cli=False,
              label="Array name", help="The point array written"),
    ),
    presets=(Preset("exaggerated_shading_layer", short="Exaggerated shading",
                    show=("light", "azimuth", "elevation", "side", "exaggeration", "detail",
                          "base"),
                    overrides={"light": {"gui": True}}),),
)

RADIANCE_SCALING = Capability(
    "radiance_scaling_layer", "stelaevis.relight.shading:radiance_scaling_layer",
    kind="scalar", group="Relighting", label="Radiance scaling (per vertex)",
    vtk_class="RadianceScalingFilter", cli="radiance-scaling", batch=True,
    description="Curvature-driven radiance scaling (Vergne et al. 2010) of the Lambert shading "
                "as a per-vertex layer: on convex parts bright shading is brightened and dark "
                "shading darkened, on concave parts the reverse; in the desktop app it follows "
                "the viewer's light.",
    outputs=(N.RADIANCE_SCALING,),
    params=(
        _LIGHT, _LIGHT_AZ, _LIGHT_EL, _SIDE,
        Param("gamma", "float", 1.0, minimum=0.0, maximum=20.0, step=0.25, label="Strength",
              help="gamma >= 0: the shading is scaled by up to exp(+-gamma k) (0 = plain "
                   "Lambert)"),
        Param("alpha", "float", 0.5, minimum=0.01, maximum=0.99, step=0.05, label="Threshold",
              help="alpha in (0, 1): shading values at alpha are left unchanged"),
        Param("curvature_scale", "float", 2.0, unit="mm", minimum=1e-3, maximum=1000.0,
              step=0.5, label="Curvature scale",
              help="k = tanh(H * curvature_scale): the curvature that saturates, as a length"),
        Param("radius", "float", None, optional=True, none_label="auto", unit="mm",
              minimum=0.01, maximum=200.0, step=0.25, label="Curvature radius",
              help="Radius of the mean-curvature estimate, mm (auto: 3 mean edge lengths)"),
        Param("name", "str", N.RADIANCE_SCALING, gui=False, filter=False, cli=False,
              label="Array name", help="The point array written"),
    ),
    presets=(Preset("radiance_scaling_layer", short="Radiance scaling",
                    show=("light", "azimuth", "elevation", "side", "gamma", "alpha",
                          "curvature_scale", "radius"),
                    overrides={"light": {"gui": True}}),),
)

#: Every built-in capability, in the order of menus, help and the GUI's operation list.
BUILTIN: tuple[Capability, ...] = (
    READ, WRITE, VALIDATE, CLEAN, RESCALE,
    AMBIENT_OCCLUSION, GREY_MAP, BLEND,
    CURVATURE, CURVATURE_COLORING, RELIEF_EDGES, ENHANCE,
    EXTRACT_RELIEF, SHERD_AXIS, FIT_AXIS, RELIEF_TABLE,
    CROSS_SECTION, SECTION_FROM_LINE, PROJECT, ORIENT, PLATE, TRACE, ROLLOUT,
    VOLUME, GEODESIC_DISTANCE, EUCLIDEAN_DISTANCE, CARVING_DEPTH, CARVING_VOLUME, REGION_AREA,
    GEODESIC_FIELD, DEPTH_MAP,
    RELIGHT, RELIGHT_STACK, EXAGGERATED_SHADING, RADIANCE_SCALING,
    SAVE_MEASUREMENTS, PLOT_PROFILE, LINES_TO_SVG, LOAD_SAMPLE,
)

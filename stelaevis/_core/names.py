"""Stable names of the arrays and field-data keys stelaevis writes, and their readers.

Stable names of every point/cell array and field-data key stelaevis writes (one module,
documented once), and the readers of field data (one per kind: :func:`read_json`,
:func:`read_text`, :func:`read_number`, :func:`read_array`).

Arrays are per vertex unless stated; lengths are in millimetres, angles in radians. Standard
library only at import (the registry's declarations import it).
"""

# --- ground truth in the generated samples -------------------------------------------------
CARVED_MASK = "carved_mask"          # uint8 1 = carved (sample stela)
TRUE_DEPTH = "true_depth"            # float mm, depth of the carving below the uncarved surface
RELIEF_MASK_TRUE = "true_relief_mask"  # uint8 1 = relief (sample relief object)
TRUE_HEIGHT = "true_height"          # float mm, relief height over the base (sample relief)
CARVING_ID = "carving_id"            # uint8 sample stela: 0 none 1 ring 2 V-groove 3 faint 4 pecked

# --- occlusion family (issue 3 / 8) ----------------------------------------------------------
AO_SPHERE = "ao_sphere"              # Crytek AO, spherical sampling, [0, 1], plane = 0.5
AO_HEMISPHERE = "ao_hemisphere"      # Crytek AO, hemisphere on the vertex normal, plane = 1
AO_HEMISPHERE_BFRP = "ao_hemisphere_bfrp"  # hemisphere on the best-fit-plane normal
SVF = "svf"                          # 3D sky-view factor, [0, 1], plane = 1
PO = "po"                            # 3D positive openness, radians [0, pi], plane = pi/2
NO = "no"                            # 3D negative openness, radians [0, pi]
VO = "vo"                            # volumetric obscurance V_free / V_solid, plane = 1
VO_POSITIVE = "vo_positive"          # VO on the half ball above the BFRP
VO_NEGATIVE = "vo_negative"          # VO on the half ball below the BFRP
VO_FRACTION = "vo_fraction"          # free fraction VO / (1 + VO), [0, 1]
GI = "gi"                            # fraction of visible distant lights, plane = 0.5
OPEN_BORDER = "open_border"          # uint8 1 = within r of an open edge (unreliable)
GREY = "grey"                        # uint8 0-255 display value, carvings dark
RGB = "RGB"                          # uint8 (N, 3) vertex colours
GROUP = "group"                      # int32 per face: OBJ group (names: field data group_names)

# --- blends (issue 18) -----------------------------------------------------------------------
SLOPE = "slope"                      # degrees, vertex normal against the best-fit plane within r
HILLSHADE = "hillshade"              # [-1, 1], n . light in the best-fit-plane frame (RVT)
BLEND = "blend"                      # float [0, 1], a blend stack's render (VAT by default)

# --- curvature and D.o.R. (issue 4) ----------------------------------------------------------
K1 = "k1"                            # 1/mm, max principal curvature (signed, k1 >= k2)
K2 = "k2"
DIR1 = "dir1"                        # (N, 3) unit principal direction of k1
DIR2 = "dir2"
MEAN_CURVATURE = "mean_curvature"    # H = (k1 + k2) / 2, convex > 0
GAUSS_CURVATURE = "gauss_curvature"  # K = k1 k2, 1/mm^2
SHAPE_INDEX = "shape_index"          # [-1, 1]
CURVEDNESS = "curvedness"            # 1/mm
PROMINENT_DIR = "prominent_dir"      # (N, 3) unit tangent
PROMINENT_CURVATURE = "prominent_curvature"  # kappa_p, 1/mm
CURVATURE_COLOR = "curvature_color"  # atan(lambda kappa_p), radians (-pi/2, pi/2)
EDGE_STRENGTH = "strength"           # on line drawings (per point of the polylines)
SURFACE_NORMAL = "surface_normal"    # on line drawings: (N, 3) interpolated surface normal
CURVATURE_DERIVATIVE = "curvature_derivative"  # (N, 4) a, b, c, d of C in (dir1, dir2), 1/mm^2
ENHANCE_DISPLACEMENT = "enhance_displacement"  # mm, signed displacement along the normal

# --- relief (issue 5) ------------------------------------------------------------------------
RELIEF_HEIGHT = "relief_height"      # mm over the base (negative = sunken)
RELIEF_MASK = "relief_mask"          # uint8 1 = relief
RELIEF_REGION = "relief_region"      # int32 region id, -1 = base

# --- measurement / projection (issue 6) ------------------------------------------------------
GEODESIC_DISTANCE = "geodesic_distance"  # mm
DEPTH = "depth"                      # mm below a fitted reference
SECTION_U = "section_u"              # mm, in-plane coordinate of a cross-section point (e_u)
SECTION_V = "section_v"              # mm, in-plane coordinate along e_v (up in the profile)
# rasters as VTK images (ProjectionFilter port 1), per pixel
RASTER_DEM = "dem"                   # float mm, depth along the viewing direction (NaN off)
RASTER_MASK = "mask"                 # uint8 1 = on the object
RASTER_FACE = "face"                 # int, the face hit
RASTER_INCIDENCE = "incidence"       # cosine of the incidence angle

# =============================================================================================
# Field data: every key stelaevis writes on a mesh (or an image), and one reader per kind.
# Kinds: JSON (a one-element string array holding JSON), text (a one-element string array),
# number (a one-element numeric array), array (numbers of any shape). Read them with
# read_json / read_text / read_number / read_array below, write JSON with write_json.
# =============================================================================================

# --- provenance and files (JSON unless stated) -----------------------------------------------
UNIT = "stelaevis_unit"              # text: unit of the coordinates ("mm"), in VTP files
SOURCE = "stelaevis_source"          # JSON: the file read (path, SHA-256, unit decision)
HISTORY = "stelaevis_provenance"     # JSON: list of operations (parameters, version, input hash)
GROUP_NAMES = "group_names"          # JSON: list of OBJ group names (cell array ``group``)
LAYER_NAMES = "stelaevis_layers"     # JSON: array name -> layer name (a mesh saved by the GUI)

# --- results of the methods ------------------------------------------------------------------
CURVATURE_LAMBDA = "curvature_lambda"  # number, mm: lambda used by curvature_coloring
LINES_THRESHOLD = "threshold"        # number: strength threshold T used by relief_edges
LINES_KIND = "kind"                  # text: relief / ridges / valleys / demarcating
ENHANCE_ITERATIONS = "enhance_iterations"  # number: iterations run by enhance
ENHANCE_STOP = "enhance_stop"        # text: why enhance stopped
RELIEF_TABLE = "relief_table"        # JSON: list of region rows (extract_relief)
RELIEF_INFO = "relief_info"          # JSON: threshold, kind, scales, components
ORIENTATION = "orientation"          # JSON: the Orientation record of orient (input frame)
AXIS_RESULT = "axis_result"          # JSON: the AxisResult of sherd_axis (input frame)
AXIS_POINT = "axis_point"            # array (3,), mm: a point of the rotation axis
AXIS_DIRECTION = "axis_direction"    # array (3,): unit direction of the rotation axis
AXIS_TRANSFORM = "axis_transform"    # array (16,): input frame -> drawing position (4 x 4)
AXIS_SOURCE_POINT = "axis_source_point"          # array (3,), mm, in the input frame
AXIS_SOURCE_DIRECTION = "axis_source_direction"  # array (3,), in the input frame

# --- rasters as VTK images (ProjectionFilter port 1) -----------------------------------------
RASTER_SIDE = "side"                 # text: front, back, ..., dir0
RASTER_CENTER = "center"             # array (1, 3), mm: the image centre
RASTER_AXES = "axes"                 # array (3, 3): image right, image up, viewing direction
RASTER_SIDECAR = "sidecar"           # JSON: the raster's sidecar (pixel size, provenance)

# --- relighting (issue 17) ------------------------------------------------------------------
EXAGGERATED_SHADING = "exaggerated_shading"  # float32 [0, 1], multi-scale exaggerated shading
RADIANCE_SCALING = "radiance_scaling"        # float32 >= 0, radiance-scaled Lambert shading
RELIGHT_STACK = "relight"                    # float32 (N_lights) per pixel: a stack as an image
RELIGHT_LIGHTS = "lights"                    # field data (N, 2): azimuth, elevation, degrees
RELIGHT_LIGHT_VECTORS = "light_vectors"      # field data (N, 3): unit lights, raster frame
RELIGHT_WORLD_LIGHTS = "world_lights"        # field data (N, 3): unit lights, mesh frame

# --- generated samples (stelaevis.samples) ---------------------------------------------------
SAMPLE = "sample"                    # text: stela_closed, stela_open, relief, sherd
DESIGN = "design"                    # JSON: the generator's design parameters
HOLE_CLEARANCE = "hole_clearance"    # array, mm: stela_open, hole edge to the nearest carving
RING_DEPTH = "ring_depth"            # array, mm: depth of each ring
VGROOVE_DEPTH = "vgroove_depth"      # number, mm
FAINT_DEPTH = "faint_depth"          # number, mm
MASK_THRESHOLD = "mask_threshold"    # number, mm: carved_mask = design depth above this
DESIGN_RELIEF_HEIGHT = "design_relief_height"  # number, mm: relief sample
CYLINDER_RADIUS = "base_radius"      # number, mm: radius of the relief sample's cylinder
DESIGN_AREA = "design_area"          # number, mm²: area of the relief sample's letters
PROFILE_Z = "profile_z"              # array, mm: sherd sample, heights of the true profile
PROFILE_R = "profile_r"              # array, mm: sherd sample, radii of the true profile
WALL_THICKNESS = "wall_thickness"    # number, mm: sherd sample
ROTATION = "rotation"                # array (3, 3): sherd sample, its random rotation
TRANSLATION = "translation"          # array (3,), mm: sherd sample, its random translation

# --- analytic fixtures (stelaevis.synthetic) -------------------------------------------------
# A fixture also stores each of its numeric parameters under the parameter's own name
# (``R``, ``depth``, ``sigma``, ``spacing``, ``size``...): see stelaevis.synthetic.
FIXTURE = "fixture"                  # text: the fixture's name
HOLE_CENTERS = "hole_centers"        # array (k, 3), mm: punch_holes
HOLE_RADIUS = "hole_radius"          # array (k,), mm: punch_holes
THICKNESS = "thickness"              # number, mm: slab


#: point arrays as a colour bar names them: array -> (quantity in plain words, unit)
_QUANTITIES = {
    AO_SPHERE: ("ambient occlusion (sphere)", "fraction"),
    AO_HEMISPHERE: ("ambient occlusion (hemisphere)", "fraction"),
    AO_HEMISPHERE_BFRP: ("ambient occlusion (local plane)", "fraction"),
    SVF: ("sky-view factor", "fraction"),
    PO: ("positive openness", "rad"),
    NO: ("negative openness", "rad"),
    VO: ("obscurance (VO)", "free/solid"),
    VO_POSITIVE: ("VO above plane", "free/solid"),
    VO_NEGATIVE: ("VO below plane", "free/solid"),
    VO_FRACTION: ("free fraction of the ball", "fraction"),
    GI: ("visible distant lights", "fraction"),
    MEAN_CURVATURE: ("mean curvature", "1/mm"),
    GAUSS_CURVATURE: ("Gaussian curvature", "1/mm²"),
    SHAPE_INDEX: ("shape index", ""),
    CURVEDNESS: ("curvedness", "1/mm"),
    PROMINENT_CURVATURE: ("prominent curvature", "1/mm"),
    CURVATURE_COLOR: ("curvature colouring (atan λκ)", "rad"),
    ENHANCE_DISPLACEMENT: ("enhancement displacement", "mm"),
    RELIEF_HEIGHT: ("relief height", "mm"),
    RELIEF_MASK: ("relief mask", ""),
    RELIEF_REGION: ("relief region", "id"),
    GEODESIC_DISTANCE: ("geodesic distance", "mm"),
    DEPTH: ("depth", "mm"),
    TRUE_DEPTH: ("design depth", "mm"),
    CARVED_MASK: ("carved (design)", ""),
    RGB: ("scan colours", "RGB"),
}


def quantity(array: str) -> tuple[str, str]:
    """``(quantity, unit)`` of a point array for legends; the array's name and no unit else."""
    return _QUANTITIES.get(array, (array.replace("_", " "), ""))


def _field(mesh, key: str):
    fd = getattr(mesh, "field_data", None)
    if fd is None or key not in fd.keys():
        return None
    return fd[key]


def read_json(mesh, key: str, default=None):
    """The JSON value stored under ``key`` (a one-element string array), or ``default``.

    ``default`` also when the key is missing, empty or not valid JSON.
    """
    import json

    raw = _field(mesh, key)
    if raw is None:
        return default
    try:
        text = str(raw[0]) if len(raw) else ""
        return json.loads(text) if text else default
    except (TypeError, ValueError, IndexError):
        return default


def read_text(mesh, key: str, default: str | None = None) -> str | None:
    """The string stored under ``key`` (its first element), or ``default``."""
    raw = _field(mesh, key)
    try:
        return default if raw is None or not len(raw) else str(raw[0])
    except TypeError:
        return str(raw)


def read_number(mesh, key: str, default: float | None = None) -> float | None:
    """The number stored under ``key`` (its first element, as a float), or ``default``."""
    import numpy as np

    raw = _field(mesh, key)
    if raw is None:
        return default
    arr = np.asarray(raw).ravel()
    return float(arr[0]) if arr.size else default


def read_array(mesh, key: str, default=None):
    """The numbers stored under ``key`` as a float64 array (its stored shape), or ``default``."""
    import numpy as np

    raw = _field(mesh, key)
    return default if raw is None else np.asarray(raw, dtype=np.float64)


def write_json(mesh, key: str, value, default=None) -> None:
    """Store ``value`` as JSON under ``key`` (``default``: :func:`json.dumps`'s ``default``)."""
    import json

    import numpy as np

    mesh.field_data[key] = np.array([json.dumps(value, default=default)])

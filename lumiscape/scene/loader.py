"""Scene files: TOML with ``[site]``, ``[atmosphere]``, ``[camera]``, ``[render]``,
``[[material]]``, ``[[object]]`` and lumiscape's ``[generate]`` (a procedural landscape).

Geometry is read through trimesh as parts with their own materials (`models`: OBJ with MTL,
glTF/GLB, PLY, STL, ...), or given inline (``vertices`` and ``triangles``), or as a primitive
(``primitive = "box" | "plane"``), then placed by ``up_axis`` ("z" or "y": a y-up file is
turned so that its +y becomes world +z; the default by format, `models.DEFAULT_UP_AXIS`),
``scale``, ``rotate_deg`` (about x, then y, then z) and ``translate``, or a 4x4 ``matrix``.
World frame: metres, x east, y north, z up. Mesh paths are relative to the scene file.

Every unknown key and every bad value is an `InputError` that names the file and the key.
"""
from __future__ import annotations

import contextlib
import copy
import datetime as _dt
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lumiscape.errors import InputError, notice, require_range
from lumiscape.scene.materials import Material
from lumiscape.scene.models import NEUTRAL_REFLECTANCE, ModelPart, default_up_axis, load_model
from lumiscape.scene.site import parse_time, validate_site

KNOWN_KEYS = {
    "site": {"latitude", "longitude", "elevation", "time", "timezone", "name", "weather"},
    "atmosphere": {"model", "P", "monthly_P", "type", "zenith_radiance", "horizontal_irradiance",
                   "direct_normal_Wm2", "wavelengths_nm", "band_irradiance_Wm2", "aerosol_scattering",
                   "aerosol_single_scattering_albedo", "aerosol_asymmetry", "rayleigh_scale_height_m",
                   "aerosol_scale_height_m", "seasonal_correction"},
    "camera": {"position", "look_at", "up", "fov_deg", "width", "height", "path"},
    "render": {"N1", "Nc", "N2", "N3", "box_half_width", "side_rule", "subcells", "sky_table", "supersample",
               "method", "limb_darkening", "exposure", "ground_albedo", "behind_surface", "small_node",
               "cplanes", "cplane_spacing", "framebuffer_size", "effects", "point_stride", "point_lattice", "interpolation", "interpolation_basis", "small_node_factor",
               "near_first", "near_distance", "triangle_cull", "overlap", "sample_weights"},
    "generate": {"kind", "polygons", "seed", "extent"},
    "material": {"name", "diffuse", "specular", "shininess"},
    "object": {"name", "mesh", "primitive", "size", "vertices", "triangles", "group", "material", "materials",
               "translate", "rotate_deg", "scale", "matrix", "up_axis", "moving", "path_translate"},
}
#: Largest vertex coordinate, metres (a projected national grid's northings reach 1e7 m).
MAX_COORDINATE_M = 1e8
#: Largest magnitude of a scale factor (a model in micrometres scaled to kilometres is 1e9).
MAX_SCALE = 1e9
#: A triangle is degenerate when twice its area is at most this share of its longest edge
#: squared: its height is under 1e-10 of its length (zero area included).
DEGENERATE_RATIO = 1e-10
TABLES = {"site", "atmosphere", "camera", "render", "generate"}
ARRAYS = {"material", "object"}


@dataclass
class SceneObject:
    name: str
    group: tuple
    material: int
    first_triangle: int
    n_triangles: int
    moving: bool = False
    first_vertex: int = 0
    n_vertices: int = 0
    path_translate: np.ndarray | None = None  # (frames, 3) offsets along a camera path, metres


@dataclass
class Scene:
    """A loaded scene. Geometry in world metres (float64); see the module docstring.

    vertices (V, 3), triangles (T, 3) int64, triangle_object (T,) int32, objects, materials;
    per vertex also uv and vertex_colour (see `models`), and the colour textures.
    origin: centre of the geometry's bounding box, subtracted before anything goes to float32.
    """

    path: Path
    config: dict
    vertices: np.ndarray
    triangles: np.ndarray
    triangle_object: np.ndarray
    objects: list
    materials: list
    time: _dt.datetime
    latitude: float
    longitude: float
    elevation: float
    removed_degenerate: int = 0
    uv: np.ndarray | None = None             # (V, 2) float32 texture coordinates (0 where a part has none)
    vertex_colour: np.ndarray | None = None  # (V, 3) float32 linear factors of the diffuse reflectance (1: none)
    textures: list = field(default_factory=list)  # models.TextureImage, indexed by Material.texture

    _bounds: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        self.bounds  # the frame of the scene as loaded (see `bounds`)

    @property
    def bounds(self):
        """(lo, hi) world metres of the vertices as loaded (cached: the passes ask for it,
        through `origin` and `radius`, several times per sun position). Moving objects move in
        place (`render.pipeline.render_path`) and keep the frame of the scene as loaded;
        assigning new `vertices` makes a new one."""
        if self._bounds is None or self._bounds[0] is not self.vertices:
            if len(self.vertices) == 0:
                lo = hi = np.zeros(3)
            else:
                lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
            self._bounds = (self.vertices, lo, hi)
        return self._bounds[1].copy(), self._bounds[2].copy()

    @property
    def origin(self) -> np.ndarray:
        lo, hi = self.bounds
        return 0.5 * (lo + hi)

    @property
    def radius(self) -> float:
        lo, hi = self.bounds
        return max(float(0.5 * np.linalg.norm(hi - lo)), 1e-3)

    @property
    def triangle_material(self) -> np.ndarray:
        mats = np.array([o.material for o in self.objects], dtype=np.int32)
        return mats[self.triangle_object] if len(self.objects) else np.zeros(0, np.int32)

    @property
    def n_polygons(self) -> int:
        return int(len(self.triangles))

    def section(self, name) -> dict:
        return self.config.get(name, {})


def parse_override(text: str):
    """Parse ``SECTION.KEY=VALUE`` (VALUE as a TOML value, else a string) into (section, key, value)."""
    if "=" not in text:
        raise InputError(f"--set {text!r}: expected SECTION.KEY=VALUE")
    lhs, rhs = text.split("=", 1)
    if "." not in lhs:
        raise InputError(f"--set {text!r}: expected SECTION.KEY=VALUE (e.g. render.N1=7)")
    section, key = lhs.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {rhs.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = rhs.strip()
    return section, key, value


def apply_overrides(config: dict, overrides, source="--set"):
    config = copy.deepcopy(config)
    for text in overrides or ():
        section, key, value = parse_override(text)
        if section not in TABLES:
            raise InputError(f"{source} {text!r}: unknown section {section!r} (one of {', '.join(sorted(TABLES))})")
        if key not in KNOWN_KEYS[section]:
            raise InputError(f"{source} {text!r}: unknown key {section}.{key} (known: {', '.join(sorted(KNOWN_KEYS[section]))})")
        config.setdefault(section, {})[key] = value
    return config


def read_config(path) -> dict:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(f"{path}: scene file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read scene file ({exc})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: malformed TOML: {exc}") from None


def validate_keys(config: dict, path):
    for name, value in config.items():
        if name in TABLES:
            if not isinstance(value, dict):
                raise InputError(f"{path}: [{name}] must be a table")
            entries = [value]
        elif name in ARRAYS:
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise InputError(f"{path}: {name} must be an array of tables ([[{name}]])")
            entries = value
        else:
            raise InputError(f"{path}: unknown table {name!r} (known: {', '.join(sorted(TABLES | ARRAYS))})")
        for i, entry in enumerate(entries):
            for key in entry:
                if key not in KNOWN_KEYS[name]:
                    where = f"{name}[{i}]" if name in ARRAYS else name
                    raise InputError(f"{path}: unknown key {where}.{key} (known: {', '.join(sorted(KNOWN_KEYS[name]))})")


def vector(value, name, n=3, low=None, high=None):
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise InputError(f"{name} = {value!r}: expected a list of {n} numbers")
    return np.array([require_range(name, v, low, high) for v in value], dtype=float)


def _euler(rx, ry, rz):
    """Rotation about x, then y, then z (static axes), degrees: trimesh's ``sxyz`` Euler matrix."""
    from trimesh.transformations import euler_matrix

    return euler_matrix(*np.radians([rx, ry, rz]), axes="sxyz")[:3, :3]


def object_transform(obj: dict, where: str) -> np.ndarray:
    """4x4 world transform of an [[object]] entry (see module docstring)."""
    if "matrix" in obj:
        m = obj["matrix"]
        if not (isinstance(m, list) and len(m) == 4 and all(isinstance(r, list) and len(r) == 4 for r in m)):
            raise InputError(f"{where}.matrix: expected a 4x4 list of lists")
        M = np.array([[require_range(f"{where}.matrix", x) for x in r] for r in m], dtype=float)
        if any(k in obj for k in ("translate", "rotate_deg", "scale")):
            raise InputError(f"{where}: give matrix or translate/rotate_deg/scale, not both")
    else:
        M = np.eye(4)
        scale = obj.get("scale", 1.0)
        s = vector(scale, f"{where}.scale", 3, -MAX_SCALE, MAX_SCALE) if isinstance(scale, list) else \
            np.full(3, require_range(f"{where}.scale", scale, -MAX_SCALE, MAX_SCALE))
        if np.any(s == 0):
            raise InputError(f"{where}.scale = {scale!r}: must be non-zero")
        R = _euler(*vector(obj.get("rotate_deg", [0, 0, 0]), f"{where}.rotate_deg"))
        M[:3, :3] = R @ np.diag(s)
        M[:3, 3] = vector(obj.get("translate", [0, 0, 0]), f"{where}.translate")
    up = obj.get("up_axis", default_up_axis(str(obj["mesh"])) if isinstance(obj.get("mesh"), str) else "z")
    if up not in ("z", "y"):
        raise InputError(f"{where}.up_axis = {up!r}: expected 'z' or 'y'")
    if up == "y":
        Y2Z = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)
        M = M @ Y2Z
    return M


def _primitive(obj, where):
    kind = obj["primitive"]
    if not isinstance(kind, str) or kind not in ("box", "plane"):
        raise InputError(f"{where}.primitive = {kind!r}: expected 'box' or 'plane'")
    size = vector(obj.get("size", [1, 1, 1] if kind == "box" else [1, 1]), f"{where}.size",
                  3 if kind == "box" else 2, 0.0)
    if kind == "box":
        import trimesh

        m = trimesh.creation.box(extents=size)
        return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    if kind == "plane":
        hx, hy = size / 2
        v = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]], float)
        return v, np.array([[0, 1, 2], [0, 2, 3]], np.int64)
    raise InputError(f"{where}.primitive = {kind!r}: expected 'box' or 'plane'")


def _object_parts(obj, where, base_dir) -> list:
    """The `models.ModelPart`s of an [[object]]: a model file's parts, or one part for a
    primitive or inline geometry (no file material), each checked for size and indices."""
    sources = [k for k in ("mesh", "primitive", "vertices") if k in obj]
    if len(sources) != 1:
        raise InputError(f"{where}: give exactly one of mesh, primitive or vertices (+ triangles)")
    if "mesh" in obj:
        if not isinstance(obj["mesh"], str):
            raise InputError(f"{where}.mesh = {obj['mesh']!r}: expected a file path")
        parts = load_model((base_dir / obj["mesh"]).resolve(), where)
    elif "primitive" in obj:
        parts = [ModelPart(obj["primitive"] if isinstance(obj["primitive"], str) else "primitive", *_primitive(obj, where))]
    else:
        try:
            v = np.array(obj["vertices"], dtype=float).reshape(-1, 3)
            f = np.array(obj.get("triangles", []), dtype=np.int64).reshape(-1, 3)
        except (TypeError, ValueError):
            raise InputError(f"{where}.vertices/triangles: expected lists of 3-number lists") from None
        parts = [ModelPart("vertices", v, f)]
    for part in parts:
        v, f = part.vertices, part.faces
        if len(v) == 0 or len(f) == 0:
            raise InputError(f"{where}: mesh is empty (no vertices or no triangles)")
        if not np.all(np.isfinite(v)):
            raise InputError(f"{where}: mesh has NaN or Inf vertex coordinates")
        if np.abs(v).max() > MAX_COORDINATE_M:
            raise InputError(f"{where}: a vertex coordinate is {np.abs(v).max():.3g} m from the origin "
                             f"(at most {MAX_COORDINATE_M:.0e} m before placement)")
        if f.min() < 0 or f.max() >= len(v):
            raise InputError(f"{where}: triangle indices out of range [0, {len(v) - 1}]")
    return parts


def _part_materials(obj, where, parts, mat_names) -> list:
    """The scene material name of each part, or None where the file's own material (or the
    neutral grey) applies: ``materials = {PART = NAME}`` by part name (or the part's
    material name in the file), then ``material = NAME`` for the rest."""
    chosen, source = [None] * len(parts), [None] * len(parts)
    table = obj.get("materials", {})
    if not isinstance(table, dict):
        raise InputError(f"{where}.materials = {table!r}: expected a table {{part = material name}}")
    known = list(dict.fromkeys(n for p in parts for n in (p.name, *p.aliases)))
    for key, name in table.items():
        hits = [k for k, p in enumerate(parts) if key in (p.name, *p.aliases)]
        if not hits:
            raise InputError(f"{where}.materials.{key}: no such part in the file (parts: {', '.join(known)})")
        for k in hits:
            chosen[k], source[k] = name, f"materials.{key}"
    if "material" in obj:
        whole = obj["material"]
        if not isinstance(whole, str) or whole not in mat_names:  # checked even where materials covers every part
            what = "expected a material name" if not isinstance(whole, str) else f"no such material (known: {', '.join(mat_names)})"
            raise InputError(f"{where}.material = {whole!r}: {what}")
        for k in range(len(parts)):
            if chosen[k] is None:
                chosen[k], source[k] = obj["material"], "material"
    for name, key in zip(chosen, source):
        if name is not None and not isinstance(name, str):
            raise InputError(f"{where}.{key} = {name!r}: expected a material name")
        if name is not None and name not in mat_names:
            raise InputError(f"{where}.{key} = {name!r}: no such material (known: {', '.join(mat_names)})")
    return chosen


def _materials(config, path):
    out, names = [], {}
    for i, m in enumerate(config.get("material", [])):
        where = f"{path}: material[{i}]"
        name = m.get("name", f"material{i}")
        if not isinstance(name, str):
            raise InputError(f"{where}.name = {name!r}: expected a string")
        diffuse = m.get("diffuse", [0.5, 0.5, 0.5])
        diffuse = vector(diffuse if isinstance(diffuse, list) else [diffuse] * 3, f"{where}.diffuse", 3, 0.0, 1.0)
        ks = require_range(f"{where}.specular", m.get("specular", 0.0), 0.0, 1.0)
        shininess = require_range(f"{where}.shininess", m.get("shininess", 50.0), 1.0, 1e5)
        if name in names:
            raise InputError(f"{where}.name = {name!r}: duplicate material name")
        names[name] = len(out)
        out.append(Material(name, diffuse, ks, shininess))
    return out, names


def load_scene(path, overrides=None, render_preset=None) -> Scene:
    """Read, validate and build a scene from a TOML file. `render_preset` (a dict of
    ``[render]`` values, e.g. a quality preset) replaces the file's values; ``--set``
    overrides are applied last. Every error names where the bad value came from: the
    ``--set`` that gave it, else the file."""
    path = Path(path)
    config = read_config(path)
    if render_preset:
        config.setdefault("render", {}).update(render_preset)
    config = apply_overrides(config, overrides)
    with blame_source(path, overrides):
        return build_scene(config, path)


@contextlib.contextmanager
def blame_source(path, overrides=None):
    """Re-raise an InputError from the block with its source in front: ``--set TEXT`` when its
    message names a key that an override gave, else the scene file (unless it names it)."""
    try:
        yield
    except InputError as exc:
        message = str(exc)
        for text in overrides or ():
            section, key, _ = parse_override(text)
            if re.search(rf"(^|[^\w.]){re.escape(section)}\.{re.escape(key)}(\W|$)", message):
                raise InputError(f"--set {text}: {message}") from None
        if not message.startswith(str(path)):
            raise InputError(f"{path}: {message}") from None
        raise


def build_scene(config: dict, path: Path) -> Scene:
    """Validate `config` (a parsed scene file) and build its geometry."""
    path = Path(path)
    validate_keys(config, path)
    site = config.get("site", {})
    for key in ("latitude", "longitude", "time"):
        if key not in site:
            raise InputError(f"{path}: missing site.{key}")
    lat, lon, elev = validate_site(site["latitude"], site["longitude"], site.get("elevation", 0.0),
                                   ("site.latitude", "site.longitude", "site.elevation"))
    try:
        time = parse_time(site["time"], site.get("timezone"))
    except InputError as exc:
        raise InputError(f"site.{exc}") from None
    if not isinstance(site.get("name", ""), str):
        raise InputError(f"site.name = {site['name']!r}: expected a string")
    if "weather" in site:
        weather = site["weather"]
        if not isinstance(weather, str) or "\x00" in weather:
            raise InputError(f"site.weather = {weather!r}: expected the path of an EPW or TMY3 file")
        if not (Path(path).parent / weather).is_file():
            raise InputError(f"site.weather: file not found: {Path(path).parent / weather}")
    materials, mat_names = _materials(config, path)

    vertices, triangles, tri_obj, objects, uvs, colours, textures = [], [], [], [], [], [], []
    n_vertices = 0

    def add(name, group, material, v, f, moving=False, path_translate=None, uv=None, colour=None):
        nonlocal n_vertices
        objects.append(SceneObject(name, tuple(group), material, sum(len(t) for t in triangles), len(f), moving,
                                   n_vertices, len(v), path_translate))
        vertices.append(v)
        triangles.append(f + n_vertices)
        tri_obj.append(np.full(len(f), len(objects) - 1, np.int32))
        uvs.append(np.zeros((len(v), 2)) if uv is None else uv)
        colours.append(np.ones((len(v), 3)) if colour is None else colour)
        n_vertices += len(v)

    def builtin_material(name, reflectance):
        """The index of a material lumiscape adds itself (named in brackets, so that no scene
        material can be taken for it), made when first used."""
        if name not in mat_names:
            mat_names[name] = len(materials)
            materials.append(Material(name, np.full(3, reflectance)))
        return mat_names[name]

    def file_material(fm, prefix):
        """The scene material made of a model file's material (one per file material)."""
        key = f"{prefix}:{fm.name}"
        if key not in mat_names:
            texture = -1
            if fm.texture is not None:
                textures.append(fm.texture)
                texture = len(textures) - 1
            mat_names[key] = len(materials)
            materials.append(Material(key, np.asarray(fm.diffuse, float), fm.specular, fm.shininess, texture))
        return mat_names[key]

    if "generate" in config:
        from lumiscape.scene.landscape import generate_landscape

        gen = config["generate"]
        kind = gen.get("kind", "landscape")
        if kind != "landscape":
            raise InputError(f"{path}: generate.kind = {kind!r}: expected 'landscape'")
        polygons = require_range("generate.polygons", gen.get("polygons", 27403), 200, 5_000_000, integer=True)
        seed = require_range("generate.seed", gen.get("seed", 1998), 0, 2 ** 32 - 1, integer=True)
        extent = require_range("generate.extent", gen.get("extent", 0.0), 0.0, 1e6)
        land = generate_landscape(polygons, seed, extent or None)
        base = {}
        for mat in land.materials:
            if mat.name not in mat_names:
                mat_names[mat.name] = len(materials)
                materials.append(mat)
            base[mat.name] = mat_names[mat.name]
        for obj in land.objects:
            add(obj.name, obj.group, base[obj.material], obj.vertices, obj.faces)

    base_dir = path.parent
    grey = []  # objects with parts that have no colour anywhere
    for i, obj in enumerate(config.get("object", [])):
        where = f"{path}: object[{i}]"
        name = obj.get("name", f"object{i}")
        if not isinstance(name, str):
            raise InputError(f"{where}.name = {name!r}: expected a string")
        parts = _object_parts(obj, where, base_dir)
        M = object_transform(obj, where)
        chosen = _part_materials(obj, where, parts, mat_names)
        group = obj.get("group", "")
        if not isinstance(group, str):
            raise InputError(f"{where}.group = {group!r}: expected a path like 'district/block'")
        moving = obj.get("moving", False)
        if not isinstance(moving, bool):
            raise InputError(f"{where}.moving = {moving!r}: expected true or false")
        offsets = None
        if "path_translate" in obj:
            if not moving:
                raise InputError(f"{where}.path_translate: only for objects with moving = true")
            raw = obj["path_translate"]
            if not isinstance(raw, list) or not raw:
                raise InputError(f"{where}.path_translate: expected a list of [dx, dy, dz], one per camera.path frame")
            offsets = np.array([vector(t, f"{where}.path_translate") for t in raw])
        groups = [g for g in group.split("/") if g] + ([name] if len(parts) > 1 else [])
        uncoloured = []
        for part, scene_material in zip(parts, chosen):
            v = part.vertices @ M[:3, :3].T + M[:3, 3]
            if not np.all(np.isfinite(v)) or np.abs(v).max() > MAX_COORDINATE_M:
                raise InputError(f"{where}: placed vertices reach {np.abs(v).max():.3g} m from the origin "
                                 f"(at most {MAX_COORDINATE_M:.0e} m)")
            f = part.faces[:, ::-1] if np.linalg.det(M[:3, :3]) < 0 else part.faces
            colour = part.vertex_colour
            if scene_material is not None:
                index = mat_names[scene_material]
                colour = None  # a scene material replaces the file's colours, vertex colours too
            elif part.material is not None:
                index = file_material(part.material, name)
            elif colour is not None:
                index = builtin_material("(vertex colours)", 1.0)  # reflectance 1 x the vertex colours
            else:
                index = builtin_material("(neutral)", NEUTRAL_REFLECTANCE)
                uncoloured.append(part.name)
            uv = part.uv if materials[index].texture >= 0 else None
            add(f"{name}/{part.name}" if len(parts) > 1 else name, groups, index, v, f, moving, offsets, uv, colour)
        if uncoloured:
            grey.append(name if len(parts) == 1 else f"{name} ({len(uncoloured)} of its {len(parts)} parts)")
    if grey:  # one line for the scene, naming the objects
        more = f" and {len(grey) - 5} more" if len(grey) > 5 else ""
        notice(f"{path}: no material in the scene or the file for {', '.join(grey[:5])}{more}: "
               f"neutral grey reflectance {NEUTRAL_REFLECTANCE} used (give material = NAME)")

    if vertices:
        V = np.concatenate(vertices)
        T = np.concatenate(triangles).astype(np.int64)
        O = np.concatenate(tri_obj)
        UV, C = np.concatenate(uvs).astype(np.float32), np.concatenate(colours).astype(np.float32)
    else:
        V, T, O = np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int32)
        UV, C = np.zeros((0, 2), np.float32), np.zeros((0, 3), np.float32)
    # Degenerate triangles (zero area, repeated vertices, needles) cover nothing and have no
    # normal: judged by each triangle's own size, so that a far vertex elsewhere changes nothing.
    removed = 0
    if len(T):
        a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
        longest2 = np.maximum.reduce([((b - a) ** 2).sum(1), ((c - b) ** 2).sum(1), ((a - c) ** 2).sum(1)])
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        good = area2 > DEGENERATE_RATIO * longest2
        removed = int((~good).sum())
    if removed:
        dropped = np.bincount(O[~good], minlength=len(objects))
        names = [f"{objects[k].name} ({int(dropped[k])})" for k in np.nonzero(dropped)[0][:5]]
        more = "" if np.count_nonzero(dropped) <= 5 else f" and {np.count_nonzero(dropped) - 5} more objects"
        if removed == len(T):
            notice(f"{path}: every triangle is degenerate (zero area or a needle): all {removed} dropped, "
                   f"the scene has no geometry left ({', '.join(names)}{more})")
        else:
            notice(f"{path}: {removed} degenerate triangles dropped (zero area or needles): {', '.join(names)}{more}")
        T, O = T[good], O[good]
        first = 0
        for index, obj in enumerate(objects):
            obj.first_triangle, obj.n_triangles = first, int((O == index).sum())
            first += obj.n_triangles
    return Scene(path, config, V, T, O, objects, materials, time, lat, lon, elev, removed, UV, C, textures)

"""Model files as users bring them: parts, materials, textures and axes by format.

A mesh file is read through trimesh as a scene of geometries (``trimesh.load(force="scene")``),
so that every part keeps its own material instead of collapsing into one merged mesh. What is
kept of each format:

- OBJ + MTL: a part per ``usemtl`` group. ``Kd`` (diffuse reflectance), ``Ks`` (its mean is
  the Phong ``specular``), ``Ns`` (the Phong exponent) and ``map_Kd`` (a colour texture that
  multiplies ``Kd``; ``-clamp on`` clamps it, else it repeats) are read from the MTL file
  itself, at full precision and with the MTL defaults (no ``Ks``: no specular lobe), not
  trimesh's 8-bit copies. A ``mtllib`` or ``map_Kd`` file that is missing or unreadable is an
  `InputError` naming it.
- glTF / GLB: a part per mesh primitive. ``pbrMetallicRoughness`` is mapped onto the Phong
  model (`phong_from_metallic_roughness`); ``baseColorFactor`` multiplies
  ``baseColorTexture``; the texture's sampler gives the wrap modes (repeat, clamp to edge,
  mirrored repeat; the glTF default is repeat). Factors are read from the file's JSON at full
  precision where its materials have unique names, else from trimesh.
- PLY (and OBJ ``v x y z r g b``): vertex colours, read as 8-bit sRGB display colours and
  decoded to linear reflectance; glTF ``COLOR_0`` is linear by its specification.

Colour textures (read with Pillow) are sRGB (glTF says so; MTL files in practice are) and are decoded to linear
on the CPU (`srgb_to_linear`) before the GPU builds their mipmaps, so that filtering averages
reflectance, not display values. Texture coordinates follow trimesh's convention: (0, 0) is the
bottom-left of the image (trimesh turns glTF's top-left origin around on reading).

Axes: glTF and GLB are y-up by their specification (`DEFAULT_UP_AXIS`); the other formats
have no convention and are taken as z-up, the world's. Frames: the part's vertices are in the
file's frame (its node transforms applied), metres as the file gives them.
"""
from __future__ import annotations

import json
import re
import shlex
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lumiscape.errors import InputError, notice

#: The up axis of each format when an [[object]] does not give ``up_axis``.
DEFAULT_UP_AXIS = {".gltf": "y", ".glb": "y"}
#: Wrap modes of a texture (index = the value the shader reads).
WRAP_MODES = ("repeat", "clamp", "mirror")
_GLTF_WRAP = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
#: The reflectance of a part that has no colour anywhere (file or scene): a neutral mid grey.
NEUTRAL_REFLECTANCE = 0.5
#: glTF's reflectance at normal incidence of a dielectric (its metallic-roughness model).
DIELECTRIC_F0 = 0.04


def default_up_axis(path) -> str:
    """"y" for glTF/GLB files (y-up by the glTF specification), else "z"."""
    return DEFAULT_UP_AXIS.get(Path(path).suffix.lower(), "z")


def srgb_to_linear(values):
    """IEC 61966-2-1 sRGB decoding of display values in [0, 1] to linear values in [0, 1]."""
    c = np.asarray(values, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def phong_from_metallic_roughness(base_colour, metallic, roughness):
    """(diffuse (3,), specular ks, Phong exponent) of a glTF metallic-roughness material.

    diffuse = base colour x (1 - metallic): metals have no diffuse term. ks = 0.04 (1 -
    metallic) + metallic x mean(base colour): the reflectance at normal incidence, 4% for
    dielectrics (glTF 2.0 specification, appendix B), the base colour for metals; lumiscape's
    lobe is white, so a metal's tint is lost. Exponent: with glTF's alpha = roughness^2, the
    Blinn-Phong exponent of equal lobe width is 2 / alpha^2 - 2 (Walter et al. 2007, eq. 30),
    and a Phong lobe about the mirror direction is about four times narrower than a
    Blinn-Phong lobe of the same exponent, so m = (2 / alpha^2 - 2) / 4, within [1, 1e5].
    """
    base = np.asarray(base_colour, float)[:3]
    metallic = float(np.clip(metallic, 0.0, 1.0))
    alpha = max(float(np.clip(roughness, 0.0, 1.0)) ** 2, 1e-3)
    diffuse = base * (1.0 - metallic)
    ks = DIELECTRIC_F0 * (1.0 - metallic) + metallic * float(base.mean())
    exponent = float(np.clip((2.0 / alpha ** 2 - 2.0) / 4.0, 1.0, 1e5))
    return diffuse, float(np.clip(ks, 0.0, 1.0)), exponent


@dataclass
class TextureImage:
    """A colour texture: pixels (h, w, 4) uint8 sRGB-encoded RGBA, row 0 the top of the
    image; wrap (s, t), each one of `WRAP_MODES`; name says where it came from."""

    name: str
    pixels: np.ndarray
    wrap: tuple = ("repeat", "repeat")


@dataclass
class FileMaterial:
    """A material read from a model file: linear diffuse reflectance (3,) in [0, 1], which
    multiplies the texture where there is one; Phong ks in [0, 1] and exponent."""

    name: str
    diffuse: np.ndarray
    specular: float = 0.0
    shininess: float = 50.0
    texture: TextureImage | None = None


@dataclass
class ModelPart:
    """One part of a model file: vertices (n, 3) float64 and faces (m, 3) int64 in the file's
    frame; uv (n, 2) texture coordinates or None; vertex_colour (n, 3) linear or None;
    material: what the file says, or None when it gives no colour."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    vertex_colour: np.ndarray | None = None
    material: FileMaterial | None = None
    aliases: tuple = field(default_factory=tuple)  # other names that select it (its material's)


def read_texture_file(path: Path, where: str) -> np.ndarray:
    """(h, w, 4) uint8 RGBA of an image file (through Pillow, the decoder trimesh uses for the
    images inside glTF files); an InputError naming the file if it is missing or unreadable."""
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        raise InputError(f"{where}: texture file not found: {path}")
    try:
        with Image.open(path) as image:
            image.load()
            return _pil_pixels(image)
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise InputError(f"{where}: cannot read texture {path} ({' '.join(str(exc).split())[:120]})") from None


def _rgba(pixels) -> np.ndarray:
    """Any (h, w), (h, w, 1..4) uint8 image as (h, w, 4) RGBA."""
    p = np.asarray(pixels, np.uint8)
    if p.ndim == 2:
        p = p[..., None]
    c = p.shape[2]
    if c == 1:
        p = np.repeat(p, 3, axis=2)
    elif c == 2:  # grey + alpha
        p = np.concatenate([np.repeat(p[..., :1], 3, axis=2), p[..., 1:]], axis=2)
    if p.shape[2] == 3:
        p = np.concatenate([p, np.full(p.shape[:2] + (1,), 255, np.uint8)], axis=2)
    return np.ascontiguousarray(p[..., :4])


# ---------------------------------------------------------------------------------------- MTL

def _obj_material_libraries(path: Path, where: str):
    """(the MTL files an OBJ names, each checked to exist; its usemtl names in file order)."""
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise InputError(f"{where}: cannot read {path} ({exc.strerror})") from None
    libs = []
    for rest in re.findall(r"^mtllib[ \t]+(.+?)\s*$", text, re.M):
        rest = rest.replace("\\", "/")
        # one name with spaces, else several names (the OBJ specification's list)
        libs += [(path.parent / name).resolve() for name in ([rest] if (path.parent / rest).is_file() else rest.split())]
    for lib in libs:
        if not lib.is_file():
            raise InputError(f"{where}: material library not found: {lib} (named by mtllib in {path.name})")
    order = list(dict.fromkeys(re.findall(r"^usemtl[ \t]+(.+?)\s*$", text, re.M)))
    return libs, order, text


def _obj_first_faces(text: str) -> dict:
    """{usemtl name: (3, 3) corners of its group's first face} of an OBJ's text. Only needed
    where the file names several material libraries, of which trimesh keeps the last one's
    materials alone: the parts are then matched to their groups by their first faces."""
    vertices, first, current = [], {}, None
    for line in text.splitlines():
        if line.startswith("v "):
            vertices.append(line.split()[1:4])
        elif line.startswith("usemtl"):
            current = line.split(None, 1)[1].strip() if len(line.split()) > 1 else ""
        elif line.startswith("f ") and current is not None and current not in first:
            corners = [int(w.split("/")[0]) for w in line.split()[1:4]]
            first[current] = np.array([vertices[c - 1 if c > 0 else len(vertices) + c] for c in corners], float)
    return first


def read_mtl(path: Path, where: str) -> dict:
    """{name: FileMaterial} of an MTL file (see the module docstring)."""
    try:
        lines = path.read_text(errors="replace").splitlines()
    except OSError as exc:
        raise InputError(f"{where}: cannot read material library {path} ({exc.strerror})") from None
    found, current = {}, None

    def numbers(values, key, low=0.0, high=1.0):
        """The statement's numbers, each finite and in [low, high] (reflectances: [0, 1])."""
        bad = f"{where}: {path.name}: material {current['name']!r}: {key} {' '.join(values)!r}"
        try:
            v = np.array([float(x) for x in values[:3]], float)
        except ValueError:
            raise InputError(f"{bad}: expected numbers") from None
        if not np.all(np.isfinite(v)) or np.any(v < low) or np.any(v > high):
            raise InputError(f"{bad}: out of range [{low:g}, {high:g}]")
        return v

    for raw in lines:
        words = raw.split("#", 1)[0].split()
        if not words:
            continue
        key, values = words[0], words[1:]
        if key == "newmtl":
            current = {"name": " ".join(values)}
            found[current["name"]] = current
        elif current is None:
            continue
        elif key in ("Kd", "Ks") and values and values[0] not in ("spectral", "xyz"):
            v = numbers(values, key)
            current[key] = np.repeat(v, 3)[:3] if len(v) == 1 else v
        elif key == "Ns" and values:
            current["Ns"] = float(numbers(values, key, 0.0, 1e5)[0])
        elif key == "map_Kd" and values:
            # Windows-style separators are common in MTL files exported there
            current["map_Kd"] = raw.split("#", 1)[0].split(None, 1)[1].strip().replace("\\", "/")
    out = {}
    for name, m in found.items():
        texture = None
        if "map_Kd" in m:
            texture = _mtl_texture(m["map_Kd"], path, where, name)
        if "Kd" not in m and texture is None:
            continue  # no colour in the file: the scene's material or the neutral grey
        diffuse = np.clip(m.get("Kd", np.ones(3)), 0.0, 1.0)
        ks = float(np.clip(np.mean(m["Ks"]), 0.0, 1.0)) if "Ks" in m else 0.0
        out[name] = FileMaterial(name, diffuse, ks, float(np.clip(m.get("Ns", 50.0), 1.0, 1e5)), texture)
    return out


def _mtl_texture(spec: str, mtl: Path, where: str, material: str) -> TextureImage:
    """The texture of a ``map_Kd`` statement: options (``-clamp on`` is kept; others are said
    and ignored), then the file name, relative to the MTL file."""
    try:
        words = shlex.split(spec)
    except ValueError:
        words = spec.split()
    clamp, ignored, i = False, [], 0
    takes = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1, "-imfchan": 1,
             "-mm": 2, "-o": 3, "-s": 3, "-t": 3, "-texres": 1}
    while i < len(words) - 1 and words[i] in takes:
        n = takes[words[i]]
        if words[i] == "-clamp":
            clamp = words[i + 1].lower() == "on"
        else:
            ignored.append(words[i])
        i += 1 + n
    name = " ".join(words[i:])
    if ignored:
        notice(f"{where}: {mtl.name}: material {material!r}: map_Kd options {' '.join(ignored)} are not supported and were ignored")
    pixels = read_texture_file((mtl.parent / name).resolve(), f"{where}: {mtl.name}: material {material!r}: map_Kd")
    wrap = "clamp" if clamp else "repeat"
    return TextureImage(f"{mtl.parent / name}", pixels, (wrap, wrap))


# --------------------------------------------------------------------------------------- glTF

def _gltf_json(path: Path) -> dict | None:
    """The JSON document of a .gltf or .glb file, or None if it cannot be parsed (trimesh
    then reports the problem)."""
    try:
        data = path.read_bytes()
        if path.suffix.lower() == ".glb":
            if data[:4] != b"glTF":
                return None
            length, kind = struct.unpack_from("<I4s", data, 12)
            if kind != b"JSON":
                return None
            return json.loads(data[20:20 + length])
        return json.loads(data)
    except (OSError, ValueError, struct.error):
        return None


def _gltf_materials(doc: dict | None) -> dict:
    """{name: (base colour factor (4,), metallic, roughness, (wrapS, wrapT) or None)} of a
    glTF document's uniquely named materials, with the specification's defaults."""
    if not doc:
        return {}
    mats = doc.get("materials", [])
    names = [m.get("name") for m in mats]
    out = {}
    for m in mats:
        name = m.get("name")
        if not name or names.count(name) != 1:
            continue
        pbr = m.get("pbrMetallicRoughness", {})
        factor = np.array(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0]), float)
        wrap = None
        tex = pbr.get("baseColorTexture")
        if tex is not None:
            try:
                texture = doc["textures"][tex["index"]]
                sampler = doc.get("samplers", [])[texture["sampler"]] if "sampler" in texture else {}
                wrap = (_GLTF_WRAP.get(sampler.get("wrapS", 10497), "repeat"),
                        _GLTF_WRAP.get(sampler.get("wrapT", 10497), "repeat"))
            except (KeyError, IndexError, TypeError):
                wrap = None
        out[name] = (factor, float(pbr.get("metallicFactor", 1.0)), float(pbr.get("roughnessFactor", 1.0)), wrap)
    return out


def _pil_pixels(image):
    """(h, w, 4) uint8 RGBA of a Pillow image: 16-bit and 32-bit grey scaled to 8 bits (Pillow's
    own conversion clips them), float grey read as [0, 1], palette and CMYK images converted."""
    if image.mode.startswith("I") or image.mode == "F":
        values = np.asarray(image, dtype=np.float64)
        scale = 255.0 if image.mode == "F" else 255.0 / 65535.0  # PNG and TIFF grey: 16 bits
        return _rgba(np.clip(np.round(values * scale), 0, 255).astype(np.uint8))
    if image.mode not in ("RGBA", "RGB", "L", "LA"):
        image = image.convert("RGBA")
    return _rgba(np.asarray(image))


def _texture_material(visual, json_materials, where, part):
    """A FileMaterial from trimesh's TextureVisuals (PBR or simple), or None."""
    material = getattr(visual, "material", None)
    if material is None:
        return None
    name = getattr(material, "name", None) or part
    if hasattr(material, "baseColorFactor") or hasattr(material, "baseColorTexture"):
        factor = getattr(material, "baseColorFactor", None)
        metallic = getattr(material, "metallicFactor", None)
        roughness = getattr(material, "roughnessFactor", None)
        image = getattr(material, "baseColorTexture", None)
        wrap = None
        if name in json_materials:
            factor, metallic, roughness, wrap = json_materials[name]
            for key, value in (("baseColorFactor", factor), ("metallicFactor", metallic), ("roughnessFactor", roughness)):
                if not np.all(np.isfinite(value)) or np.any(np.asarray(value) < 0) or np.any(np.asarray(value) > 1):
                    raise InputError(f"{where}: material {name!r}: {key} = {np.asarray(value).tolist()}: out of range [0, 1]")
        elif factor is not None:
            factor = np.asarray(factor, float) / (255.0 if np.asarray(factor).dtype == np.uint8 else 1.0)
        if factor is None and image is None:
            return None
        factor = np.ones(4) if factor is None else np.asarray(factor, float)
        # glTF's defaults: metallic 1, roughness 1 (the specification, not trimesh's None)
        diffuse, ks, exponent = phong_from_metallic_roughness(factor[:3], 1.0 if metallic is None else metallic,
                                                              1.0 if roughness is None else roughness)
        texture = None
        if image is not None:
            try:
                pixels = _pil_pixels(image)
            except (OSError, ValueError) as exc:
                raise InputError(f"{where}: material {name!r}: cannot read its baseColorTexture "
                                 f"({' '.join(str(exc).split())[:100]})") from None
            texture = TextureImage(f"{where}: material {name!r}: baseColorTexture", pixels, wrap or ("repeat", "repeat"))
        return FileMaterial(name, np.clip(diffuse, 0.0, 1.0), ks, exponent, texture)
    return None  # OBJ materials come from the MTL file itself


def load_model(path: Path, where: str) -> list:
    """The parts of a model file (`ModelPart`s, in the file's frame); an InputError naming
    the file if it, its material library or a texture cannot be read."""
    import trimesh

    if not path.is_file():
        raise InputError(f"{where}.mesh: file not found: {path}")
    suffix = path.suffix.lower()
    mtl, usemtl_order, first_faces = {}, [], {}
    if suffix == ".obj":
        libs, usemtl_order, text = _obj_material_libraries(path, f"{where}.mesh")
        for lib in libs:
            mtl.update(read_mtl(lib, f"{where}.mesh"))
        if len(libs) > 1:
            try:
                first_faces = _obj_first_faces(text)
            except (ValueError, IndexError) as exc:
                raise InputError(f"{where}.mesh: cannot read {path} ({exc})") from None
    gltf = suffix in (".gltf", ".glb")
    doc = _gltf_json(path) if gltf else None
    json_materials = _gltf_materials(doc)
    for k, image in enumerate((doc or {}).get("images", [])):
        uri = image.get("uri") if isinstance(image, dict) else None
        if isinstance(uri, str) and not uri.startswith("data:"):
            from urllib.parse import unquote

            file = (path.parent / unquote(uri)).resolve()
            if not file.is_file():  # trimesh would drop the texture without a word
                raise InputError(f"{where}.mesh: {path.name}: image {k}: texture file not found: {file}")
    try:
        loaded = trimesh.load(str(path), force="scene", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise InputError(f"{where}.mesh: cannot read {path} ({type(exc).__name__}: {str(exc)[:120]})") from None
    parts = []
    for node in loaded.graph.nodes_geometry:
        transform, geometry_name = loaded.graph[node]
        mesh = loaded.geometry[geometry_name]
        if not hasattr(mesh, "faces") or len(getattr(mesh, "faces", ())) == 0:
            continue  # points and lines in a model file cast no shadow
        v = np.asarray(mesh.vertices, float) @ np.asarray(transform, float)[:3, :3].T + np.asarray(transform, float)[:3, 3]
        f = np.asarray(mesh.faces, np.int64)
        if np.linalg.det(np.asarray(transform, float)[:3, :3]) < 0:
            f = f[:, ::-1]
        visual = getattr(mesh, "visual", None)
        kind = getattr(visual, "kind", None)
        uv, colour, material = None, None, None
        file_material = getattr(visual, "material", None)
        mat_name = getattr(file_material, "name", None)
        raw_uv = getattr(visual, "uv", None)
        if raw_uv is not None and len(raw_uv) == len(v):
            uv = np.asarray(raw_uv, float)
        if first_faces:  # (an OBJ with several libraries: see `_obj_first_faces`)
            own = np.asarray(mesh.vertices, float)[f[0]] if len(f) else None
            mat_name = next((m for m, c in first_faces.items() if own is not None and
                             (np.allclose(c, own) or np.allclose(c, own[::-1]))), mat_name)
        if suffix == ".obj" and mat_name in mtl:
            material = mtl[mat_name]
        elif kind == "texture":
            material = _texture_material(visual, json_materials, f"{where}.mesh: {path.name}", str(node))
        if material is not None and material.texture is not None and uv is None:
            notice(f"{where}.mesh: {path.name}: part {node!r} has a texture but no texture coordinates: "
                   "its material's colour factor is used alone")
            material = FileMaterial(material.name, material.diffuse, material.specular, material.shininess)
        if kind in ("vertex", "face"):
            if kind == "face":  # one colour per face: give each face its own three vertices
                rgba = np.repeat(np.asarray(visual.face_colors, float), 3, axis=0)
                v, f = v[f].reshape(-1, 3), np.arange(3 * len(f), dtype=np.int64).reshape(-1, 3)
                uv = None
            else:
                rgba = np.asarray(visual.vertex_colors, float)
            rgb = rgba[:, :3] / 255.0
            colour = rgb if gltf else srgb_to_linear(rgb)  # glTF COLOR_0 is linear
        # an OBJ part is its usemtl group: named by its material (trimesh's node names are the file's)
        name = mat_name if suffix == ".obj" and mat_name else str(node)
        aliases = tuple(a for a in dict.fromkeys([str(node), str(geometry_name), mat_name]) if a and a != name)
        parts.append(ModelPart(name, v, f, uv, colour, material, aliases))
    if not parts:
        raise InputError(f"{where}: mesh is empty (no vertices or no triangles): {path}")
    if usemtl_order:
        # the file's order (where coplanar faces tie, the part drawn first wins), not trimesh's
        rank = {name: k for k, name in enumerate(usemtl_order)}
        parts.sort(key=lambda p: min([rank.get(a, len(rank)) for a in (p.name, *p.aliases)]))
    return parts

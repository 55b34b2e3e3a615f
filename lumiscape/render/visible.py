"""Visible-surface extraction (paper §6; Table 1 row "visible surface extraction").

A z-buffer pass from the camera fills float and integer targets: position relative to the
camera, geometric normal, material and object ids, and the index of the nearest triangle
(`VisibleSurfaces.gbuffer`). The calculation point of each pixel is then computed again in
float64 on the CPU, where the pixel's ray meets that triangle's plane, so that points stay
exact far from the origin and at any depth (the float32 target agrees with it to float32
precision; a test checks). Normals are the triangles' geometric normals turned toward the
camera (back faces and flipped windings are seen from the side the camera is on).

Depth: reversed and infinite. The depth attachment is 32-bit float, clip depth runs over
[0, w] (glClipControl GL_ZERO_TO_ONE), window depth is ``near / distance`` (1 at the near
plane, 0 at infinity; cleared to 0, tested with GREATER), and the near plane sits at
`NEAR_FRACTION` of a lower bound of the camera's distance to the nearest triangle. Float32 keeps about
1e-7 of the value at every magnitude, so two surfaces are told apart where their distances
along the ray differ by more than a few 1e-7 of the distance, whatever the distance and
whatever the near plane; nothing is cut off at the far end. Where two surfaces are coplanar
within that, the triangle drawn first wins (GREATER fails on a tie, and GL keeps the order of
primitives within a draw): the one earlier in the scene's triangle order, i.e. the object
listed earlier in the scene file. The old 24-bit depth with its near plane at 1e-6 of the far
distance resolved only metres at a few hundred metres (the visible-surface issue).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiscape.arrays import triangle_bounds
from lumiscape.errors import InputError, notice
from lumiscape.gpu.constants import NO_TEXTURE, VISIBLE_BINDINGS
from lumiscape.gpu.shaders import program
from lumiscape.scene.models import WRAP_MODES, srgb_to_linear

# Near plane as a fraction of the camera's distance to the nearest triangle: anything nearer
# than the nearest triangle would be empty space, and float depth loses nothing by a small
# near plane (its precision is relative), so a safety factor of 2 costs nothing.
NEAR_FRACTION = 0.5
# Camera on (or within rounding of) a surface: the near plane still needs a positive distance.
MIN_NEAR_M = 1e-6
# G-buffer bytes per pixel: primitive i32, position, normal and base colour 4 x f32, ids 2 x
# i32, texture coordinates 2 x f32, f32 depth.
GBUFFER_BYTES_PER_PIXEL = 4 + 16 + 16 + 8 + 16 + 8 + 4
# The G-buffer's colour targets: (components, dtype) of primitive, position, normal, ids,
# base colour, texture coordinates (the fragment shader's locations 0-5).
GBUFFER_TARGETS = ((1, "i4"), (4, "f4"), (4, "f4"), (2, "i4"), (4, "f4"), (2, "f4"))
# Textures: every colour texture of the scene, decoded to linear half floats and resampled
# to one square side, in one texture array, so that the whole scene is one draw whatever the
# number of textures (an atlas would need padding against mipmap bleeding and could not
# repeat a texture across a face). The side is the largest texture's, as a power of two, at
# most MAX_TEXTURE_SIDE, and smaller where the array would exceed TEXTURE_BUDGET_BYTES.
MAX_TEXTURE_SIDE = 2048
TEXTURE_BUDGET_BYTES = 512 << 20


@dataclass
class VisibleSurfaces:
    """primitive (rows, cols) int64 triangle index or -1; points (n, 3) world m; normals (n, 3)
    world unit vectors turned toward the camera; pixels (n,) flat pixel index of each point
    (rows top to bottom); rays (n, 3) unit view directions; albedo (n, 3) the base colour
    (material factor x vertex colour x texture sampled at the pixel, mipmapped); depth (n,) distance along the
    camera's viewing axis, m (OpenEXR's Z); near_m the near plane used, m; object_index (n,)
    the scene object of each point."""

    primitive: np.ndarray
    pixels: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    rays: np.ndarray
    gbuffer: dict
    depth: np.ndarray | None = None
    near_m: float = 0.0
    object_index: np.ndarray | None = None
    albedo: np.ndarray | None = None  # (n, 3) linear diffuse reflectance at each point (texture included)


def triangle_normals(vertices, triangles) -> np.ndarray:
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def nearest_triangle_distance(vertices_rel, triangles) -> float:
    """A lower bound (m) of the distance from the origin of `vertices_rel` (camera-relative
    positions, float64) to the nearest of `triangles`, exact where the nearest point lies
    inside a triangle: each triangle is at least as far as its bounding box and as its plane,
    and the nearest vertex bounds the minimum from above, so only the triangles whose box is
    nearer than that vertex need their plane."""
    corners = vertices_rel[triangles]                               # (n, 3, 3)
    lo, hi = triangle_bounds(corners)
    box_distance = np.linalg.norm(np.maximum(np.maximum(lo, -hi), 0.0), axis=1)
    bound = float(np.sqrt((vertices_rel[np.unique(triangles)] ** 2).sum(axis=1).min()))
    near = np.nonzero(box_distance <= bound)[0]
    c = corners[near]
    n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    length = np.linalg.norm(n, axis=1)
    plane = np.abs(np.einsum("ij,ij->i", n, c[:, 0])) / np.where(length > 0, length, 1.0)
    return float(np.maximum(box_distance[near], np.where(length > 0, plane, 0.0)).min())


def texture_side(textures, max_side) -> int:
    """The common side (texels) of the scene's texture array (see TEXTURE_BUDGET_BYTES)."""
    if not textures:
        return 1
    side = 1
    while side < min(max(max(t.pixels.shape[:2]) for t in textures), max_side):
        side *= 2
    # half floats, four channels, a third more for the mipmaps
    while side > 1 and len(textures) * side * side * 8 * 4 / 3 > TEXTURE_BUDGET_BYTES:
        side //= 2
    return min(side, max_side)


def texture_layers(textures, side) -> np.ndarray:
    """(layers, side, side, 4) float16 linear RGBA of `textures` (`models.TextureImage`),
    each decoded from sRGB and resampled to side x side; row 0 is the bottom of the image, as
    GL's t = 0 (trimesh's texture coordinates). A larger texture is first reduced in its 8-bit
    values (Lanczos; memory stays that of the 8-bit image) and said once on stderr; a smaller
    one is enlarged in linear values (bilinear)."""
    from PIL import Image

    out = np.empty((max(len(textures), 1), side, side, 4), np.float16)
    out[0] = 1.0
    for k, tex in enumerate(textures):
        pixels = tex.pixels
        if max(pixels.shape[:2]) > side:
            if (tex.name, side) not in _REDUCED:
                _REDUCED.add((tex.name, side))
                notice(f"{tex.name}: {pixels.shape[1]} x {pixels.shape[0]} texels resampled to {side} x {side} "
                       f"(the scene's texture array; at most {MAX_TEXTURE_SIDE} a side, {TEXTURE_BUDGET_BYTES >> 20} MiB)")
            pixels = np.asarray(Image.fromarray(pixels, mode="RGBA").resize((side, side), Image.Resampling.LANCZOS))
        linear = srgb_to_linear(pixels[..., :3] / 255.0).astype(np.float32)
        channels = [linear[..., c] for c in range(3)] + [(pixels[..., 3] / 255.0).astype(np.float32)]
        if linear.shape[:2] != (side, side):
            channels = [np.asarray(Image.fromarray(c, mode="F").resize((side, side), Image.Resampling.BILINEAR))
                        for c in channels]
        out[k] = np.clip(np.stack(channels, axis=-1), 0.0, 1.0)[::-1]
    return out


_REDUCED = set()  # (texture, side) pairs already said


def material_table(scene) -> np.ndarray:
    """The fragment shader's Materials buffer: per material, (r, g, b, 0) float32 then
    (texture layer or -1, wrap s, wrap t, 0) int32, as raw bytes of a (m, 8) int32 array."""
    m = max(len(scene.materials), 1)
    table = np.zeros((m, 8), np.int32)
    factors = table[:, :4].view(np.float32)
    for k, mat in enumerate(scene.materials):
        factors[k, :3] = mat.diffuse
        tex = scene.textures[mat.texture] if mat.texture >= 0 else None
        table[k, 4] = mat.texture if tex is not None else NO_TEXTURE
        table[k, 5:7] = [WRAP_MODES.index(w) for w in tex.wrap] if tex is not None else 0
    return table


def _texture_array(gl, scene):
    ctx = gl.ctx
    limit = int(ctx.info["GL_MAX_TEXTURE_SIZE"])
    side = texture_side(scene.textures, min(MAX_TEXTURE_SIDE, limit))
    layers = texture_layers(scene.textures, side)
    tex = ctx.texture_array((side, side, len(layers)), 4, layers.tobytes(), dtype="f2")
    tex.build_mipmaps()
    tex.filter = (ctx.LINEAR_MIPMAP_LINEAR, ctx.LINEAR)
    # the array on one unit per pair of wrap modes (the shader's 3 * wrap_s + wrap_t)
    pairs = [(s, t) for s in WRAP_MODES for t in WRAP_MODES]
    samplers = [gl.bind_wrap_sampler(tex, unit, s, t) for unit, (s, t) in enumerate(pairs)]
    return tex, samplers


def _gbuffer_targets(gl, width, height):
    """The G-buffer's targets, depth and framebuffer; an image the device cannot hold is an
    InputError that says the limit (not a GL error from deep inside)."""
    ctx = gl.ctx
    limit = min(int(ctx.info["GL_MAX_TEXTURE_SIZE"]), *(int(v) for v in ctx.info["GL_MAX_VIEWPORT_DIMS"]))
    if width > limit or height > limit:
        raise InputError(f"image {width} x {height}: beyond the GL device's limit of {limit} pixels a side ({gl.backend})")
    made = []
    try:
        for comps, dtype in GBUFFER_TARGETS:
            made.append(ctx.texture((width, height), comps, dtype=dtype))
        made.append(gl.float_depth_renderbuffer((width, height)))
        fbo = ctx.framebuffer(color_attachments=made[:-1], depth_attachment=made[-1])
    except Exception as exc:  # moderngl raises plain Errors for a framebuffer the device cannot make
        for obj in made:
            obj.release()
        mib = width * height * GBUFFER_BYTES_PER_PIXEL / 2 ** 20
        raise InputError(f"image {width} x {height}: the GL device cannot make its {mib:,.0f} MiB G-buffer "
                         f"({' '.join(str(exc).split())}); use a smaller --width/--height") from None
    return made[:-1], made[-1], fbo


def extract_visible_surfaces(gl, scene, camera) -> VisibleSurfaces:
    ctx = gl.ctx
    gl.make_current()
    width, height = camera.width, camera.height
    rel = scene.vertices - camera.position
    prim = np.full((height, width), -1, dtype=np.int64)
    near = 0.0
    if scene.n_polygons:
        near = max(NEAR_FRACTION * nearest_triangle_distance(rel, scene.triangles), MIN_NEAR_M)
        prog = program(ctx, "visible")
        # moderngl writes a numpy matrix row by row; GLSL reads it column by column: transpose.
        prog["view_projection"].write(np.ascontiguousarray(camera.reversed_z_projection(near).T, dtype="f4").tobytes())
        vbo = ctx.buffer(np.ascontiguousarray(rel, dtype="f4").tobytes())
        uv_vbo = ctx.buffer(np.ascontiguousarray(_per_vertex(scene.uv, len(rel), 0.0, 2), dtype="f4").tobytes())
        colour_vbo = ctx.buffer(np.ascontiguousarray(_per_vertex(scene.vertex_colour, len(rel), 1.0, 3), dtype="f4").tobytes())
        ibo = ctx.buffer(np.ascontiguousarray(scene.triangles, dtype="u4").tobytes())
        tri_n = np.zeros((scene.n_polygons, 4), "f4")
        tri_n[:, :3] = triangle_normals(scene.vertices, scene.triangles)
        ids = np.stack([scene.triangle_material, scene.triangle_object], 1).astype("i4")
        normals_ssbo, ids_ssbo = ctx.buffer(tri_n.tobytes()), ctx.buffer(ids.tobytes())
        materials_ssbo = ctx.buffer(material_table(scene).tobytes())
        normals_ssbo.bind_to_storage_buffer(VISIBLE_BINDINGS["TRIANGLE_NORMALS"])
        ids_ssbo.bind_to_storage_buffer(VISIBLE_BINDINGS["TRIANGLE_IDS"])
        materials_ssbo.bind_to_storage_buffer(VISIBLE_BINDINGS["MATERIALS"])
        textures, samplers = _texture_array(gl, scene)  # bound to units 0-8
        prog["base_colour_textures"].value = list(range(len(samplers)))
        vao = ctx.vertex_array(prog, [(vbo, "3f", "in_position"), (uv_vbo, "2f", "in_uv"),
                                      (colour_vbo, "3f", "in_colour")], index_buffer=ibo, index_element_size=4)
        targets, depth, fbo = _gbuffer_targets(gl, width, height)
        try:
            fbo.use()
            fbo.viewport = (0, 0, width, height)
            fbo.clear(depth=0.0)
            for tex, (comps, dtype) in zip(targets, GBUFFER_TARGETS):
                tex.write(np.zeros((height, width, comps), dtype=dtype).tobytes())
            gl.clip_depth_zero_to_one(True)
            ctx.enable(ctx.DEPTH_TEST)
            ctx.depth_func = ">"
            ctx.disable(ctx.CULL_FACE)
            vao.render(mode=ctx.TRIANGLES)
        finally:
            # Every other pass runs with GL's defaults.
            ctx.depth_func = "<"
            ctx.disable(ctx.DEPTH_TEST)
            gl.clip_depth_zero_to_one(False)

        def read(index, comps, dtype):
            raw = np.frombuffer(fbo.read(components=comps, attachment=index, dtype=dtype), dtype=np.dtype(dtype))
            return raw.reshape(height, width, comps)[::-1]

        prim = read(0, 1, "i4")[..., 0].astype(np.int64) - 1
        ids_img = read(3, 2, "i4")
        gbuffer = {"position": read(1, 4, "f4")[..., :3], "normal": read(2, 4, "f4")[..., :3],
                   "material": ids_img[..., 0], "object": ids_img[..., 1], "primitive": prim,
                   "albedo": read(4, 4, "f4")[..., :3], "uv": read(5, 2, "f4")}
        for obj in [vao, vbo, uv_vbo, colour_vbo, ibo, fbo, depth, normals_ssbo, ids_ssbo, materials_ssbo,
                    textures] + samplers + targets:  # (prog: shared, cached)
            obj.release()
    else:
        gbuffer = {"primitive": prim, "albedo": np.zeros((height, width, 3), np.float32)}
    rays = camera.pixel_rays().reshape(-1, 3)
    pixels = np.nonzero(prim.ravel() >= 0)[0]
    tri = prim.ravel()[pixels]
    n = triangle_normals(scene.vertices, scene.triangles[tri]) if len(tri) else np.zeros((0, 3))
    d = rays[pixels]
    a = scene.vertices[scene.triangles[tri, 0]] if len(tri) else np.zeros((0, 3))
    denom = np.einsum("ij,ij->i", n, d)
    safe = np.where(np.abs(denom) > 1e-12, denom, np.copysign(1e-12, denom + 1e-300))
    t = np.einsum("ij,ij->i", n, a - camera.position) / safe
    points = camera.position + t[:, None] * d
    n = np.where((denom > 0)[:, None], -n, n)
    axis_depth = t * (d @ camera.basis()[2])
    albedo = gbuffer["albedo"].reshape(-1, 3)[pixels].astype(float)
    return VisibleSurfaces(prim, pixels, points, n, d, gbuffer, axis_depth, near, scene.triangle_object[tri], albedo)


def _per_vertex(values, n, fill, width):
    """(n, width) per-vertex values, `fill` where the scene has none (built without them)."""
    if values is None or len(values) != n:
        return np.full((n, width), fill)
    return values

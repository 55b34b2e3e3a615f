"""Visible-surface extraction (SPEC §6; Table 1 row "visible surface extraction").

A z-buffer pass from the camera fills float and integer targets: position relative to the
camera, geometric normal, material and object ids, and the index of the nearest triangle
(`VisibleSurfaces.gbuffer`). The calculation point of each pixel is then computed again in
float64 on the CPU, where the pixel's ray meets that triangle's plane, so that points stay
exact far from the origin and at any depth (the float32 target agrees with it to float32
precision; a test checks). Normals are the triangles' geometric normals turned toward the
camera (back faces and flipped windings are seen from the side the camera is on).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .gl.shaders import program


@dataclass
class VisibleSurfaces:
    """primitive (H, W) int64 triangle index or -1; points (n, 3) world m; normals (n, 3);
    pixels (n,) flat pixel index of each point; rays (n, 3) unit view directions."""

    primitive: np.ndarray
    pixels: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    rays: np.ndarray
    gbuffer: dict


def triangle_normals(vertices, triangles) -> np.ndarray:
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def extract_visible_surfaces(gl, scene, camera) -> VisibleSurfaces:
    ctx = gl.ctx
    gl.make_current()
    W, H = camera.width, camera.height
    rel = scene.vertices - camera.position
    prim = np.full((H, W), -1, dtype=np.int64)
    if scene.n_polygons:
        lo, hi = rel.min(axis=0), rel.max(axis=0)
        far = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi)))) * 1.01 + 1.0
        near = max(far * 1e-6, 1e-4)
        prog = program(ctx, "visible")
        prog["view_projection"].write(camera.view_projection(near, far).astype("f4").tobytes())
        vbo = ctx.buffer(np.ascontiguousarray(rel, dtype="f4").tobytes())
        ibo = ctx.buffer(np.ascontiguousarray(scene.triangles, dtype="u4").tobytes())
        tri_n = np.zeros((scene.n_polygons, 4), "f4")
        tri_n[:, :3] = triangle_normals(scene.vertices, scene.triangles)
        ids = np.stack([scene.triangle_material, scene.triangle_object], 1).astype("i4")
        normals_ssbo, ids_ssbo = ctx.buffer(tri_n.tobytes()), ctx.buffer(ids.tobytes())
        normals_ssbo.bind_to_storage_buffer(0)
        ids_ssbo.bind_to_storage_buffer(1)
        vao = ctx.vertex_array(prog, [(vbo, "3f", "in_position")], index_buffer=ibo, index_element_size=4)
        targets = [ctx.texture((W, H), 1, dtype="i4"), ctx.texture((W, H), 4, dtype="f4"),
                   ctx.texture((W, H), 4, dtype="f4"), ctx.texture((W, H), 2, dtype="i4")]
        depth = ctx.depth_renderbuffer((W, H))
        fbo = ctx.framebuffer(color_attachments=targets, depth_attachment=depth)
        fbo.use()
        fbo.viewport = (0, 0, W, H)
        fbo.clear(depth=1.0)
        for tex, comps, dtype in zip(targets, (1, 4, 4, 2), ("i4", "f4", "f4", "i4")):
            tex.write(np.zeros((H, W, comps), dtype=dtype).tobytes())
        ctx.enable(ctx.DEPTH_TEST)
        ctx.disable(ctx.CULL_FACE)
        vao.render(mode=ctx.TRIANGLES)
        ctx.disable(ctx.DEPTH_TEST)

        def read(index, comps, dtype):
            raw = np.frombuffer(fbo.read(components=comps, attachment=index, dtype=dtype), dtype=np.dtype(dtype))
            return raw.reshape(H, W, comps)[::-1]

        prim = read(0, 1, "i4")[..., 0].astype(np.int64) - 1
        ids_img = read(3, 2, "i4")
        gbuffer = {"position": read(1, 4, "f4")[..., :3], "normal": read(2, 4, "f4")[..., :3],
                   "material": ids_img[..., 0], "object": ids_img[..., 1], "primitive": prim}
        for obj in [vao, vbo, ibo, fbo, depth, normals_ssbo, ids_ssbo] + targets:  # (prog: shared, cached)
            obj.release()
    else:
        gbuffer = {"primitive": prim}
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
    return VisibleSurfaces(prim, pixels, points, n, d, gbuffer)

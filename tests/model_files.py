"""The tests' own writer of model files, through trimesh's exporters (no downloaded assets).

Used by tests/test_models.py and by scripts/write_site.py, which writes the second real
scene (scenes/site/). Every file is deterministic: fixed shapes, colours and textures.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image


def checker_pixels(cells=8, texels_per_cell=1, marker=(255, 0, 0)):
    """(h, w, 3) uint8 checkerboard, white where (row + column) is even, black elsewhere,
    with the image's top-left cell (row 0 = the top of the image) in `marker` colour."""
    n = cells * texels_per_cell
    rows, cols = np.indices((n, n)) // texels_per_cell
    px = np.where(((rows + cols) % 2 == 0)[..., None], 255, 0).astype(np.uint8).repeat(3, axis=2)
    px[:texels_per_cell, :texels_per_cell] = marker
    return px


def pbr(name, colour=(1.0, 1.0, 1.0), metallic=0.0, roughness=1.0, texture=None):
    """A glTF metallic-roughness material (colour: linear base colour factor)."""
    return trimesh.visual.material.PBRMaterial(
        name=name, baseColorFactor=[*colour, 1.0], metallicFactor=metallic, roughnessFactor=roughness,
        baseColorTexture=None if texture is None else Image.fromarray(texture))


def textured_quad(size, uv_max=1.0, material=None):
    """A square (size x size m) in the file's x-y plane, from (0, 0), facing +z, texture
    coordinates from (0, 0) to (uv_max, uv_max) along +x and +y."""
    quad = trimesh.Trimesh([[0, 0, 0], [size, 0, 0], [size, size, 0], [0, size, 0]], [[0, 1, 2], [0, 2, 3]], process=False)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) * uv_max
    quad.visual = trimesh.visual.TextureVisuals(uv=uv, material=material or pbr("Checker", texture=checker_pixels()))
    return quad


def coloured_box(extents, centre, material):
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(centre)
    box.visual = trimesh.visual.TextureVisuals(material=material)
    return box


def write_glb(path, parts: dict):
    """A GLB of named parts {name: Trimesh with visuals}."""
    trimesh.Scene(parts).export(path)
    return Path(path)


def edit_glb_json(path, edit):
    """Rewrite a GLB's JSON chunk after `edit(doc)` changed it in place."""
    data = Path(path).read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + length])
    edit(doc)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + length:]
    body = struct.pack("<I4s", len(text), b"JSON") + text + rest
    Path(path).write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)


def set_gltf_wrap(path, wrap_s, wrap_t):
    """Give every texture of a GLB a sampler with these glTF wrap codes (10497 repeat, 33071
    clamp to edge, 33648 mirrored repeat): trimesh's exporter writes none."""
    def edit(doc):
        doc["samplers"] = [{"wrapS": wrap_s, "wrapT": wrap_t}]
        for tex in doc.get("textures", []):
            tex["sampler"] = 0

    edit_glb_json(path, edit)


def write_obj_with_groups(folder, name="groups", materials=None):
    """An OBJ + MTL: three squares side by side along x, each its own ``usemtl`` group.
    materials: {name: (Kd, Ks or None, Ns or None)}."""
    folder = Path(folder)
    materials = materials or {"Red": ((0.8, 0.1, 0.1), (0.3, 0.3, 0.3), 40.0),
                              "Green": ((0.1, 0.6, 0.2), None, None),
                              "Blue": ((0.15, 0.2, 0.7), None, None)}
    lines = [f"newmtl {m}\nKd {kd[0]} {kd[1]} {kd[2]}\n" + (f"Ks {ks[0]} {ks[1]} {ks[2]}\n" if ks else "")
             + (f"Ns {ns}\n" if ns else "") for m, (kd, ks, ns) in materials.items()]
    (folder / f"{name}.mtl").write_text("".join(lines))
    obj = [f"mtllib {name}.mtl"]
    for k, m in enumerate(materials):
        x = 2.0 * k
        obj += [f"v {x} 0 0", f"v {x + 1} 0 0", f"v {x + 1} 1 0", f"v {x} 1 0"]
    for k, m in enumerate(materials):
        b = 4 * k
        obj += [f"usemtl {m}", f"f {b + 1} {b + 2} {b + 3}", f"f {b + 1} {b + 3} {b + 4}"]
    (folder / f"{name}.obj").write_text("\n".join(obj) + "\n")
    return folder / f"{name}.obj"


def truck_parts():
    """A truck in glTF's frame (y up, +z forward, metres): a body on four wheels whose axles
    run along x; the wheels reach down to y = 0."""
    body = coloured_box([2.0, 1.6, 5.0], [0.0, 1.5, 0.0], pbr("Paint", (0.6, 0.05, 0.05)))
    parts = {"body": body}
    for k, (x, z) in enumerate([(-1.1, -1.6), (1.1, -1.6), (-1.1, 1.6), (1.1, 1.6)]):
        wheel = trimesh.creation.cylinder(radius=0.45, height=0.3, sections=24)
        wheel.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # axle along x
        wheel.apply_translation([x, 0.45, z])
        wheel.visual = trimesh.visual.TextureVisuals(material=pbr("Tyre", (0.03, 0.03, 0.03)))
        parts[f"wheel{k}"] = wheel
    return parts


def vertex_coloured_triangle(colours=((255, 0, 0), (0, 255, 0), (0, 0, 255))):
    return trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]],
                           vertex_colors=[[*c, 255] for c in colours], process=False)


# ----------------------------------------------------------------------------- the site scene

def _noise_texture(n, base, spread, seed):
    """(n, n, 3) uint8: a colour with per-texel variation (grass, brick, roofing)."""
    rng = np.random.default_rng(seed)
    tex = np.asarray(base, float)[None, None] + spread * rng.standard_normal((n, n, 1))
    return np.clip(tex, 0, 255).astype(np.uint8)


def brick_pixels(n=128):
    """(n, n, 3) uint8 bricks in running bond with light mortar joints."""
    px = _noise_texture(n, (150, 62, 44), 10.0, 3)
    rows = np.arange(n) // 8
    for r in range(n):
        if r % 8 == 0:
            px[r] = (200, 195, 185)
        offset = 8 if rows[r] % 2 else 0
        px[r, (np.arange(n) + offset) % 16 == 0] = (200, 195, 185)
    return px


def terrain_height(x, y):
    """Gentle hills, m: the site terrain's surface."""
    return 1.5 * np.sin(x / 23.0) * np.cos(y / 31.0) + 0.02 * x


def write_site(folder):
    """Write the second real scene's model files into `folder`: a textured terrain (glTF),
    buildings with brick walls, glass and roofs (OBJ + MTL with textures), trees (PLY with
    vertex colours). scenes/site.toml places them, with a ground plane under the terrain."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    # terrain: a 48 x 48 grid over 120 m, y-up as glTF is, grass texture repeated every 10 m
    n, size = 48, 120.0
    xs = np.linspace(-size / 2, size / 2, n + 1)
    gx, gy = np.meshgrid(xs, xs)
    z = terrain_height(gx, gy)
    verts = np.stack([gx.ravel(), z.ravel(), -gy.ravel()], axis=1)  # glTF frame: (x, up, -north)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    terrain = trimesh.Trimesh(verts, faces, process=False)
    uv = np.stack([gx.ravel(), gy.ravel()], axis=1) / 10.0
    terrain.visual = trimesh.visual.TextureVisuals(uv=uv, material=pbr("Grass", texture=_noise_texture(64, (70, 115, 45), 14.0, 1)))
    write_glb(folder / "terrain.glb", {"terrain": terrain})
    # buildings: one OBJ, brick walls (textured), glass bands, dark roofs
    Image.fromarray(brick_pixels()).save(folder / "brick.png")
    Image.fromarray(_noise_texture(32, (60, 60, 66), 6.0, 2)).save(folder / "roof.png")
    (folder / "buildings.mtl").write_text(
        "newmtl Brick\nKd 1 1 1\nmap_Kd brick.png\n"
        "newmtl Glass\nKd 0.05 0.07 0.08\nKs 0.6 0.6 0.6\nNs 800\n"
        "newmtl Roof\nKd 1 1 1\nKs 0.05 0.05 0.05\nNs 20\nmap_Kd roof.png\n")
    obj, vt, count = ["mtllib buildings.mtl"], [], 0
    groups = {"Brick": [], "Glass": [], "Roof": []}

    def quad(group, corners, u_len, v_len):
        nonlocal count
        for p in corners:
            obj.append(f"v {p[0]:.4f} {p[1]:.4f} {p[2]:.4f}")
        for t in ((0, 0), (u_len, 0), (u_len, v_len), (0, v_len)):
            vt.append(f"vt {t[0]:.4f} {t[1]:.4f}")
        groups[group].append(count)
        count += 4

    for (cx, cy, w, dpt, h) in [(-20, 12, 14, 10, 9), (8, 18, 18, 12, 15), (22, -14, 12, 16, 6), (-14, -20, 10, 10, 12)]:
        ground = float(terrain_height(cx, cy)) - 0.5
        x0, x1, y0, y1 = cx - w / 2, cx + w / 2, cy - dpt / 2, cy + dpt / 2
        top = ground + h
        walls = [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]
        for (ax, ay), (bx, by) in walls:
            length = float(np.hypot(bx - ax, by - ay))
            glass_lo, glass_hi = ground + 0.5 + 0.45 * h, ground + 0.5 + 0.65 * h
            for z0, z1, group in ((ground, glass_lo, "Brick"), (glass_lo, glass_hi, "Glass"), (glass_hi, top, "Brick")):
                quad(group, [(ax, ay, z0), (bx, by, z0), (bx, by, z1), (ax, ay, z1)], length / 2.0, (z1 - z0) / 2.0)
        quad("Roof", [(x0, y0, top), (x1, y0, top), (x1, y1, top), (x0, y1, top)], w / 4.0, dpt / 4.0)
    obj += vt
    for group, starts in groups.items():
        obj.append(f"usemtl {group}")
        for s in starts:
            v = [s + 1, s + 2, s + 3, s + 4]
            obj.append(f"f {v[0]}/{v[0]} {v[1]}/{v[1]} {v[2]}/{v[2]}")
            obj.append(f"f {v[0]}/{v[0]} {v[2]}/{v[2]} {v[3]}/{v[3]}")
    (folder / "buildings.obj").write_text("\n".join(obj) + "\n")
    # trees: trunks and crowns with vertex colours (8-bit sRGB, as PLY files carry them)
    meshes = []
    rng = np.random.default_rng(7)
    for k in range(14):
        x, y = rng.uniform(-50, 50, 2)
        if any(abs(x - cx) < w / 2 + 3 and abs(y - cy) < dpt / 2 + 3 for cx, cy, w, dpt in
               [(-20, 12, 14, 10), (8, 18, 18, 12), (22, -14, 12, 16), (-14, -20, 10, 10)]):
            continue
        base = float(terrain_height(x, y)) - 0.3
        trunk = trimesh.creation.cylinder(radius=0.25, height=3.0, sections=8)
        trunk.apply_translation([x, y, base + 1.5])
        trunk.visual.vertex_colors = [95, 70, 45, 255]
        crown = trimesh.creation.icosphere(subdivisions=2, radius=2.2 + 0.3 * (k % 3))
        crown.apply_translation([x, y, base + 4.5])
        crown.visual.vertex_colors = [50, 105 + 5 * (k % 4), 40, 255]
        meshes += [trunk, crown]
    trimesh.util.concatenate(meshes).export(folder / "trees.ply")
    return folder

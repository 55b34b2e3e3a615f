"""Real models (issue: real models): materials per part, textures at the visible point, axes
by format, no silent fallbacks. Files come from the tests' own writer (tests/model_files.py),
through trimesh's exporters. Expected values come from the files' own numbers and from an
independent bilinear lookup of the texture, never from the pass under test."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from lumiscape.scene.camera import Camera
from lumiscape.scene.models import phong_from_metallic_roughness, srgb_to_linear
from lumiscape.scene.loader import build_scene, load_scene

import model_files as mf

ROOT = Path(__file__).resolve().parents[2]
SITE = {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00"}


def _scene(tmp_path, objects, materials=None):
    cfg = {"site": SITE, "object": objects}
    if materials:
        cfg["material"] = materials
    return build_scene(cfg, tmp_path / "s.toml")


def _top_camera(centre, height, width_px=96, fov=30.0, up=(0, 1, 0)):
    return Camera.from_config({"position": [centre[0], centre[1], height], "look_at": [centre[0], centre[1], 0.0],
                               "up": list(up), "fov_deg": fov, "width": width_px, "height": width_px})


def _bilinear(image_linear, u, v, wrap=("repeat", "repeat")):
    """Independent texture lookup: GL's bilinear filter at level 0 of a (h, w, 3) linear image
    whose row 0 is the top, at texture coordinates (u, v) with (0, 0) the bottom left."""
    h, w = image_linear.shape[:2]

    def wrapped(i, n, mode):
        if mode == "clamp":
            return np.clip(i, 0, n - 1)
        return i % n

    def coordinate(t, mode):
        if mode == "clamp":
            return np.clip(t, 0.0, 1.0)
        if mode == "mirror":
            m = np.mod(t, 2.0)
            return np.where(m > 1.0, 2.0 - m, m)
        return t

    x = coordinate(u, wrap[0]) * w - 0.5
    y = (1.0 - coordinate(v, wrap[1])) * h - 0.5  # rows from the top
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    mode_x = "repeat" if wrap[0] == "repeat" else "clamp"
    mode_y = "repeat" if wrap[1] == "repeat" else "clamp"
    X0, X1 = wrapped(x0, w, mode_x), wrapped(x0 + 1, w, mode_x)
    Y0, Y1 = wrapped(y0, h, mode_y), wrapped(y0 + 1, h, mode_y)
    return ((1 - fx) * (1 - fy) * image_linear[Y0, X0] + fx * (1 - fy) * image_linear[Y0, X1]
            + (1 - fx) * fy * image_linear[Y1, X0] + fx * fy * image_linear[Y1, X1])


# ------------------------------------------------------------------------------ loading

def test_metallic_roughness_mapping_is_the_documented_one():
    d, ks, m = phong_from_metallic_roughness([0.5, 0.4, 0.3], 0.0, 0.5)
    assert d == pytest.approx([0.5, 0.4, 0.3]) and ks == pytest.approx(0.04)
    assert m == pytest.approx((2 / 0.25 ** 2 - 2) / 4)  # alpha = roughness^2 = 0.25
    d, ks, m = phong_from_metallic_roughness([0.9, 0.6, 0.3], 1.0, 1.0)
    assert d == pytest.approx([0, 0, 0]) and ks == pytest.approx(0.6) and m == 1.0


def test_gltf_parts_keep_their_own_materials(tmp_path):
    parts = {"wall": mf.coloured_box([2, 2, 2], [0, 0, 1], mf.pbr("Brick", (0.55, 0.22, 0.15), 0.0, 0.8)),
             "window": mf.coloured_box([1, 1, 1], [4, 0, 0.5], mf.pbr("Glass", (0.05, 0.07, 0.09), 0.0, 0.1)),
             "roof": mf.coloured_box([2, 2, 0.2], [0, 4, 0.1], mf.pbr("Roof", (0.2, 0.2, 0.25), 0.3, 0.6))}
    mf.write_glb(tmp_path / "m.glb", parts)
    # trimesh keeps 8-bit factors; the file's JSON can say more, and is read at full precision
    mf.edit_glb_json(tmp_path / "m.glb", lambda doc: [m["pbrMetallicRoughness"].update(baseColorFactor=[*{
        "Brick": (0.55, 0.22, 0.15), "Glass": (0.05, 0.07, 0.09), "Roof": (0.2, 0.2, 0.25)}[m["name"]], 1.0])
        for m in doc["materials"]])
    scene = _scene(tmp_path, [{"mesh": "m.glb", "name": "house", "up_axis": "z"}])
    by_name = {o.name: scene.materials[o.material] for o in scene.objects}
    assert set(by_name) == {"house/wall", "house/window", "house/roof"}
    for part, (colour, metallic, rough) in {"wall": ((0.55, 0.22, 0.15), 0.0, 0.8),
                                            "window": ((0.05, 0.07, 0.09), 0.0, 0.1),
                                            "roof": ((0.2, 0.2, 0.25), 0.3, 0.6)}.items():
        d, ks, m = phong_from_metallic_roughness(colour, metallic, rough)
        mat = by_name[f"house/{part}"]
        # full precision from the file's JSON, not trimesh's 8-bit copy
        assert mat.diffuse == pytest.approx(d, abs=1e-12) and mat.specular == pytest.approx(ks, abs=1e-3)
        assert mat.shininess == pytest.approx(m, rel=1e-2)  # trimesh's metallic and roughness are 8-bit
    assert all(o.group == ("house",) for o in scene.objects)


def test_obj_mtl_groups_keep_their_kd(tmp_path):
    mf.write_obj_with_groups(tmp_path)
    scene = _scene(tmp_path, [{"mesh": "groups.obj", "name": "g"}])
    mats = {scene.materials[o.material].name.split(":")[-1]: scene.materials[o.material] for o in scene.objects}
    assert mats["Red"].diffuse == pytest.approx([0.8, 0.1, 0.1]) and mats["Red"].specular == pytest.approx(0.3)
    assert mats["Red"].shininess == 40.0
    assert mats["Green"].diffuse == pytest.approx([0.1, 0.6, 0.2]) and mats["Green"].specular == 0.0  # no Ks: none
    assert mats["Blue"].diffuse == pytest.approx([0.15, 0.2, 0.7])


def test_gltf_defaults_to_y_up_and_the_truck_stands_on_its_wheels(tmp_path):
    mf.write_glb(tmp_path / "truck.glb", mf.truck_parts())
    scene = _scene(tmp_path, [{"mesh": "truck.glb", "name": "truck"}])  # no up_axis
    lo = {}
    for o in scene.objects:
        tri = scene.triangles[o.first_triangle:o.first_triangle + o.n_triangles]
        v = scene.vertices[np.unique(tri)]
        lo[o.name.split("/")[1]] = (v[:, 2].min(), v[:, 2].max())
    assert min(z for z, _ in lo.values()) == pytest.approx(0.0, abs=1e-9)
    assert all(lo[f"wheel{k}"][0] == pytest.approx(0.0, abs=1e-9) for k in range(4))
    assert lo["body"][0] == pytest.approx(0.7) and lo["body"][1] == pytest.approx(2.3)
    # the same file as z-up lies on its side: its "up" (file y) runs along world -y
    side = _scene(tmp_path, [{"mesh": "truck.glb", "up_axis": "z"}])
    assert np.ptp(side.vertices[:, 2]) == pytest.approx(5.0)


def test_ply_vertex_colours_are_decoded_from_srgb(tmp_path):
    mf.vertex_coloured_triangle(((255, 128, 0), (255, 128, 0), (255, 128, 0))).export(tmp_path / "t.ply")
    scene = _scene(tmp_path, [{"mesh": "t.ply"}])
    assert scene.vertex_colour[:3] == pytest.approx(np.tile(srgb_to_linear([1.0, 128 / 255, 0.0]), (3, 1)), abs=1e-7)
    assert scene.materials[scene.objects[0].material].diffuse == pytest.approx([1, 1, 1])


def test_no_colour_anywhere_is_neutral_grey_with_one_notice(tmp_path, capsys):
    trimesh.creation.box(extents=[1, 1, 1]).export(tmp_path / "b.stl")
    scene = _scene(tmp_path, [{"mesh": "b.stl", "name": "shed"}, {"primitive": "box", "name": "kiosk"},
                              {"primitive": "box", "name": "lawn", "material": "grass"}],
                   materials=[{"name": "grass", "diffuse": [0.1, 0.5, 0.1]}])
    # no longer the scene's first material (a building came out lawn green)
    assert scene.materials[scene.objects[0].material].diffuse == pytest.approx([0.5, 0.5, 0.5])
    assert scene.materials[scene.objects[1].material].diffuse == pytest.approx([0.5, 0.5, 0.5])
    assert scene.materials[scene.objects[2].material].name == "grass"
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and "shed" in lines[0] and "kiosk" in lines[0] and "lawn" not in lines[0]
    assert "0.5" in lines[0]


def test_overrides_by_part_and_as_a_whole(tmp_path):
    mf.write_obj_with_groups(tmp_path)
    mats = [{"name": "glass", "diffuse": [0.05, 0.05, 0.05], "specular": 0.8, "shininess": 500},
            {"name": "stone", "diffuse": [0.4, 0.4, 0.4]}]
    scene = _scene(tmp_path, [{"mesh": "groups.obj", "name": "g", "materials": {"Green": "glass"}, "material": "stone"}], mats)
    names = {o.name: scene.materials[o.material].name for o in scene.objects}
    assert names == {"g/Red": "stone", "g/Green": "glass", "g/Blue": "stone"}
    scene = _scene(tmp_path, [{"mesh": "groups.obj", "name": "g", "materials": {"Blue": "glass"}}], mats)
    names = {o.name: scene.materials[o.material].name for o in scene.objects}
    assert names["g/Blue"] == "glass" and names["g/Red"] == "g:Red"
    from lumiscape.errors import InputError

    with pytest.raises(InputError, match=r"materials\.Purple: no such part.*Red"):
        _scene(tmp_path, [{"mesh": "groups.obj", "materials": {"Purple": "glass"}}], mats)
    with pytest.raises(InputError, match=r"materials\.Red = 'marble': no such material"):
        _scene(tmp_path, [{"mesh": "groups.obj", "materials": {"Red": "marble"}}], mats)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "lumiscape", *map(str, args)], capture_output=True, text=True)


HEAD = """[site]
latitude = 35.0
longitude = 135.0
time = "2026-06-21T12:00:00+09:00"
[camera]
position = [0.5, -3, 2]
look_at = [0.5, 0.5, 0]
width = 8
height = 6
"""


@pytest.mark.parametrize("case", ["missing_mtl", "missing_texture", "broken_texture", "bad_kd", "nan_kd", "kd_above_1"])
def test_unreadable_material_or_texture_is_an_error_naming_the_file(tmp_path, case):
    mtl = "newmtl M\nKd 0.5 0.5 0.5\n"
    if case == "missing_texture":
        mtl += "map_Kd nothere.png\n"
    if case == "broken_texture":
        (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
        mtl += "map_Kd broken.png\n"
    if case in ("bad_kd", "nan_kd", "kd_above_1"):
        mtl = "newmtl M\nKd 0.5 " + {"bad_kd": "zero", "nan_kd": "nan", "kd_above_1": "2"}[case] + " 0.5\n"
    if case != "missing_mtl":
        (tmp_path / "a.mtl").write_text(mtl)
    (tmp_path / "a.obj").write_text("mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
                                    "usemtl M\nf 1/1 2/2 3/3\n")
    (tmp_path / "s.toml").write_text(HEAD + "[[object]]\nmesh = 'a.obj'\n")
    r = _cli("render", tmp_path / "s.toml", "-o", tmp_path / "o.png", "--quiet")
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    needle = {"missing_mtl": "a.mtl", "missing_texture": "nothere.png", "broken_texture": "broken.png"}.get(case, "Kd")
    assert needle in lines[0] and "object[0]" in lines[0]
    assert not (tmp_path / "o.png").exists()


# ------------------------------------------------------------------------- rendering

def _render(gl, scene, camera, **render):
    from lumiscape.render.options import options_from_config
    from lumiscape.render.pipeline import render as run

    box, options = options_from_config({"N1": 5, "Nc": 1, "N2": 3, "N3": 3, **render})
    return run(gl, scene, camera, box, options)


@pytest.mark.gl
@pytest.mark.parametrize("uv_max, wrap", [(1.0, None), (2.0, None), (2.0, (33071, 33071)), (2.0, (33648, 10497))])
def test_checker_texture_appears_where_its_uvs_say(tmp_path, gl, uv_max, wrap):
    """A quad seen face on: the base colour at each pixel is the texture's bilinear value at
    the texture coordinates of the pixel's point (computed here from the quad's own mapping),
    so position, scale, orientation (the red cell is the image's top left) and wrap modes
    all show."""
    pixels = mf.checker_pixels(cells=8, texels_per_cell=4)
    quad = mf.textured_quad(4.0, uv_max, mf.pbr("Checker", texture=pixels))
    mf.write_glb(tmp_path / "q.glb", {"quad": quad})
    modes = ("repeat", "repeat")
    if wrap:
        mf.set_gltf_wrap(tmp_path / "q.glb", *wrap)
        names = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
        modes = (names[wrap[0]], names[wrap[1]])
    scene = _scene(tmp_path, [{"mesh": "q.glb", "up_axis": "z"}])
    assert scene.textures[0].wrap == modes
    camera = _top_camera((2.0, 2.0), 10.0, 128)
    from lumiscape.render.visible import extract_visible_surfaces

    vis = extract_visible_surfaces(gl, scene, camera)
    u, v = vis.points[:, 0] / 4.0 * uv_max, vis.points[:, 1] / 4.0 * uv_max
    expected = _bilinear(srgb_to_linear(pixels / 255.0), u, v, modes)
    # half-float texels; away from the quad's border (a pixel there may sample across it)
    inner = (vis.points[:, 0] > 0.05) & (vis.points[:, 0] < 3.95) & (vis.points[:, 1] > 0.05) & (vis.points[:, 1] < 3.95)
    assert inner.sum() > 5000
    assert np.abs(vis.albedo[inner] - expected[inner]).max() < 4e-3
    if uv_max == 1.0 and not wrap:
        # orientation, told apart from the pass: the red cell (the image's top left) lies at
        # the quad's low x and high y (cells 0.5 m), not mirrored or turned
        red = (vis.albedo[:, 0] > 0.9) & (vis.albedo[:, 1] < 0.1)
        assert red.sum() > 20
        assert (vis.points[red, 0] < 0.55).all() and (vis.points[red, 1] > 3.45).all()


@pytest.mark.gl
def test_part_colours_match_their_reflectances_after_the_tone_map(tmp_path, gl):
    """Boxes of known linear base colours, a textured quad, under the scene's sun and sky:
    each pixel's display value is the tone map of rho (E_sky + E_sun) / pi, within 1 level,
    where rho is the file's number (the specular lobe is switched off for this check)."""
    from lumiscape.output import display_image

    colours = {"red": (0.7, 0.1, 0.1), "green": (0.1, 0.5, 0.15), "blue": (0.1, 0.15, 0.6), "white": (0.9, 0.9, 0.9)}
    parts = {n: mf.coloured_box([1.5, 1.5, 1.0], [2.0 * k, 0, 0.5], mf.pbr(n, c)) for k, (n, c) in enumerate(colours.items())}
    parts["ground"] = mf.textured_quad(8.0, 1.0)
    parts["ground"].apply_translation([-1, -3, 0])
    mf.write_glb(tmp_path / "m.glb", parts)
    scene = _scene(tmp_path, [{"mesh": "m.glb", "up_axis": "z", "name": "set"}])
    for m in scene.materials:
        m.specular = 0.0
    camera = Camera.from_config({"position": [3, -9, 6], "look_at": [3, 0, 0.5], "fov_deg": 45, "width": 96, "height": 72})
    res = _render(gl, scene, camera)
    shown = display_image(res.radiance, res.white_radiance, 1.0).astype(int)
    irr = res.irradiance_rgb  # (H, W, 3) E_sky + E_sun per channel, W/m^2
    ids = res.geometry["object_id"].astype(int) - 1
    index = {o.name: k for k, o in enumerate(scene.objects)}
    checked = 0
    for name, colour in colours.items():
        sel = ids == index[f"set/{name}"]
        assert sel.sum() > 20, name
        predicted = display_image((np.asarray(colour) * irr[sel] / np.pi)[None], res.white_radiance, 1.0).astype(int)[0]
        assert np.abs(predicted - shown[sel]).max() <= 1, name
        checked += sel.sum()
    assert checked > 500


@pytest.mark.gl
def test_textures_change_radiance_not_illuminance(tmp_path, gl):
    mf.write_glb(tmp_path / "q.glb", {"quad": mf.textured_quad(4.0, 2.0),
                                      "post": mf.coloured_box([0.3, 0.3, 2.0], [2, 2, 1.0], mf.pbr("Post", (0.4, 0.4, 0.4)))})
    scene = _scene(tmp_path, [{"mesh": "q.glb", "up_axis": "z"}])
    camera = Camera.from_config({"position": [2, -5, 5], "look_at": [2, 2, 0], "fov_deg": 50, "width": 48, "height": 36})
    textured = _render(gl, scene, camera)
    for m in scene.materials:
        m.texture = -1
    plain = _render(gl, scene, camera)
    assert np.array_equal(textured.E_sky, plain.E_sky) and np.array_equal(textured.E_sun, plain.E_sun)
    assert not np.array_equal(textured.radiance, plain.radiance)


@pytest.mark.gl
def test_site_scene_loads_without_notices_and_hides_its_ground_plane(gl, capfd):
    """The second real scene (scenes/site.toml): every file reads, every part has a colour
    from its file, and the site plane 5 cm under the terrain shows only where an independent
    float64 ray cast sees it too (through the gap under the terrain's edge), off triangle
    edges."""
    scene = load_scene(ROOT / "scenes" / "site.toml")
    assert not capfd.readouterr().err.strip()
    kinds = {o.name.split("/")[0] for o in scene.objects}
    assert {"terrain", "buildings", "trees", "ground"} <= kinds
    assert len(scene.textures) >= 3
    from lumiscape.render.visible import extract_visible_surfaces

    cam = Camera.from_config(scene.section("camera"), 160, 120)
    vis = extract_visible_surfaces(gl, scene, cam)
    from lumiscape.reference import edge_distance_px, first_hits

    c = scene.section("camera")
    _, tri, rays = first_hits(c["position"], c["look_at"], c["up"], c["fov_deg"], 160, 120, scene.vertices, scene.triangles)
    ground = [k for k, o in enumerate(scene.objects) if o.name == "ground"][0]
    shown = vis.object_index == ground
    cast = scene.triangle_object[tri.ravel()[vis.pixels]] == ground
    differ = shown != cast
    near_edge = edge_distance_px(rays.reshape(-1, 3)[vis.pixels], vis.primitive.ravel()[vis.pixels], scene.vertices,
                                 scene.triangles, c["position"], c["fov_deg"], 120) < 2 ** -gl.subpixel_bits()
    assert not (differ & ~near_edge).any()
    inner = (np.abs(vis.points[:, 0]) < 40) & (np.abs(vis.points[:, 1]) < 40)
    assert inner.sum() > 1000 and not shown[inner].any()


def test_site_files_are_what_the_writer_writes(tmp_path):
    """scenes/site/ holds the writer's output: the same geometry, colours and textures."""
    mf.write_site(tmp_path)
    for name in ("terrain.glb", "buildings.obj", "trees.ply"):
        a, b = (build_scene({"site": SITE, "object": [{"mesh": name}]}, d / "s.toml")
                for d in (tmp_path, ROOT / "scenes" / "site"))
        assert np.allclose(a.vertices, b.vertices) and np.array_equal(a.triangles, b.triangles)
        assert all(np.array_equal(x.pixels, y.pixels) for x, y in zip(a.textures, b.textures))


def site_render(backend):
    """Radiance and illuminance layers of the site scene (textures, vertex colours, several
    materials per file) at 40 x 30, draft elements: for the cross-backend test."""
    from lumiscape.gpu import create_context

    scene = load_scene(ROOT / "scenes" / "site.toml")
    cam = Camera.from_config(scene.section("camera"), 40, 30)
    res = _render(create_context(backend), scene, cam)
    return np.concatenate([res.radiance, res.E_sky[..., None], res.E_sun[..., None],
                           np.stack([res.geometry[f"albedo.{c}"] for c in "RGB"], -1)], axis=-1)


@pytest.mark.gl
def test_textured_scene_is_bit_identical_across_backends(gl_backend, on_other_backend):
    assert np.array_equal(site_render(gl_backend), on_other_backend(site_render))


@pytest.mark.gl
@pytest.mark.parametrize("wrap", [(33071, 33071), (33648, 33648)])
def test_clamp_and_mirror_hold_at_every_mipmap_level(tmp_path, gl, wrap):
    """A quadrant texture (red top left, green top right, blue bottom left, white bottom right)
    seen minified (about 4 texels a pixel, so coarse mipmap levels are sampled) over texture
    coordinates -0.5..1.5: clamped, the area beyond each corner is that quadrant's colour;
    mirrored, the quadrant nearest the corner again; no colour of the opposite edge bleeds in."""
    n = 256
    pixels = np.zeros((n, n, 3), np.uint8)
    h = n // 2
    pixels[:h, :h], pixels[:h, h:], pixels[h:, :h], pixels[h:, h:] = (255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 255)
    quad = mf.textured_quad(4.0, 1.0, mf.pbr("Quadrants", texture=pixels))
    quad.visual.uv = np.array([[-0.5, -0.5], [1.5, -0.5], [1.5, 1.5], [-0.5, 1.5]])
    mf.write_glb(tmp_path / "q.glb", {"quad": quad})
    mf.set_gltf_wrap(tmp_path / "q.glb", *wrap)
    scene = _scene(tmp_path, [{"mesh": "q.glb", "up_axis": "z"}])
    from lumiscape.render.visible import extract_visible_surfaces

    vis = extract_visible_surfaces(gl, scene, _top_camera((2.0, 2.0), 10.0, 128))  # 512 texels over ~96 px
    u = vis.points[:, 0] / 4.0 * 2.0 - 0.5
    v = vis.points[:, 1] / 4.0 * 2.0 - 0.5
    # windows 0.1 clear of the seams and of where mirroring brings back the quadrants' borders
    low, high = (u > -0.4) & (u < -0.1), (u > 1.1) & (u < 1.4)
    below, above = (v > -0.4) & (v < -0.1), (v > 1.1) & (v < 1.4)
    corners = {"top left": (low & above, (1, 0, 0)), "top right": (high & above, (0, 1, 0)),
               "bottom left": (low & below, (0, 0, 1)), "bottom right": (high & below, (1, 1, 1))}
    for name, (sel, colour) in corners.items():
        assert sel.sum() > 30, name
        assert np.abs(vis.albedo[sel] - colour).max() < 0.02, (wrap, name, vis.albedo[sel].mean(axis=0))


def test_gltf_with_a_missing_image_file_is_an_error(tmp_path):
    from lumiscape.errors import InputError

    mf.write_glb(tmp_path / "q.glb", {"quad": mf.textured_quad(1.0)})
    mf.edit_glb_json(tmp_path / "q.glb", lambda doc: doc["images"][0].update(uri="nothere.png") or
                     doc["images"][0].pop("bufferView") and doc["images"][0].pop("mimeType", None))
    with pytest.raises(InputError, match="nothere.png"):
        _scene(tmp_path, [{"mesh": "q.glb"}])


def test_obj_libraries_paths_and_part_order(tmp_path):
    """Two MTL files on one mtllib line (the OBJ specification's list), a Windows-style texture
    path, a 16-bit grey texture scaled (not clipped) to 8 bits, and parts in the file's order."""
    from PIL import Image

    (tmp_path / "tex").mkdir()
    grey = np.repeat(np.array([[65535], [16384]], np.uint16), 4, axis=0).repeat(8, axis=1)
    Image.fromarray(grey).save(tmp_path / "tex" / "grey16.png")
    (tmp_path / "a.mtl").write_text("newmtl Second\nKd 0.2 0.2 0.2\n")
    (tmp_path / "b.mtl").write_text("newmtl First\nKd 1 1 1\nmap_Kd tex\\grey16.png\n")
    (tmp_path / "m.obj").write_text("mtllib a.mtl b.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
                                    "usemtl First\nf 1/1 2/2 3/3\nusemtl Second\nf 2/2 4/1 3/3\n")
    scene = _scene(tmp_path, [{"mesh": "m.obj", "name": "m"}])
    assert [o.name for o in scene.objects] == ["m/First", "m/Second"]
    texture = scene.textures[scene.materials[scene.objects[0].material].texture].pixels
    assert texture.shape == (8, 8, 4) and texture[0, 0, 0] == 255 and texture[-1, 0, 0] == round(16384 / 65535 * 255)

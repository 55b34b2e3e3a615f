"""Camera paths: one frame per pose; the culling index is built once, moving objects re-indexed."""
import json

import numpy as np
import pytest

from lumiscape.cli import main

pytestmark = pytest.mark.gl

SCENE = """
[site]
latitude = 35.0
longitude = 135.0
time = "2026-06-21T10:00:00+09:00"
[atmosphere]
P = 0.75
[camera]
position = [-30.0, -40.0, 20.0]
look_at = [0.0, 0.0, 2.0]
width = 24
height = 18
path = [{position = [-30.0, -40.0, 20.0]}, {position = [30.0, -40.0, 20.0]}, {position = [0.0, -50.0, 10.0], look_at = [0.0, 0.0, 4.0]}]
[[object]]
primitive = "plane"
size = [80, 80]
[[object]]
primitive = "box"
size = [6, 6, 8]
translate = [0, 0, 4]
[[object]]
name = "bus"
primitive = "box"
size = [10, 2.5, 3]
translate = [-15, 8, 1.5]
moving = true
path_translate = [[0, 0, 0], [10, 0, 0], [20, 0, 0]]
"""


def test_frames_and_index_once(tmp_path, gl_backend, monkeypatch):
    from lumiscape.culling import candidates as culling

    built, refreshed = [], []
    real_init, real_refresh = culling.CullingIndex.__init__, culling.CullingIndex.refresh
    monkeypatch.setattr(culling.CullingIndex, "__init__", lambda self, *a: (built.append(1), real_init(self, *a))[1])
    monkeypatch.setattr(culling.CullingIndex, "refresh",
                        lambda self, scene, objs: (refreshed.append([scene.objects[i].name for i in objs]),
                                                   real_refresh(self, scene, objs))[1])
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    out, stats = tmp_path / "f.png", tmp_path / "s.json"
    assert main(["render", str(scene), "-o", str(out), "--stats", str(stats), "--gl", gl_backend, "--quiet"]) == 0
    files = sorted(p.name for p in tmp_path.glob("f_*.png"))
    assert files == ["f_0000.png", "f_0001.png", "f_0002.png"]
    frames = json.loads(stats.read_text())["frames"]
    assert len(frames) == 3 and all("index_seconds" in f for f in frames)
    assert built == [1] and refreshed == [["bus"], ["bus"]]  # indexed once; only the bus again


def test_moving_object_matches_a_static_scene_at_that_pose(tmp_path, gl_backend):
    """Frame 2 of the path equals a still render with the bus placed at its frame-2 position."""
    from lumiscape.gpu import create_context
    from lumiscape.render.options import options_from_config
    from lumiscape.render.pipeline import path_cameras, render, render_path
    from lumiscape.scene.loader import load_scene

    path = tmp_path / "s.toml"
    path.write_text(SCENE)
    scene = load_scene(path)
    box, options = options_from_config({})
    gl = create_context(gl_backend)
    frames = dict(render_path(gl, scene, path_cameras(scene), box, options))
    still_text = SCENE.replace("translate = [-15, 8, 1.5]", "translate = [5, 8, 1.5]").replace(
        "moving = true\npath_translate = [[0, 0, 0], [10, 0, 0], [20, 0, 0]]\n", "")
    still_path = tmp_path / "still.toml"
    still_path.write_text(still_text.split("path = [")[0] + "\n" + still_text.split("]}]\n", 1)[1])
    still = load_scene(still_path)
    cam = path_cameras(scene)[2]
    ref = render(gl, still, cam, box, options)
    assert np.allclose(frames[2].E_sky, ref.E_sky, rtol=1e-9, atol=1e-9)
    assert np.array_equal(frames[2].sun_fraction, ref.sun_fraction)


def test_path_length_must_match(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE.replace("[[0, 0, 0], [10, 0, 0], [20, 0, 0]]", "[[0, 0, 0]]"))
    assert main(["render", str(scene), "-o", str(tmp_path / "f.png")]) == 2
    assert "path_translate has 1 entries" in capsys.readouterr().err


def test_geometry_comes_back_when_a_frame_fails_or_the_frames_stop_early(tmp_path, gl, monkeypatch):
    """render_path moves the moving objects in place; an exception in a frame, or a caller that
    stops after the first frame, must leave the scene's geometry as it was."""
    import lumiscape.render.pipeline as pipeline
    from lumiscape.render.options import options_from_config
    from lumiscape.scene.loader import load_scene

    path = tmp_path / "s.toml"
    path.write_text(SCENE)
    scene = load_scene(path)
    before = scene.vertices.copy()
    box, options = options_from_config({"N1": 5, "Nc": 1, "N2": 3, "N3": 3})
    cameras = pipeline.path_cameras(scene)
    frames = pipeline.render_path(gl, scene, cameras, box, options)
    next(frames)
    frames.close()  # stopped early, with the bus moved for frame 0 ... then put back
    assert np.array_equal(scene.vertices, before)
    real, calls = pipeline.render, []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("a frame failed")
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "render", failing)
    with pytest.raises(RuntimeError, match="a frame failed"):
        for _ in pipeline.render_path(gl, scene, cameras, box, options):
            pass
    assert np.array_equal(scene.vertices, before)

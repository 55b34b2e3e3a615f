"""Independent references for tests: numpy ray casting and small scene builders.

Nothing here calls lumiscape's occlusion path.
"""
import textwrap

import numpy as np

from lumiscape.reference import edge_distance_px, first_hits, pinhole_rays  # noqa: F401  (the tests' independent ray cast)


def ray_hits(origins, directions, vertices, triangles):
    """(n,) bool: does the ray origin + t d, t > 0, hit any triangle? (numpy Moller-Trumbore of
    `lumiscape.reference`, which shares no code with the GL occlusion passes)."""
    from lumiscape.reference import RayCaster

    return RayCaster(np.asarray(vertices, float)[np.asarray(triangles)], prefer_embree=False).occluded(
        origins, directions, eps=1e-9)


def scene_toml(objects="", atmosphere='model = "uniform"\nzenith_radiance = 1.0', render="",
               time="2026-06-21T12:00:00+00:00", lat=0.0, lon=0.0, camera=""):
    return textwrap.dedent(f"""
    [site]
    latitude = {lat}
    longitude = {lon}
    time = "{time}"
    [atmosphere]
    {atmosphere}
    [render]
    {render}
    {camera}
    """) + objects


def write_scene(tmp_path, name="scene.toml", **kw):
    path = tmp_path / name
    path.write_text(scene_toml(**kw))
    return path


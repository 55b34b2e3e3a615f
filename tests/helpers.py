"""Independent references for tests: numpy ray casting and small scene builders.

Nothing here calls lumiscape's occlusion path.
"""
import textwrap

import numpy as np


def ray_hits(origins, directions, vertices, triangles, eps=1e-12):
    """(n,) bool: does the ray origin + t d, t > 0, hit any triangle? (Moller-Trumbore, float64)."""
    o = np.asarray(origins, float)
    d = np.asarray(directions, float)
    a = vertices[triangles[:, 0]]
    e1 = vertices[triangles[:, 1]] - a
    e2 = vertices[triangles[:, 2]] - a
    hit = np.zeros(len(d), bool)
    for s in range(0, len(d), 256):
        dd = d[s:s + 256, None, :]
        oo = o[s:s + 256, None, :] if o.ndim == 2 else o[None, None, :]
        p = np.cross(dd, e2[None])
        det = np.einsum("nti,ti->nt", p, e1)
        ok = np.abs(det) > eps
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = oo - a[None]
        u = np.einsum("nti,nti->nt", tv, p) * inv
        q = np.cross(tv, e1[None])
        v = np.einsum("nti,nti->nt", dd, q) * inv
        t = np.einsum("ti,nti->nt", e2, q) * inv
        inside = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
        hit[s:s + 256] = inside.any(axis=1)
    return hit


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

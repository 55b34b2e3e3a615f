"""Procedural landscapes of the paper's kind (§6, Fig. 6): terrain, buildings with pitched
roofs, trees, vehicles, a tower and a bridge whose shadows cross open ground.

Grouped district > block > object, so that the scene tree has three grouping levels (§4.1,
Fig. 2). Seeded and reproducible; the triangle count is exactly the one asked for (the
terrain grid takes what the objects leave, and a low fence strip takes the last few).
Units: metres, world frame (x east, y north, z up).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lumiscape.scene.materials import Material

MATERIALS = [
    Material("grass", np.array([0.20, 0.32, 0.12]), 0.0, 10.0),
    Material("concrete", np.array([0.55, 0.53, 0.50]), 0.04, 30.0),
    Material("brick", np.array([0.55, 0.30, 0.22]), 0.02, 20.0),
    Material("roof", np.array([0.30, 0.18, 0.15]), 0.15, 80.0),
    Material("glass_roof", np.array([0.25, 0.30, 0.35]), 0.6, 400.0),
    Material("foliage", np.array([0.10, 0.25, 0.08]), 0.0, 10.0),
    Material("bark", np.array([0.25, 0.18, 0.12]), 0.0, 10.0),
    Material("car_paint", np.array([0.60, 0.08, 0.06]), 0.5, 300.0),
    Material("steel", np.array([0.60, 0.62, 0.65]), 0.35, 150.0),
]


@dataclass
class LandscapeObject:
    name: str
    group: tuple
    material: str
    vertices: np.ndarray
    faces: np.ndarray


@dataclass
class Landscape:
    objects: list
    materials: list
    extent: float

    @property
    def n_triangles(self):
        return sum(len(o.faces) for o in self.objects)


def _terrain_height(x, y, extent, seed):
    """Gentle hills around a flat town centre (m)."""
    rng = np.random.default_rng(seed + 7)
    k = rng.uniform(1.5, 4.0, size=(4, 2)) * 2 * np.pi / extent
    ph = rng.uniform(0, 2 * np.pi, size=4)
    amp = np.array([6.0, 4.0, 2.5, 1.5]) * extent / 400.0
    h = sum(a * np.sin(kk[0] * x + p) * np.cos(kk[1] * y + p) for a, kk, p in zip(amp, k, ph))
    r = np.hypot(x, y) / (0.5 * extent)
    ramp = np.clip((r - 0.55) / 0.35, 0.0, 1.0)
    return h * ramp * ramp * (3 - 2 * ramp)


def _box(cx, cy, z0, sx, sy, sz, angle, bottom=True):
    v = np.array([[x, y, z] for z in (0.0, 1.0) for y in (-0.5, 0.5) for x in (-0.5, 0.5)])
    faces = [[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
             [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]]
    if not bottom:
        faces = faces[2:]
    return _place(v * [sx, sy, sz], cx, cy, z0, angle), np.array(faces)


def _house(cx, cy, z0, sx, sy, sz, pitch, angle):
    """Walls (8 triangles) and a gable roof (6): 14 triangles, no floor."""
    v = np.array([[-.5, -.5, 0], [.5, -.5, 0], [.5, .5, 0], [-.5, .5, 0],
                  [-.5, -.5, 1], [.5, -.5, 1], [.5, .5, 1], [-.5, .5, 1],
                  [-.5, 0, 1], [.5, 0, 1]], float) * [sx, sy, sz]
    v[8:, 2] += pitch * sy * 0.5
    f = np.array([[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7],
                  [4, 5, 9], [4, 9, 8], [7, 8, 9], [7, 9, 6], [4, 8, 7], [5, 6, 9]])
    return _place(v, cx, cy, z0, angle), f


def _tree(cx, cy, z0, height, radius, segments=8):
    """Square trunk (8 triangles) and a cone crown (2 x segments): 24 triangles for 8 segments."""
    tv, tf = _box(cx, cy, z0, 0.3, 0.3, height * 0.35, 0.0, bottom=False)
    tf = tf[2:]  # no top either: the crown covers it
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a), np.full(segments, z0 + height * 0.3)], 1)
    apex = np.array([[cx, cy, z0 + height]])
    centre = np.array([[cx, cy, z0 + height * 0.3]])
    cv = np.concatenate([ring, apex, centre])
    i = np.arange(segments)
    side = np.stack([i, (i + 1) % segments, np.full(segments, segments)], 1)
    base = np.stack([(i + 1) % segments, i, np.full(segments, segments + 1)], 1)
    return np.concatenate([tv, cv]), np.concatenate([tf, np.concatenate([side, base]) + len(tv)])


def _place(v, cx, cy, z0, angle):
    c, s = np.cos(angle), np.sin(angle)
    out = v.copy()
    out[:, 0] = c * v[:, 0] - s * v[:, 1] + cx
    out[:, 1] = s * v[:, 0] + c * v[:, 1] + cy
    out[:, 2] = v[:, 2] + z0
    return out


def _grid(nx, ny, extent, seed, z_fn):
    xs = np.linspace(-extent / 2, extent / 2, nx + 1)
    ys = np.linspace(-extent / 2, extent / 2, ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    v = np.stack([X.ravel(), Y.ravel(), z_fn(X, Y).ravel()], 1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    a = (i * (ny + 1) + j).ravel()
    b, c, d = a + (ny + 1), a + (ny + 2), a + 1
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def generate_landscape(polygons=27403, seed=1998, extent=None) -> Landscape:
    """A town on gentle terrain with exactly `polygons` triangles (at least 200)."""
    rng = np.random.default_rng(seed)
    extent = float(extent or 400.0 * np.sqrt(polygons / 27403.0))
    z = lambda x, y: _terrain_height(x, y, extent, seed)  # noqa: E731
    objects = []
    budget = int(polygons * 0.58)
    n_house = max(1, budget * 45 // 100 // 14)
    n_tree = max(1, budget * 40 // 100 // 24)
    n_car = max(1, budget * 15 // 100 // 12)

    # Town: 2 x 2 districts, each a grid of blocks separated by roads.
    town = 0.55 * extent
    per_side = max(1, int(np.ceil(np.sqrt(max(n_house / 8.0, 1.0) / 4.0))))
    nb = 2 * per_side
    pitch = town / nb
    road = min(10.0, 0.18 * pitch)
    lots = rng.permutation(nb * nb)

    def block_of(ix, iy):
        return (f"district{(ix // per_side) + 2 * (iy // per_side)}", f"block{ix}_{iy}")

    for h in range(n_house):
        cell = lots[h % len(lots)]
        ix, iy = divmod(int(cell), nb)
        x0 = -town / 2 + ix * pitch + road / 2
        y0 = -town / 2 + iy * pitch + road / 2
        span = pitch - road
        size = rng.uniform(0.12, 0.3) * span
        cx = x0 + rng.uniform(size / 2, span - size / 2)
        cy = y0 + rng.uniform(size / 2, span - size / 2)
        tall = rng.random() < 0.15
        height = rng.uniform(18, 40) if tall else rng.uniform(5, 12)
        mat = "concrete" if tall else ("brick" if rng.random() < 0.5 else "concrete")
        v, f = _house(cx, cy, z(cx, cy) - 0.3, size * rng.uniform(0.8, 1.4), size, height,
                      rng.uniform(0.3, 0.9) if not tall else 0.05, rng.choice([0.0, np.pi / 2]))
        walls, roof = f[:8], f[8:]
        objects.append(LandscapeObject(f"house{h}_walls", block_of(ix, iy), mat, v, walls))
        objects.append(LandscapeObject(f"house{h}_roof", block_of(ix, iy),
                                       "glass_roof" if tall and rng.random() < 0.5 else "roof", v, roof))
    for t in range(n_tree):
        r = rng.random()
        if r < 0.6:  # along the roads
            ix, iy = rng.integers(0, nb, 2)
            cx = -town / 2 + ix * pitch + rng.uniform(0, pitch)
            cy = -town / 2 + iy * pitch + road * 0.15
            group = block_of(int(ix), int(iy))
        else:  # parkland around the town
            a, d = rng.uniform(0, 2 * np.pi), rng.uniform(0.32, 0.48) * extent
            cx, cy = d * np.cos(a), d * np.sin(a)
            group = (f"park{int((a % (2 * np.pi)) / (np.pi / 2))}", f"grove{int(d / extent * 20)}")
        height = rng.uniform(5, 14)
        v, f = _tree(cx, cy, z(cx, cy) - 0.2, height, height * rng.uniform(0.2, 0.35))
        objects.append(LandscapeObject(f"tree{t}_trunk", group, "bark", v, f[:6]))
        objects.append(LandscapeObject(f"tree{t}_crown", group, "foliage", v, f[6:]))
    for c in range(n_car):
        ix, iy = rng.integers(0, nb, 2)
        along = rng.random() < 0.5
        cx = -town / 2 + ix * pitch + (rng.uniform(0, pitch) if along else road * 0.3)
        cy = -town / 2 + iy * pitch + (road * 0.3 if along else rng.uniform(0, pitch))
        v, f = _box(cx, cy, z(cx, cy) + 0.2, 4.2, 1.8, 1.4, 0.0 if along else np.pi / 2)
        objects.append(LandscapeObject(f"car{c}", block_of(int(ix), int(iy)), "car_paint", v, f))
    # A tower and a bridge beside the town: long shadows across open ground.
    tx, ty = 0.36 * extent, -0.05 * extent
    v, f = _box(tx, ty, z(tx, ty) - 1.0, 6.0, 6.0, 0.15 * extent + 20.0, 0.0)
    objects.append(LandscapeObject("tower", ("landmarks", "tower"), "steel", v, f))
    bx, by, length = -0.05 * extent, -0.38 * extent, 0.3 * extent
    deck_z = max(z(bx - length / 2, by), z(bx + length / 2, by), z(bx, by)) + 8.0
    v, f = _box(bx, by, deck_z, length, 8.0, 1.2, 0.0)
    objects.append(LandscapeObject("bridge_deck", ("landmarks", "bridge"), "concrete", v, f))
    for k, px in enumerate((bx - length / 4, bx + length / 4)):
        v, f = _box(px, by, z(px, by) - 1.0, 2.0, 6.0, deck_z - z(px, by) + 1.0, 0.0)
        objects.append(LandscapeObject(f"bridge_pier{k}", ("landmarks", "bridge"), "concrete", v, f))

    used = sum(len(o.faces) for o in objects)
    remaining = polygons - used
    if remaining < 8:
        raise ValueError(f"polygons = {polygons}: too few for the landscape's objects ({used})")
    # Terrain grid: the largest 2 nx ny <= remaining with a near-square grid.
    cells = remaining // 2
    nx = max(1, int(np.sqrt(cells)))
    ny = max(1, cells // nx)
    v, f = _grid(nx, ny, extent, seed, z)
    objects.append(LandscapeObject("terrain", ("terrain",), "grass", v, f))
    left = remaining - len(f)
    if left:
        # A low fence strip along the southern edge of the town takes the last triangles.
        xs = np.linspace(-town / 2, town / 2, left // 2 + 2)
        y = -town / 2 - 2.0
        pts = np.array([[x, y, z(x, y) + dz] for x in xs for dz in (0.0, 1.1)])
        tri = [[i, i + 1, i + 2] if i % 2 == 0 else [i + 1, i, i + 2] for i in range(left)]
        objects.append(LandscapeObject("fence", ("landmarks", "fence"), "bark", pts, np.array(tri)))
    land = Landscape(objects, MATERIALS, extent)
    assert land.n_triangles == polygons, (land.n_triangles, polygons)
    return land

"""Annual studies from a weather file: a year of hourly all-weather skies and suns at
receivers, with the metrics planners report (issue: annual studies).

What it costs, and why a year costs little more than a day:

1. **Sky occlusion, once** (`compute_sky_visibility`): the skylight passes of a receiving box
   held at one orientation (`box.daylight_coefficients.FIXED_SUN`) give each receiver's H_i;
   with the exact cosine weights W_i(n) they are the daylight coefficients D = H W.
2. **The sun, on its path** (`compute_sun_path`): the sun's visible fraction is needed at every
   sun-up hour, but the hours of one clock time on successive days lie on one smooth curve
   of sun positions (the analemma). Along it, fractions are computed at key days
   (`KEY_DAYS` apart, and at both ends of each run of sun-up days). Between two key days a
   receiver whose two ends agree (wholly lit, or wholly hidden) copies them where one pass of
   a *swept disc*, a layer-3 window that covers the sun at every position between them with
   elements as fine as one position's, finds the same over all of it (or the culling proves
   it: nothing near the disc, or one polygon over all of it); every other receiver is
   refined by bisection. So an occluder whose shadow crosses a receiver and leaves it again
   between two key days is found, to the layer-3 sampling resolution.
3. **Per-hour products** (`AnnualStudy._combine`): each hour's Perez sky (`sky.perez`) as
   element radiances, scaled so that the open sky gives the file's DHI, times D; the sun's
   E = DNI max(0, n . s) f. Vectorised over hours in chunks of `HOURS_PER_CHUNK`.

Hours (`sky.weather`): each hour's sun at its middle; every hour weighs 1 h; hours with no
diffuse irradiance and no direct irradiance on any receiver cost no product.

Metrics per receiver (names as the guides name them; BRE 209 = Littlefair, "Site layout
planning for daylight and sunlight", 3rd ed. 2022):

- ``sun_hours``: hours of the year with the sun above the horizon, in front of the receiver's
  plane and visible (the visible share of its disc counted), whatever the weather ("direct
  sun hours"); ``sun_hours_DJF`` ... ``_SON``: the same per meteorological season.
- ``APSH_h``, ``APSH_pct``: annual probable sunlight hours (BRE 209): the same count over the
  hours whose DNI is at least `PROBABLE_SUNSHINE_WM2` (the WMO sunshine threshold), and as a
  percentage of that count for an unobstructed point (every such sun-up hour, less the
  share of the disc below the horizon at sunrise and sunset); the
  receiver's normal is the window's, so its 90 deg acceptance is the front half-space.
  ``WPSH_h``, ``WPSH_pct``: the same between 21 September and 21 March.
- ``VSC_pct``: vertical sky component (BRE 209): the sky illuminance on the receiver's plane
  under the CIE standard overcast sky as a percentage of the unobstructed horizontal one
  (39.6% for an open vertical window); daylight coefficients at sub-cell resolution.
- ``sky_factor``: the uniform sky's share, ``sum H W / pi`` (1 open horizontal, 0.5 facade).
- ``H_total_kWhm2``, ``H_direct_kWhm2``, ``H_sky_kWhm2``: annual irradiation, kWh/m^2;
  ``H_total_kWhm2_MM``: per month.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from lumiscape.box.lighting import sun_only_illumination
from lumiscape.culling.candidates import point_candidates
from lumiscape.errors import require_range
from lumiscape.studies.study import TaskRunner

#: Days between key days along each clock hour's sun path.
KEY_DAYS = 8
#: Receivers per task (bounds a task's H: 10,000 x ~800 elements x 4 B = 32 MB).
RECEIVER_CHUNK = 10_000
#: Hours per vectorised product (bounds the sub-cell radiances: 256 x ~13k x 8 B = 27 MB).
HOURS_PER_CHUNK = 256
#: The WMO sunshine threshold of direct normal irradiance, W/m^2 (BRE 209's probable sunshine).
PROBABLE_SUNSHINE_WM2 = 120.0
SEASONS = {"DJF": (12, 1, 2), "MAM": (3, 4, 5), "JJA": (6, 7, 8), "SON": (9, 10, 11)}
#: BRE 209's winter: 21 September to 21 March, inclusive (month, day).
WINTER_FROM, WINTER_TO = (9, 21), (3, 21)


#: The fixed box's grid and coverage samples for the daylight coefficients: finer than a
#: render's, since the sky occlusion is computed once a year. Measured on a town of 2,000
#: polygons at 200 receivers and 30 Perez hours (benchmarks/annual.py, docs/method.md):
#: RMS against per-hour passes at accurate quality 1.15% with the scene's default grid
#: (N1 11, 2 x 2 samples), 0.43% at N1 15 with 4 x 4, 0.36% at N1 21 with 4 x 4 (2 s).
SKY_GRID = {"N1": 21, "Nc": 3}
SKY_SUPERSAMPLE = 4


@dataclass
class AnnualSetup:
    """What a worker needs besides the scene: box settings and render options (the scene's,
    for the sun; `sky_box_settings` and `sky_options` for the fixed box), receivers (world
    metres, unit normals), the GL backend, and the sun path's key-day spacing."""

    box_settings: object
    options: object
    points: np.ndarray
    normals: np.ndarray
    gl_backend: str | None = None
    key_days: int = KEY_DAYS

    @property
    def sky_box_settings(self):
        return replace(self.box_settings, **SKY_GRID)

    @property
    def sky_options(self):
        return replace(self.options, supersample=max(self.options.supersample, SKY_SUPERSAMPLE))


# ------------------------------------------------------------------ tasks (on the workers)

def _sky_illumination(box_settings):
    """The fixed box's elements and an Illumination that carries only its geometry."""
    from lumiscape.box.daylight_coefficients import FIXED_SUN, fixed_box
    from lumiscape.box.lighting import Illumination

    elements = fixed_box(box_settings)
    zero = np.zeros(3)
    return elements, Illumination(FIXED_SUN, None, None, elements.box, zero, 1.0, 0.0, None, zero, zero)


def compute_sky_visibility(scene, setup: AnnualSetup, start: int, stop: int) -> dict:
    """H (n, e) float32 of the receivers start:stop for the fixed box's elements."""
    import time

    from lumiscape.render.points import sky_element_visibility
    from lumiscape.render.timings import Timings
    from lumiscape.studies.study import _worker_context

    t0 = time.perf_counter()
    gl = _worker_context(setup.gl_backend)
    points, normals = setup.points[start:stop], setup.normals[start:stop]
    _, illum = _sky_illumination(setup.sky_box_settings)
    cand = point_candidates(scene, illum.box, setup.sky_options, points, normals)
    H = sky_element_visibility(gl, scene, illum, points, normals, setup.sky_options, Timings(), candidates=cand)
    return {"H": H, "seconds": np.array(time.perf_counter() - t0)}


def refine_along_days(days, evaluate, n, key_days, sweep=None):
    """(k, n) float32 visible fractions at k positions ordered by day (`days` (k,) int,
    increasing) for n receivers, from ``evaluate(j, rows) -> (len(rows),)`` (the passes at
    position j for receiver indices rows): at key positions for all receivers, then, between
    neighbouring keys a < b, the receivers whose two ends agree (both wholly lit or both
    wholly hidden) copy them where ``sweep(a, b, rows)`` (per receiver, the visible share of
    the sun over all positions a..b where one pass can tell, NaN where it cannot) proves the
    same; the others are bisected. Without `sweep`, agreeing ends are
    copied unproven. Returns (fractions, positions evaluated, receiver-positions evaluated)."""
    days = np.asarray(days)
    k = len(days)
    F = np.zeros((k, n), np.float32)
    if k == 0 or n == 0:
        return F, 0, 0
    keys = set(range(0, k, max(1, int(key_days)))) | {k - 1}
    gaps = np.nonzero(np.diff(days) > 1)[0]  # runs of consecutive days: both ends are keys
    keys |= set(gaps.tolist()) | set((gaps + 1).tolist())
    keys = sorted(keys)
    everyone = np.arange(n)
    positions, work = 0, 0
    for j in keys:
        F[j] = evaluate(j, everyone)
        positions, work = positions + 1, work + n
    stack = [(a, b, everyone) for a, b in zip(keys[:-1], keys[1:]) if b - a > 1]
    while stack:
        a, b, rows = stack.pop()
        fa, fb = F[a, rows], F[b, rows]
        agree = (fa == fb) & ((fa == 0.0) | (fa == 1.0))
        if sweep is not None and agree.any():
            swept = sweep(a, b, rows[agree])  # NaN where nothing is proven
            positions, work = positions + 1, work + int(agree.sum())
            agree[agree] = swept == fa[agree]
        if agree.any():
            F[a + 1:b, rows[agree]] = fa[agree][None, :]
        todo = rows[~agree]
        if not len(todo):
            continue
        c = (a + b) // 2
        F[c, todo] = evaluate(c, todo)
        positions, work = positions + 1, work + len(todo)
        if c - a > 1:
            stack.append((a, c, todo))
        if b - c > 1:
            stack.append((c, b, todo))
    return F, positions, work


#: The widest disc a sweep draws, as a multiple of the sun's own radius (layer 3 of at most
#: 101 x 101 elements keeps the single pass's sample spacing up to 101 / N3 radii).
MAX_SWEEP_RADII = 11.0


def _swept_illumination(box_settings, altitude_deg, azimuth_deg, distance_au):
    """The geometry of one disc that covers the sun at each of the given positions (arrays),
    with layer-3 elements as fine as one position's (N3 scaled by the radius ratio), or None
    where that disc would be wider than `MAX_SWEEP_RADII` sun radii."""
    from lumiscape.sky.sun import SUN_ANGULAR_RADIUS_1AU_DEG, SunPosition, direction_from_angles

    dirs = direction_from_angles(altitude_deg, azimuth_deg)
    mid = dirs.mean(axis=0)
    mid /= np.linalg.norm(mid)
    radius = np.degrees(np.arccos(np.clip(dirs @ mid, -1.0, 1.0))).max() \
        + SUN_ANGULAR_RADIUS_1AU_DEG / np.asarray(distance_au, float).min()
    sun_radius = SUN_ANGULAR_RADIUS_1AU_DEG / np.asarray(distance_au, float).max()
    ratio = radius / sun_radius
    if ratio > MAX_SWEEP_RADII:
        return None
    n3 = int(np.ceil(box_settings.N3 * ratio)) | 1
    swept = SunPosition.from_direction(mid, SUN_ANGULAR_RADIUS_1AU_DEG / radius)
    return sun_only_illumination(replace(box_settings, N3=min(n3, 101)), swept.altitude_deg, swept.azimuth_deg,
                             swept.distance_au)


def compute_sun_path(scene, setup: AnnualSetup, start: int, stop: int, days, altitude_deg, azimuth_deg,
                     distance_au) -> dict:
    """(k, n) float32 visible fractions of the sun at the k sun-up hours of one clock time
    (ordered by day) for the receivers start:stop, by `refine_along_days` with swept discs."""
    import time

    from lumiscape.box.parallelepiped import SEEN_COSINE
    from lumiscape.culling.tree import SceneTree
    from lumiscape.render.points import sun_visible_fractions
    from lumiscape.render.timings import Timings
    from lumiscape.sky.sun import direction_from_angles
    from lumiscape.studies.study import _worker_context

    t0 = time.perf_counter()
    gl = _worker_context(setup.gl_backend)
    points, normals = setup.points[start:stop], setup.normals[start:stop]
    tree = SceneTree(scene, scene.origin) if scene.n_polygons else None  # shared by every sun position

    def fractions(illum, rows, options):
        cand = point_candidates(scene, illum.box, options, points[rows], normals[rows], tree)
        return sun_visible_fractions(gl, scene, illum, points[rows], normals[rows], options, Timings(), candidates=cand)

    def evaluate(j, rows):
        return fractions(sun_only_illumination(setup.box_settings, altitude_deg[j], azimuth_deg[j], distance_au[j]),
                         rows, setup.options)

    # the swept disc is wide: its culling proofs (no polygon near it, or one polygon over all
    # of it) save most of its passes
    sweep_options = replace(setup.options, forced_effects={**setup.options.forced_effects, "sun_classification": True})

    sun_dirs = direction_from_angles(altitude_deg, azimuth_deg)

    def sweep(a, b, rows):
        # the passes give no sun to a receiver facing away from its centre: a swept disc can
        # stand for positions a..b only where they all face the receiver, or none does
        facing = normals[rows] @ sun_dirs[a:b + 1].T > SEEN_COSINE
        out = np.full(len(rows), np.nan)
        out[~facing.any(axis=1)] = 0.0
        every = facing.all(axis=1)
        illum = _swept_illumination(setup.box_settings, altitude_deg[a:b + 1], azimuth_deg[a:b + 1],
                                    distance_au[a:b + 1]) if every.any() else None
        if illum is not None:
            out[every] = fractions(illum, rows[every], sweep_options)
        return out

    F, positions, work = refine_along_days(days, evaluate, len(points), setup.key_days, sweep)
    return {"fraction": F, "positions": np.array(positions), "receiver_positions": np.array(work),
            "seconds": np.array(time.perf_counter() - t0)}


def disc_share_above_horizon(altitude_deg, distance_au):
    """(h,) the share of the sun's (uniform) disc above the horizon: 1 - the circular segment
    below it, for a centre at `altitude_deg` and the disc's radius at `distance_au`."""
    from lumiscape.sky.sun import SUN_ANGULAR_RADIUS_1AU_DEG

    h = np.clip(np.asarray(altitude_deg, float) * np.asarray(distance_au, float) / SUN_ANGULAR_RADIUS_1AU_DEG, -1, 1)
    return 1.0 - (np.arccos(h) - h * np.sqrt(1.0 - h * h)) / np.pi


# ------------------------------------------------------------------------------ the study

@dataclass
class AnnualResult:
    """Per-receiver metrics (n,) (see the module docstring), hourly arrays when kept
    (hours, n) float32 W/m^2, and stats (timings split as the issue asks)."""

    points: np.ndarray
    normals: np.ndarray
    metrics: dict
    hourly: dict | None = None
    stats: dict = field(default_factory=dict)

    def columns(self):
        """(header, columns) for the CSV, one row per receiver."""
        header = ["x", "y", "z", "nx", "ny", "nz"] + list(self.metrics)
        return header, [self.points, self.normals] + list(self.metrics.values())


class AnnualStudy(TaskRunner):
    """An annual study of one scene at receivers under a weather file's hours.

    scene: a loaded `scene.Scene`; box_settings, options: from `render.options.options_from_config`;
    points, normals: (n, 3) world metres and unit vectors; weather: a `sky.weather.Weather`
    (already at the scene's site where the scene gives one); cache_dir: folder for finished
    tasks (None: no cache). Tasks: one sky task per chunk of receivers, one sun task per chunk
    and sun-up clock hour.
    """

    progress_label = "annual tasks"

    def __init__(self, scene, box_settings, options, points, normals, weather, gl_backend=None, cache_dir=None,
                 key_days=KEY_DAYS, receiver_chunk=RECEIVER_CHUNK, keep_hourly=False):
        from lumiscape.sky.weather import sun_positions

        require_range("--key-days", key_days, 1, 64, integer=True)
        self.scene = scene
        self.setup = AnnualSetup(box_settings, options, np.asarray(points, float), np.asarray(normals, float),
                                 gl_backend, int(key_days))
        self.weather = weather
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.keep_hourly = keep_hourly
        self.chunks = [(s, min(s + receiver_chunk, len(points))) for s in range(0, len(points), receiver_chunk)]
        self.altitude, self.azimuth, self.distance = sun_positions(weather)
        self.up = self.altitude > 0.0
        self.slots = {}
        for hour in np.unique(weather.hour_end[self.up]):
            idx = np.nonzero(self.up & (weather.hour_end == hour))[0]
            self.slots[int(hour)] = idx[np.argsort(weather.times[idx], kind="stable")]
        self.fingerprint = self._fingerprint()

    def _fingerprint(self) -> str:
        h = hashlib.sha256()
        s, w = self.scene, self.weather
        for arr in (s.vertices, s.triangles, self.setup.points, self.setup.normals, w.times.astype(np.int64),
                    self.altitude, self.azimuth):
            h.update(np.ascontiguousarray(arr).tobytes())
        config = {k: v for k, v in s.config.items() if k not in ("camera", "site")}
        h.update(json.dumps(config, sort_keys=True, default=str).encode())
        h.update(repr((self.setup.box_settings, self.setup.options, self.setup.key_days, self.chunks)).encode())
        return "a" + h.hexdigest()[:15]

    def tasks(self):
        out = []
        for c in range(len(self.chunks)):
            out.append(("sky", c))
            out += [("sun", c, hour) for hour in self.slots]
        return out

    def task_call(self, task):
        start, stop = self.chunks[task[1]]
        if task[0] == "sky":
            return compute_sky_visibility, (start, stop)
        idx = self.slots[task[2]]
        days = (self.weather.times[idx].astype("datetime64[D]") - self.weather.times[idx[0]].astype("datetime64[D]")).astype(int)
        return compute_sun_path, (start, stop, days, self.altitude[idx], self.azimuth[idx], self.distance[idx])

    def _step_key(self, task):
        return "_".join(str(t) for t in task)

    def _label(self, task):
        if task[0] == "sky":
            return f"sky occlusion of receivers {self.chunks[task[1]][0]}-{self.chunks[task[1]][1] - 1}"
        return f"sun at {task[2] - 1:02d}:30 for receivers {self.chunks[task[1]][0]}-{self.chunks[task[1]][1] - 1}"

    def _valid_cached(self, task, values) -> bool:
        start, stop = self.chunks[task[1]]
        if task[0] == "sky":
            return "H" in values and values["H"].ndim == 2 and len(values["H"]) == stop - start
        F = values.get("fraction")
        return F is not None and F.shape == (len(self.slots[task[2]]), stop - start)

    # ------------------------------------------------------------------ combine
    def _combine(self, results, stats) -> AnnualResult:
        import time

        from lumiscape.box.daylight_coefficients import cosine_weights, fixed_box
        from lumiscape.box.parallelepiped import UP
        from lumiscape.sky import perez
        from lumiscape.sky.sun import direction_from_angles

        t0 = time.perf_counter()
        w, n = self.weather, self.n_points
        normals = self.setup.normals
        elements = fixed_box(self.setup.sky_box_settings)
        H = np.concatenate([results[("sky", c)]["H"] for c in range(len(self.chunks))]) if n else \
            np.zeros((0, elements.n_elements), np.float32)
        fraction = np.zeros((len(w), n), np.float32)  # every hour; 0 with the sun down
        for c, (start, stop) in enumerate(self.chunks):
            for hour, idx in self.slots.items():
                fraction[idx, start:stop] = results[("sun", c, hour)]["fraction"]
        weights = cosine_weights(elements, normals)
        D = (H * weights).astype(np.float32)  # daylight coefficients, sr
        overcast = 1.0 + 2.0 * np.clip(elements.direction[..., 2], 0.0, 1.0)  # CIE overcast, relative
        vsc_weights = cosine_weights(elements, normals, overcast)
        vsc_open = cosine_weights(elements, UP[None], overcast)[0].sum()
        horizontal = cosine_weights(elements, UP[None])[0]

        sun_dir = direction_from_angles(self.altitude, self.azimuth)
        sky_hours = np.nonzero(w.dhi > 0.0)[0]
        E_sky = np.zeros((len(w), n), np.float32)
        model_sun = perez.model_sun_direction(self.altitude, self.azimuth)
        directions = elements.direction.reshape(-1, 3)[elements.open_subcells]  # (the rest weigh 0)
        for s in range(0, len(sky_hours), HOURS_PER_CHUNK):
            hours = sky_hours[s:s + HOURS_PER_CHUNK]
            params = perez.perez_parameters(w.dni[hours], w.dhi[hours], self.altitude[hours], self.distance[hours])
            lum = perez.relative_luminance(directions, model_sun[hours], params)
            L = elements.mean_radiance(lum)  # (h, e) relative
            open_sky = L @ horizontal
            scale = np.where(open_sky > 0, w.dhi[hours] / np.where(open_sky > 0, open_sky, 1.0), 0.0)
            E_sky[hours] = ((L * scale[:, None]).astype(np.float32) @ D.T)
        # E = DNI max(0, n . s) f, in float32 like the hourly arrays (f is 0 with the sun down)
        E_sun = np.clip(sun_dir @ normals.T, 0.0, None).astype(np.float32)
        E_sun *= w.dni.astype(np.float32)[:, None]
        E_sun *= fraction

        sunny = (self.up & (w.dni >= PROBABLE_SUNSHINE_WM2))
        md = w.month * 100 + w.day
        winter = (md >= WINTER_FROM[0] * 100 + WINTER_FROM[1]) | (md <= WINTER_TO[0] * 100 + WINTER_TO[1])
        seen = fraction
        metrics = {"sun_hours": seen.sum(0, dtype=np.float64)}
        for name, months in SEASONS.items():
            metrics[f"sun_hours_{name}"] = seen[np.isin(w.month, months)].sum(0, dtype=np.float64)
        apsh = seen[sunny].sum(0, dtype=np.float64)
        wpsh = seen[sunny & winter].sum(0, dtype=np.float64)
        open_share = disc_share_above_horizon(self.altitude, self.distance)  # an unobstructed point's
        open_apsh, open_wpsh = open_share[sunny].sum(), open_share[sunny & winter].sum()
        metrics["APSH_h"] = apsh
        metrics["APSH_pct"] = 100.0 * apsh / max(open_apsh, 1e-9)
        metrics["WPSH_h"] = wpsh
        metrics["WPSH_pct"] = 100.0 * wpsh / max(open_wpsh, 1e-9)
        metrics["VSC_pct"] = 100.0 * (H * vsc_weights).sum(1) / vsc_open
        metrics["sky_factor"] = D.sum(1, dtype=np.float64) / np.pi
        H_sky = E_sky.sum(0, dtype=np.float64) / 1000.0
        H_sun = E_sun.sum(0, dtype=np.float64) / 1000.0
        metrics["H_total_kWhm2"] = H_sky + H_sun
        metrics["H_direct_kWhm2"] = H_sun
        metrics["H_sky_kWhm2"] = H_sky
        for month in range(1, 13):
            sel = w.month == month
            metrics[f"H_total_kWhm2_{month:02d}"] = (E_sky[sel].sum(0, dtype=np.float64)
                                                     + E_sun[sel].sum(0, dtype=np.float64)) / 1000.0
        seconds = {"sky_occlusion_s": 0.0, "sun_path_s": 0.0}
        positions = work = 0
        for task, values in results.items():
            key = "sky_occlusion_s" if task[0] == "sky" else "sun_path_s"
            seconds[key] += float(values.get("seconds", 0.0))
            if task[0] == "sun":
                positions += int(values.get("positions", 0))
                work += int(values.get("receiver_positions", 0))
        stats.update(seconds)
        stats.update({"hourly_products_s": time.perf_counter() - t0, "hours": len(w), "sun_up_hours": int(self.up.sum()),
                      "sky_hours": int(len(sky_hours)), "sun_positions_evaluated": positions,
                      "receiver_positions_evaluated": work,
                      "receiver_positions_per_hour": work / max(int(self.up.sum()) * max(n, 1), 1),
                      "elements": int(elements.n_elements), "key_days": self.setup.key_days,
                      "probable_sunshine_hours_open": float(open_apsh),
                      "winter_probable_sunshine_hours_open": float(open_wpsh)})
        hourly = None
        if self.keep_hourly:
            hourly = {"time_utc": w.times.astype("datetime64[s]").astype(np.int64), "E_sky": E_sky, "E_sun": E_sun,
                      "sun_fraction": fraction, "ghi": w.ghi, "dni": w.dni, "dhi": w.dhi}
        return AnnualResult(self.setup.points, self.setup.normals, metrics, hourly, stats)

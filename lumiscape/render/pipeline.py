"""The render pipeline, one way through (SPEC §4-§7): scene -> sun and sky -> receiving
parallelepiped -> candidate culling -> GL occlusion passes -> illuminance -> shading ->
image and numbers. Times are kept in the rows of the paper's Table 1.
"""
from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from lumiscape.scene.camera import Camera
from lumiscape.render.effects import parse_forced, plan_effects
from lumiscape.errors import InputError, require_range
from lumiscape.render.interpolation import INTERPOLATION_RULES
from lumiscape.box.illuminance import SEEN_COSINE, illuminance_lux, sky_irradiance, sun_irradiance, sun_visible_fraction
from lumiscape.box.lighting import Illumination, build_illumination
from lumiscape.gpu.occlusion import OcclusionRenderer, lift_offset
from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.render.shading import background_radiance, reflect, sky_specular, surface_radiance
from lumiscape.sky.sun import solar_position
from lumiscape.render.visible import extract_visible_surfaces

TIMING_ROWS = ("sky_distribution", "visible_surfaces", "candidate_limitation", "occlusion_sky",
               "illuminance_sky", "occlusion_direct", "illuminance_direct", "other", "total")
METHODS = ("proposed", "conventional")
#: Points per batch with candidate lists: bounds the per-batch index buffer (a few 100 MB at most).
PROPOSED_BATCH_POINTS = 4096


@dataclass
class RenderOptions:
    """How to compute, beyond the box's element grid (scene ``[render]`` table).

    method: 'proposed' (§4 candidate culling) or 'conventional' (every polygon everywhere).
    supersample: coverage pixels per element side (1 = the paper's 0/1 H_i; the default 2
    measured 2.6x more accurate for 3-11% more time, benchmarks/accuracy.py).
    behind_surface, small_node, cplanes: the three reductions of §4, each switchable.
    small_node_factor: eq. 2 fires when ``l_R^2 / l_OR^2 < factor * dS`` (1 = the paper; the
    draft preset's 32 draws many more nodes as their boxes: faster, darker skylight).
    point_stride, interpolation: sparse calculation points and their rule (`interpolation`).
    cplane_spacing: metres between c-plane cutting planes (0 = scene-scale default).
    near_first: near-first coverage culling in the skylight passes (ours, not the paper's; exact:
    `occlusion.DrawRanges`); near_distance: metres from a point beyond which candidates wait for
    the second pass (0 = scene-scale default, `culling.default_near_distance`).
    triangle_cull: per-triangle culling on the GL device before each proposed-method draw (ours,
    not the paper's; exact: `occlusion.OcclusionRenderer`).
    overlap: keep the GL device busy while the CPU works: candidate lists, the CPU steps
    between passes and each batch's illuminance on worker threads, two batches in flight
    (`occlusion.OcclusionRenderer.render_batches`); changes no number.
    """

    method: str = "proposed"
    supersample: int = 2
    framebuffer_size: int | None = None
    exposure: float = 1.0
    ground_albedo: float = 0.2
    behind_surface: bool = True
    small_node: bool = True
    cplanes: bool = True
    cplane_spacing: float = 0.0
    forced_effects: dict = field(default_factory=dict)
    point_stride: int = 1
    interpolation: str = "strict"
    small_node_factor: float = 1.0
    near_first: bool = True
    near_distance: float = 0.0
    triangle_cull: bool = True
    overlap: bool = True


#: Named settings taken from the accuracy benchmark's Pareto front (benchmarks/accuracy.py);
#: `--quality NAME` applies one, and scene values and `--set` override it.
QUALITY_PRESETS = {
    "draft": {"N1": 5, "Nc": 1, "N2": 3, "N3": 5, "supersample": 1, "small_node_factor": 32.0},
    "default": {"N1": 11, "Nc": 3, "N2": 9, "N3": 9, "supersample": 2},
    "accurate": {"N1": 15, "Nc": 5, "N2": 11, "N3": 15, "supersample": 4},
}


def _choice(cfg, key, default, allowed):
    value = cfg.get(key, default)
    if value not in allowed:
        raise InputError(f"render.{key} = {value!r}: expected one of {', '.join(allowed)}")
    return value


def _flag(cfg, key, default):
    value = cfg.get(key, default)
    if not isinstance(value, bool):
        raise InputError(f"render.{key} = {value!r}: expected true or false")
    return value


def options_from_config(cfg: dict, method=None):
    """(BoxSettings, RenderOptions) from a scene's ``[render]`` table (validated)."""
    box = BoxSettings(
        N1=cfg.get("N1", 11), Nc=cfg.get("Nc", 3), N2=cfg.get("N2", 9), N3=cfg.get("N3", 9),
        half_width=cfg.get("box_half_width", 1.0), side_rule=cfg.get("side_rule", "energy"),
        subcells=cfg.get("subcells", 4), limb_darkening=_flag(cfg, "limb_darkening", False))
    m = method or cfg.get("method", "proposed")
    if m not in METHODS:
        raise InputError(f"method = {m!r}: expected one of {', '.join(METHODS)}")
    fb = cfg.get("framebuffer_size")
    opts = RenderOptions(
        method=m,
        supersample=require_range("render.supersample", cfg.get("supersample", 2), 1, 8, integer=True),
        framebuffer_size=None if fb is None else require_range("render.framebuffer_size", fb, 64, 16384, integer=True),
        exposure=require_range("render.exposure", cfg.get("exposure", 1.0), 1e-6, 1e6),
        ground_albedo=require_range("render.ground_albedo", cfg.get("ground_albedo", 0.2), 0.0, 1.0),
        behind_surface=_flag(cfg, "behind_surface", True), small_node=_flag(cfg, "small_node", True),
        cplanes=_flag(cfg, "cplanes", True),
        cplane_spacing=require_range("render.cplane_spacing", cfg.get("cplane_spacing", 0.0), 0.0, 1e6),
        forced_effects=parse_forced(cfg),
        point_stride=require_range("render.point_stride", cfg.get("point_stride", 1), 1, 16, integer=True),
        interpolation=_choice(cfg, "interpolation", "strict", INTERPOLATION_RULES),
        small_node_factor=require_range("render.small_node_factor", cfg.get("small_node_factor", 1.0), 1.0, 1e4),
        near_first=_flag(cfg, "near_first", True),
        near_distance=require_range("render.near_distance", cfg.get("near_distance", 0.0), 0.0, 1e7),
        triangle_cull=_flag(cfg, "triangle_cull", True), overlap=_flag(cfg, "overlap", True))
    return box, opts


class Timings(dict):
    """Seconds per Table 1 row; use ``with timings('row'):``."""

    def __init__(self):
        super().__init__({k: 0.0 for k in TIMING_ROWS})

    @contextmanager
    def __call__(self, row):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self[row] += time.perf_counter() - t0


class Progress:
    """A one-line progress bar on stderr, silent when stderr is not a terminal or when quiet."""

    def __init__(self, total, label, quiet=False):
        self.total, self.label, self.done = max(int(total), 1), label, 0
        self.enabled = not quiet and sys.stderr.isatty()
        self._last = 0.0

    def __call__(self, n):
        self.done += n
        now = time.monotonic()
        if self.enabled and (now - self._last > 0.2 or self.done >= self.total):
            frac = min(self.done / self.total, 1.0)
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\r{self.label:<18} [{bar:<30}] {100 * frac:5.1f}%")
            if self.done >= self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()
            self._last = now


@dataclass
class PointLighting:
    """Per-point results. E_sky, E_sun: (p, 3) W/m^2 per channel; sun_fraction (p,) visible
    share of the disc (0 where the surface faces away from the sun); sky_spec (p, 3) or None."""

    E_sky: np.ndarray
    E_sun: np.ndarray
    sun_fraction: np.ndarray
    sky_spec: np.ndarray | None = None
    counts: dict = field(default_factory=dict)

    @property
    def E_total(self):
        return self.E_sky + self.E_sun

    @property
    def lux(self):
        return illuminance_lux(self.E_sky.sum(1), self.E_sun.sum(1))


def moment_illumination(scene, box_settings, when=None) -> Illumination:
    """Sun, sky and box for the scene's site and time (or `when`)."""
    moment = when or scene.time
    sun = solar_position(scene.latitude, scene.longitude, moment, scene.elevation)
    return build_illumination(sun, scene.section("atmosphere"), box_settings, scene.latitude,
                              scene.longitude, moment.month, scene.elevation)


def light_points(gl, scene, illum: Illumination, points, normals, options: RenderOptions, timings: Timings,
                 mirror=None, shininess=None, quiet=True, candidates=None, plan=None, progress=None) -> PointLighting:
    """Sky and sun irradiance at world points with unit normals (eq. 1, §3 (1)).

    mirror, shininess: mirror directions and Phong exponents of the points that need sky
    specular light (None: no specular work). candidates: a `culling.CandidateSelector`
    (the proposed method) or None (every polygon is a candidate: the conventional method).
    plan: an `effects.EffectPlan` (default: decided here, without specular light).
    progress: a callable given the number of points each skylight batch finished (instead of
    the passes' own progress bars).
    """
    plan = plan or plan_effects(scene, illum, options.forced_effects, None)
    box = illum.box
    P = len(points)
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    E_sky = np.zeros((P, 3))
    E_sun = np.zeros((P, 3))
    fraction = np.zeros(P)
    spec = np.zeros((P, 3)) if mirror is not None else None
    counts = {"points": P, "polygons": scene.n_polygons, "sky_tiles": 0, "sun_tiles": 0,
              "sky_triangle_tiles": 0, "sun_triangle_tiles": 0}
    lift = lift_offset(scene.radius)
    eyes = points + lift * normals - scene.origin
    verts = scene.vertices - scene.origin
    sky_volumes = box.sky_volumes
    proxies = candidates.proxy_vertices if candidates is not None and options.small_node else None
    need_spec = None if mirror is None else (np.ones(P, bool) if shininess is None else np.isfinite(shininess))

    def eq1(part, H):
        E_sky[part] = sky_irradiance(box, H, normals[part])
        if spec is not None:
            sel = need_spec[part]
            if sel.any():
                idx = np.arange(part.start, part.stop)[sel]
                spec[idx] = sky_specular(box, H[sel], normals[idx], mirror[idx], shininess[idx])

    def run_pass(name, volumes, point_ids, mask, draw, consume, horizon):
        """One family of occlusion passes (skylight or direct light), batch by batch."""
        renderer = OcclusionRenderer(gl, box, verts, scene.triangles, volumes, options.supersample,
                                     options.framebuffer_size, near=lift / 4, proxy_vertices=proxies,
                                     horizon=horizon, index_pool=None if candidates is None else candidates.index_pool,
                                     max_points=PROPOSED_BATCH_POINTS if candidates is not None else None,
                                     triangle_cull=candidates is not None and options.triangle_cull)
        row = "sky" if name == "skylight" else "direct"
        bar = progress if progress is not None and row == "sky" else Progress(len(point_ids), name, quiet or progress is not None)
        batches = renderer.render_batches(eyes[point_ids], normals[point_ids], mask, draw, overlap=options.overlap)
        # with overlap, each batch's illuminance is computed on a worker thread while the next
        # batches are drawn (batches write disjoint rows); the row books only the final wait
        worker = ThreadPoolExecutor(1, thread_name_prefix="lumiscape-illuminance") if options.overlap else None
        pending, spent = [], [0.0]

        def timed_consume(part, H, S):
            t0 = time.perf_counter()
            consume(part, H, S)
            spent[0] += time.perf_counter() - t0

        try:
            while True:
                with timings(f"occlusion_{row}"):
                    item = next(batches, None)
                if item is None:
                    break
                part, H, S = item
                with timings(f"illuminance_{row}"):
                    if worker:
                        pending.append(worker.submit(timed_consume, part, H, S))
                    else:
                        timed_consume(part, H, S)
                bar(part.stop - part.start)
            t0 = time.perf_counter()
            with timings(f"illuminance_{row}"):
                for job in pending:
                    job.result()
            if worker:
                waited = time.perf_counter() - t0
                counts["illuminance_overlapped_s"] = counts.get("illuminance_overlapped_s", 0.0) + max(spent[0] - waited, 0.0)
        finally:
            if worker:
                worker.shutdown(wait=True, cancel_futures=True)
        prefix = "sky" if row == "sky" else "sun"
        for key in ("tiles", "triangle_tiles", "commands"):
            counts[f"{prefix}_{key}"] = renderer.stats[key]
        if row == "sky":
            counts["small_node_elements"] = renderer.stats["proxy_only_elements"]
            counts["sky_coverage_culled_triangle_tiles"] = renderer.stats["coverage_culled_triangle_tiles"]
        counts[f"{prefix}_triangle_culled_triangle_tiles"] = renderer.stats["triangle_culled_triangle_tiles"]
        counts[f"{prefix}_block_culled_triangle_tiles"] = renderer.stats["block_culled_triangle_tiles"]
        counts[f"{prefix}_written_triangle_tiles"] = renderer.stats["written_triangle_tiles"]
        renderer.release()
        # lists made on the worker thread while the device drew cost the pass only the time it
        # waited for them; the rest ran alongside the occlusion passes (reported, not booked)
        hidden = max(renderer.stats["lists_s"] - renderer.stats["lists_waited_s"], 0.0)
        counts["candidate_lists_overlapped_s"] = counts.get("candidate_lists_overlapped_s", 0.0) + hidden
        _move_candidate_time(timings, candidates, f"occlusion_{row}", hidden)

    if sky_volumes and plan.runs("skylight"):
        if scene.n_polygons == 0 or not plan.runs("sky_occlusion"):
            with timings("illuminance_sky"):
                eq1(slice(0, P), np.ones((P, len(box.C)), np.float32))
        else:
            run_pass("skylight", sky_volumes, np.arange(P), box.volumes_in_front(normals, sky_volumes),
                     candidates.sky_lists if candidates is not None else None,
                     lambda part, H, S: eq1(part, H), horizon=True)
    if plan.runs("direct_light"):
        s = illum.sun.direction
        facing = normals @ s > SEEN_COSINE  # as for sky samples: what the passes can see
        idx = np.nonzero(facing)[0]
        if candidates is not None and len(idx) and scene.n_polygons and plan.runs("sun_classification"):
            # the effect a scene does not call for: a layer-3 pass where nothing can touch the disc
            with timings("candidate_limitation"):
                clear, hidden = candidates.classify_sun(idx)
            candidates.booked = candidates.seconds
            fraction[idx[clear]] = 1.0
            fraction[idx[hidden & ~clear]] = 0.0
            counts["sun_passes_skipped"] = int(clear.sum())
            counts["sun_passes_skipped_hidden"] = int((hidden & ~clear).sum())
            idx = idx[~(clear | hidden)]
        if len(idx) and scene.n_polygons == 0:
            fraction[idx] = 1.0
        elif len(idx):
            def visible_share(part, H, S):
                fraction[idx[part]] = sun_visible_fraction(box, S).mean(axis=1)

            run_pass("direct light", [box.sun_volume], idx, np.ones((len(idx), 1), bool),
                     candidates.sun_lists(idx) if candidates is not None else None, visible_share, horizon=False)
        with timings("illuminance_direct"):
            E_sun = sun_irradiance(illum.direct_normal, s, normals, fraction[:, None]) * facing[:, None]
    counts["effects"] = plan.as_stats()
    return PointLighting(E_sky, E_sun, fraction, spec, counts)


def _move_candidate_time(timings, candidates, row, hidden=0.0):
    """List building runs inside the occlusion batches; book it as candidate limitation, less
    the `hidden` seconds of it that ran on a worker thread while the device drew."""
    if candidates is None:
        return
    spent = max(candidates.seconds - candidates.booked - hidden, 0.0)
    candidates.booked = candidates.seconds
    timings[row] -= spent
    timings["candidate_limitation"] += spent


@dataclass
class RenderResult:
    """Images (H, W, ...) rows top to bottom: radiance (3 channels, W m^-2 sr^-1), broadband
    E_sky, E_sun (W/m^2), sun_fraction, illuminance_lux; stats: Table 1 timings and counts;
    irradiance_rgb (H, W, 3): E_sky + E_sun per channel (the light's colour, W/m^2);
    geometry: the standard layers of what each pixel sees (`geometry_layers`); provenance:
    what the image shows (`provenance`), as strings."""

    radiance: np.ndarray
    E_sky: np.ndarray
    E_sun: np.ndarray
    sun_fraction: np.ndarray
    illuminance_lux: np.ndarray
    white_radiance: float
    stats: dict
    illumination: Illumination
    irradiance_rgb: np.ndarray | None = None
    geometry: dict | None = None
    provenance: dict | None = None
    camera: Camera | None = None

    def layers(self) -> dict:
        """Every float layer of an EXR beside R, G, B, by channel name: E_sky, E_sun (W/m^2),
        sun_fraction, illuminance_lux, then `geometry_layers`."""
        return {"E_sky": self.E_sky, "E_sun": self.E_sun, "sun_fraction": self.sun_fraction,
                "illuminance_lux": self.illuminance_lux, **(self.geometry or {})}


def geometry_layers(vis, camera: Camera) -> dict:
    """The standard layers of an EXR renderer, (H, W) float each, by channel name:
    ``Z`` distance along the camera's viewing axis (m; OpenEXR's convention: the camera-space z
    of `Camera.world_to_camera`), ``P.X P.Y P.Z`` world position (m), ``N.X N.Y N.Z`` world unit
    normal turned toward the camera, ``A`` 1 on scene pixels and 0 on sky and background,
    ``object_id`` the index of the scene's object (its order in the scene, from 0) plus 1, 0 on
    the background, ``albedo.R albedo.G albedo.B`` the linear diffuse reflectance (material x
    vertex colour x texture). Background pixels hold 0 in Z, P, N and albedo."""
    H, W = camera.height, camera.width
    out = {}

    def image(values):
        img = np.zeros(H * W)
        img[vis.pixels] = values
        return img.reshape(H, W)

    out["Z"] = image(vis.depth)
    for axis, name in enumerate("XYZ"):
        out[f"P.{name}"] = image(vis.points[:, axis])
    for axis, name in enumerate("XYZ"):
        out[f"N.{name}"] = image(vis.normals[:, axis])
    out["A"] = image(1.0)
    out["object_id"] = image(vis.object_index + 1.0)
    for axis, name in enumerate("RGB"):
        out[f"albedo.{name}"] = image(vis.albedo[:, axis])
    return out


def provenance(scene, illum: Illumination, camera: Camera, options) -> dict:
    """What an image shows, as string attributes: site, time, sun, transmittance, method and
    version (written into EXR headers and PNG text chunks)."""
    from lumiscape import __version__

    sun = illum.sun
    correction = illum.correction
    return {
        "lumiscape:version": __version__,
        "lumiscape:scene": str(scene.path.name),
        "lumiscape:site": f"latitude {scene.latitude:.6f} deg, longitude {scene.longitude:.6f} deg, "
                          f"elevation {scene.elevation:g} m",
        "lumiscape:time": scene.time.isoformat(),
        "lumiscape:sun_altitude_deg": f"{sun.altitude_deg:.4f}",
        "lumiscape:sun_azimuth_deg": f"{sun.azimuth_deg:.4f}",
        "lumiscape:P": "none" if correction is None else f"{correction.P:.4f} ({correction.P_source})",
        "lumiscape:method": options.method,
        "lumiscape:camera": (f"position {camera.position.tolist()}, look_at {camera.look_at.tolist()}, "
                             f"up {camera.up.tolist()}, fov_deg {camera.fov_deg:g}"),
    }


def render(gl, scene, camera: Camera, box_settings: BoxSettings, options: RenderOptions, quiet=True,
           illumination=None, timings=None, culling_index=None) -> RenderResult:
    """Render one image of `scene` from `camera` (SPEC §6). culling_index: a shared
    `culling.CullingIndex` (camera paths), else one is built for this image."""
    timings = timings or Timings()
    t_start = time.perf_counter()
    with timings("sky_distribution"):
        illum = illumination or moment_illumination(scene, box_settings)
    with timings("visible_surfaces"):
        vis = extract_visible_surfaces(gl, scene, camera)
    mats = scene.triangle_material[vis.primitive.ravel()[vis.pixels]] if len(vis.pixels) else np.zeros(0, int)
    diffuse = vis.albedo  # the material's reflectance x vertex colour x texture at each pixel (visible pass)
    ks = np.array([m.specular for m in scene.materials])[mats] if len(mats) else np.zeros(0)
    shin = np.array([m.shininess for m in scene.materials])[mats] if len(mats) else np.zeros(0)
    to_camera = -vis.rays
    mirror = reflect(to_camera, vis.normals)
    plan = plan_effects(scene, illum, options.forced_effects, bool((ks > 0).any()))
    specular = ks > 0 if not options.forced_effects.get("specular") else np.ones(len(ks), bool)
    shared = {"index": culling_index}

    def lighting(sel):
        """Light the visible points `sel` (indices into vis.points); sparse points call it twice,
        and both calls share one culling index (it depends on the sun, not on the points)."""
        candidates = None
        if options.method == "proposed" and scene.n_polygons:
            from lumiscape.culling.candidates import CandidateSelector, CullingIndex

            with timings("candidate_limitation"):
                if shared["index"] is None:
                    shared["index"] = CullingIndex(scene, illum.box, options)
                index = shared["index"]
                candidates = CandidateSelector(scene, illum.box, options, vis.points[sel], vis.normals[sel],
                                               vis.primitive.ravel()[vis.pixels][sel], index=index)
            candidates.booked = candidates.seconds
        return light_points(gl, scene, illum, vis.points[sel], vis.normals[sel], options, timings,
                            mirror=mirror[sel] if plan.runs("specular") else None,
                            shininess=np.where(specular, shin, np.nan)[sel], quiet=quiet,
                            candidates=candidates, plan=plan), candidates

    if options.point_stride > 1 and len(vis.pixels):
        from lumiscape.render.interpolation import sparse_lighting

        def sun_term(sel, fraction):
            """E_sun with each pixel's own normal; a face turned from the sun gets no sun (and
            its fraction becomes 0, as a computed point's would)."""
            n = vis.normals[sel]
            fraction = fraction * (n @ illum.sun.direction > SEEN_COSINE)
            if not plan.runs("direct_light"):
                return np.zeros((len(sel), 3)), fraction
            return sun_irradiance(illum.direct_normal, illum.sun.direction, n, fraction[:, None]), fraction

        lit, candidates = sparse_lighting(vis, camera, options.point_stride, lighting, scene, sun_term,
                                          options.interpolation)
    else:
        lit, candidates = lighting(np.arange(len(vis.points)))
    with timings("other"):
        H, W = camera.height, camera.width
        radiance = np.zeros((H * W, 3))
        background = np.ones(H * W, bool)
        background[vis.pixels] = False
        radiance[background] = background_radiance(illum, camera.pixel_rays().reshape(-1, 3)[background],
                                                   options.ground_albedo)
        radiance[vis.pixels] = surface_radiance(diffuse, ks, shin, vis.normals, mirror, lit.E_sky, lit.E_sun,
                                                illum.sun.direction, lit.sky_spec)
        layers = {}
        for name, values in (("E_sky", lit.E_sky.sum(1)), ("E_sun", lit.E_sun.sum(1)),
                             ("sun_fraction", lit.sun_fraction), ("illuminance_lux", lit.lux)):
            img = np.zeros(H * W)
            img[vis.pixels] = values
            layers[name] = img.reshape(H, W)
    timings["total"] = time.perf_counter() - t_start
    # "other" is everything not in another row (file output is added by the caller).
    timings["other"] = max(timings["total"] - sum(timings[k] for k in TIMING_ROWS if k not in ("total", "other")), 0.0)
    counts = dict(lit.counts)
    effects = counts.pop("effects")
    counts.update({"pixels": H * W, "background_pixels": int(background.sum()),
                   "box_elements": int(len(illum.box.C)), "sky_elements": int(illum.box.sky_mask.sum()),
                   "sun_elements": int(len(illum.box.sun_cell_i)), "removed_degenerate": scene.removed_degenerate})
    if candidates is not None:
        counts.update(candidates.counts)
    stats = {"timings": dict(timings), "counts": counts, "effects": effects, "method": options.method, "gl": gl.info()}
    irradiance_rgb = np.zeros((H * W, 3))
    irradiance_rgb[vis.pixels] = lit.E_sky + lit.E_sun
    return RenderResult(radiance.reshape(H, W, 3), layers["E_sky"], layers["E_sun"], layers["sun_fraction"],
                        layers["illuminance_lux"], illum.horizontal_global() / np.pi, stats, illum,
                        irradiance_rgb.reshape(H, W, 3), geometry_layers(vis, camera),
                        provenance(scene, illum, camera, options), camera)


def path_cameras(scene, width=None, height=None) -> list:
    """The cameras of ``camera.path`` (each entry overrides the base camera's keys), or []."""
    cfg = scene.section("camera")
    path = cfg.get("path")
    if path is None:
        return []
    if not isinstance(path, list) or not path or not all(isinstance(p, dict) for p in path):
        raise InputError("camera.path: expected a list of tables like {position = [...], look_at = [...]}")
    cams = []
    for k, entry in enumerate(path):
        unknown = set(entry) - {"position", "look_at", "up", "fov_deg"}
        if unknown:
            raise InputError(f"camera.path[{k}].{sorted(unknown)[0]}: unknown key (position, look_at, up, fov_deg)")
        base = {key: v for key, v in cfg.items() if key != "path"}
        cams.append(Camera.from_config({**base, **entry}, width, height))
    for obj in scene.objects:
        if obj.path_translate is not None and len(obj.path_translate) != len(cams):
            raise InputError(f"object {obj.name!r}: path_translate has {len(obj.path_translate)} entries, "
                             f"camera.path has {len(cams)} frames")
    return cams


def render_path(gl, scene, cameras, box_settings, options, quiet=True):
    """Render one frame per camera (issue: camera paths). Sun, sky and box are built once; the
    culling index (scene tree, c-plane indices, pool) is built once and only the objects
    marked as moving are re-indexed per frame, after moving by their ``path_translate``.
    Yields (frame number, RenderResult); each result's stats hold ``index_seconds``.
    """
    illum = moment_illumination(scene, box_settings)
    index = None
    base = scene.vertices.copy()
    movers = [i for i, o in enumerate(scene.objects) if o.moving and o.path_translate is not None]
    for k, camera in enumerate(cameras):
        timings = Timings()
        with timings("candidate_limitation"):
            for i in movers:
                o = scene.objects[i]
                sl = slice(o.first_vertex, o.first_vertex + o.n_vertices)
                scene.vertices[sl] = base[sl] + o.path_translate[k]
            index_seconds = 0.0
            if options.method == "proposed" and scene.n_polygons:
                from lumiscape.culling.candidates import CullingIndex

                if index is None:
                    index = CullingIndex(scene, illum.box, options)
                    index_seconds = index.seconds
                elif movers:
                    index_seconds = index.refresh(scene, movers)
        result = render(gl, scene, camera, box_settings, options, quiet, illumination=illum, timings=timings,
                        culling_index=index)
        result.stats["index_seconds"] = index_seconds
        yield k, result
    scene.vertices[:] = base

"""Lighting at calculation points (paper §3 (1), eq. 1 and the sun's visible fraction): the
skylight and direct-light occlusion passes over batches of points, and their illuminance."""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from lumiscape.box.illuminance import SEEN_COSINE, illuminance_lux, sky_irradiance, sun_irradiance, sun_visible_fraction
from lumiscape.box.lighting import Illumination
from lumiscape.box.parallelepiped import lift_offset
from lumiscape.gpu.occlusion import OcclusionRenderer
from lumiscape.gpu.occlusion.stats import PassStats
from lumiscape.render.effects import plan_effects
from lumiscape.render.shading import sky_specular
from lumiscape.render.timings import Progress, Timings

#: Points per batch with candidate lists: bounds the per-batch index buffer (a few 100 MB at most).
PROPOSED_BATCH_POINTS = 4096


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


def light_points(gl, scene, illum: Illumination, points, normals, options, timings: Timings,
                 mirror=None, shininess=None, quiet=True, candidates=None, plan=None, progress=None) -> PointLighting:
    """Sky and sun irradiance at world points with unit normals (eq. 1, §3 (1)); options: the
    `render.options.RenderOptions`.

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
        stats = PassStats()
        batches = renderer.render_batches(eyes[point_ids], normals[point_ids], mask, draw, overlap=options.overlap,
                                          stats=stats)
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
        # the --stats keys of this pass family (unchanged names)
        for key in ("tiles", "triangle_tiles", "commands", "triangle_culled_triangle_tiles",
                    "block_culled_triangle_tiles", "written_triangle_tiles"):
            counts[f"{prefix}_{key}"] = getattr(stats, key)
        if row == "sky":
            counts["small_node_elements"] = stats.proxy_only_elements
            counts["sky_coverage_culled_triangle_tiles"] = stats.coverage_culled_triangle_tiles
        renderer.release()
        # lists made on the worker thread while the device drew cost the pass only the time it
        # waited for them; the rest ran alongside the occlusion passes (reported, not booked)
        hidden = max(stats.lists_s - stats.lists_waited_s, 0.0)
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
            candidates.mark_booked()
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
    spent = max(candidates.unbooked_seconds() - hidden, 0.0)
    timings[row] -= spent
    timings["candidate_limitation"] += spent

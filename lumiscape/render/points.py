"""Lighting at calculation points (paper §3 (1), eq. 1 and the sun's visible fraction): the
skylight and direct-light occlusion passes over batches of points, and their illuminance."""
from __future__ import annotations

import os
import queue
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from lumiscape.box.illuminance import (disc_wholly_ahead, illuminance_lux, sky_irradiance, sun_irradiance,
                                      sun_visible_fraction)
from lumiscape.box.lighting import Illumination
from lumiscape.box.parallelepiped import SEEN_COSINE, lift_offset
from lumiscape.gpu.occlusion import OcclusionRenderer
from lumiscape.gpu.occlusion.stats import PassStats
from lumiscape.render.effects import plan_effects
from lumiscape.render.shading import sky_specular
from lumiscape.render.timings import Progress, Timings
from lumiscape.threads import single_blas_thread

#: Points per batch with candidate lists: bounds the per-batch index buffer (a few 100 MB at most).
PROPOSED_BATCH_POINTS = 4096
#: A call is cut into at least this many batches of at least SMALL_CALL_MIN_POINTS points, with
#: one GL context or two (measured, interleaved: the default preset at 96 x 72 from 3.6-4.3 s
#: to 2.7-3.2 s, at 320 x 240 from 16.5-18.5 s to 14.6-15.0 s; docs/method.md).
SMALL_CALL_BATCHES = 4
SMALL_CALL_MIN_POINTS = 64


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


@single_blas_thread
def light_points(gl, scene, illum: Illumination, points, normals, options, timings: Timings,
                 mirror=None, shininess=None, quiet=True, candidates=None, plan=None, progress=None,
                 passes=("skylight", "direct_light")) -> PointLighting:
    """Sky and sun irradiance at world points with unit normals (eq. 1, §3 (1)); options: the
    `render.options.RenderOptions`.

    mirror, shininess: mirror directions and Phong exponents of the points that need sky
    specular light (None: no specular work). candidates: a `culling.CandidateSelector`
    (the proposed method) or None (every polygon is a candidate: the conventional method).
    plan: an `effects.EffectPlan` (default: decided here, without specular light).
    progress: a callable given the number of points each skylight batch finished (instead of
    the passes' own progress bars). passes: which of the two families to run (adaptive points
    run the skylight at some points and the direct light at all; the other's results stay 0).
    """
    plan = plan or plan_effects(scene, illum, options.forced_effects, None)
    work = _PointPasses(gl, scene, illum, points, normals, options, timings, candidates, quiet, progress,
                        mirror, shininess)
    box, P = illum.box, work.n_points
    if box.sky_volumes and plan.runs("skylight") and "skylight" in passes:
        if scene.n_polygons == 0 or not plan.runs("sky_occlusion"):
            with timings("illuminance_sky"):
                work.sky_irradiance(slice(0, P), np.ones((P, len(box.C)), np.float32))
        else:
            work.run("skylight", box.sky_volumes, np.arange(P), box.volumes_in_front(work.normals, box.sky_volumes),
                     candidates.sky_lists if candidates is not None else None,
                     lambda rows, H, S: work.sky_irradiance(rows, H), horizon=True)
    if plan.runs("direct_light") and "direct_light" in passes:
        work.direct_light(plan)
    work.counts["effects"] = plan.as_stats()
    return PointLighting(work.E_sky, work.E_sun, work.fraction, work.spec, work.counts)


class _Seconds:
    """Seconds spent in the calls made through it (from any thread, one at a time)."""

    def __init__(self):
        self.total = 0.0

    def call(self, fn, *args):
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            self.total += time.perf_counter() - t0


class _PointPasses:
    """The occlusion passes of one `light_points` call and the arrays they fill: E_sky, E_sun
    (P, 3) W/m^2, fraction (P,), spec (P, 3) or None, and the --stats counts."""

    def __init__(self, gl, scene, illum, points, normals, options, timings, candidates, quiet, progress,
                 mirror, shininess):
        self.gl, self.scene, self.illum, self.box = gl, scene, illum, illum.box
        self.options, self.timings, self.candidates = options, timings, candidates
        self.quiet, self.progress = quiet, progress
        self.points = np.asarray(points, float)
        self.normals = np.asarray(normals, float)
        self.n_points = P = len(self.points)
        self.E_sky, self.E_sun, self.fraction = np.zeros((P, 3)), np.zeros((P, 3)), np.zeros(P)
        self.mirror, self.shininess = mirror, shininess
        self.spec = np.zeros((P, 3)) if mirror is not None else None
        self.need_spec = None if mirror is None else (np.ones(P, bool) if shininess is None else np.isfinite(shininess))
        self.counts = {"points": P, "polygons": scene.n_polygons, "sky_tiles": 0, "sun_tiles": 0,
                       "sky_triangle_tiles": 0, "sun_triangle_tiles": 0}
        self.lift = lift_offset(scene.radius)
        self.eyes = self.points + self.lift * self.normals - scene.origin
        self.vertices = scene.vertices - scene.origin
        self.proxies = candidates.proxy_vertices if candidates is not None and options.small_node else None

    def sky_irradiance(self, rows, H):
        """Eq. 1 (and the sky's specular term) for the points `rows` (a slice) from their H."""
        box, normals = self.box, self.normals
        self.E_sky[rows] = sky_irradiance(box, H, normals[rows])
        if self.spec is not None:
            sel = self.need_spec[rows]
            if sel.any():
                idx = np.arange(rows.start, rows.stop)[sel]
                self.spec[idx] = sky_specular(box, H[sel], normals[idx], self.mirror[idx], self.shininess[idx])

    def direct_light(self, plan):
        """The sun's visible fraction (layer-3 passes) and E_sun of the points facing the sun."""
        box, candidates, timings, scene = self.box, self.candidates, self.timings, self.scene
        s = self.illum.sun.direction
        facing = self.normals @ s > SEEN_COSINE  # as for sky samples: what the passes can see
        idx = np.nonzero(facing)[0]
        if candidates is not None and len(idx) and scene.n_polygons and plan.runs("sun_classification"):
            # the effect a scene does not call for: a layer-3 pass where nothing can touch the disc
            with timings("candidate_limitation"):
                clear, hidden = candidates.classify_sun(idx)
            candidates.mark_booked()
            self.fraction[idx[clear]] = self._unoccluded_share(idx[clear])
            self.fraction[idx[hidden & ~clear]] = 0.0
            self.counts["sun_passes_skipped"] = int(clear.sum())
            self.counts["sun_passes_skipped_hidden"] = int((hidden & ~clear).sum())
            idx = idx[~(clear | hidden)]
        if len(idx) and scene.n_polygons == 0:
            self.fraction[idx] = self._unoccluded_share(idx)
        elif len(idx):
            def visible_share(rows, H, S):  # rows index `idx`
                self.fraction[idx[rows]] = sun_visible_fraction(box, S, self.normals[idx[rows]]).mean(axis=1)

            self.run("direct light", [box.sun_volume], idx, np.ones((len(idx), 1), bool),
                     candidates.sun_lists(idx) if candidates is not None else None, visible_share, horizon=False)
        with timings("illuminance_direct"):
            self.E_sun = sun_irradiance(self.illum.direct_normal, s, self.normals, self.fraction[:, None]) * facing[:, None]

    def _unoccluded_share(self, ids):
        """The disc's share in front of the points' planes and above the horizon (1 unless the
        plane or the horizon cuts the disc): the fraction of a disc that nothing occludes."""
        box = self.box
        share = np.ones(len(ids))
        cut = ~disc_wholly_ahead(box, self.normals[ids])
        if cut.any():
            share[cut] = sun_visible_fraction(box, np.ones((int(cut.sum()), len(box.sun_weight))),
                                              self.normals[ids][cut]).mean(axis=1)
        return share

    def run(self, name, volumes, point_ids, mask, draw, consume, horizon):
        """One family of occlusion passes (skylight or direct light) over the points
        `point_ids`, batch by batch; consume(rows of point_ids, H, S) takes each batch."""
        options, candidates, timings, counts = self.options, self.candidates, self.timings, self.counts

        def make_renderer(gl, max_points):
            return OcclusionRenderer(gl, self.box, self.vertices, self.scene.triangles, volumes, options.supersample,
                                     options.framebuffer_size, near=self.lift / 4, proxy_vertices=self.proxies,
                                     horizon=horizon, index_pool=None if candidates is None else candidates.index_pool,
                                     max_points=max_points,
                                     triangle_cull=candidates is not None and options.triangle_cull,
                                     sample_weights=options.sample_weights)

        # a call of fewer points than SMALL_CALL_BATCHES batches (every call of a small image,
        # the refinement's later calls) is cut into that many, so that each batch's lists are
        # made while the one before draws, and on a software rasteriser two contexts draw
        # (`two_contexts`); cut alike with one context or two, so that neither changes a number
        # (and alike with or without candidate lists: a tile drawn at another place in the
        # framebuffer may see a vertex snapped to another sub-pixel, and a sample turn over)
        max_points = max(-(-len(point_ids) // SMALL_CALL_BATCHES), SMALL_CALL_MIN_POINTS)
        if candidates is not None:
            max_points = min(max_points, PROPOSED_BATCH_POINTS)
        renderer = make_renderer(self.gl, max_points)
        two = options.overlap and self.gl.draws_on_the_cpu() and (os.cpu_count() or 1) > 1
        row = "sky" if name == "skylight" else "direct"
        own_bar = self.progress is None or row != "sky"
        bar = Progress(len(point_ids), name, self.quiet or self.progress is not None) if own_bar else self.progress
        stats = PassStats()
        eyes, normals = self.eyes[point_ids], self.normals[point_ids]
        per_batch = renderer.points_per_batch
        if two and len(point_ids) > per_batch:
            batches = two_contexts(renderer, lambda gl: make_renderer(gl, max_points), self.gl.second(), eyes, normals,
                                   mask, draw, stats)
            counts["gl_contexts"] = 2
        else:
            batches = renderer.render_batches(eyes, normals, mask, draw, overlap=options.overlap, stats=stats)
        # with overlap, each batch's illuminance is computed on a worker thread while the next
        # batches are drawn (batches write disjoint rows); the row books only the final wait (a
        # call of one batch has nothing to overlap: in line)
        worker = (ThreadPoolExecutor(1, thread_name_prefix="lumiscape-illuminance")
                  if options.overlap and len(point_ids) > per_batch else None)
        pending, consuming = [], _Seconds()
        try:
            while True:
                with timings(f"occlusion_{row}"):
                    item = next(batches, None)
                if item is None:
                    break
                rows, H, S = item
                with timings(f"illuminance_{row}"):
                    if worker:
                        pending.append(worker.submit(consuming.call, consume, rows, H, S))
                    else:
                        consuming.call(consume, rows, H, S)
                bar(rows.stop - rows.start)
            t0 = time.perf_counter()
            with timings(f"illuminance_{row}"):
                for job in pending:
                    job.result()
            if options.overlap:  # (a call of one batch, drawn in line, overlaps nothing)
                overlapped = max(consuming.total - (time.perf_counter() - t0), 0.0) if worker else 0.0
                counts["illuminance_overlapped_s"] = counts.get("illuminance_overlapped_s", 0.0) + overlapped
        finally:
            if worker:
                worker.shutdown(wait=True, cancel_futures=True)
            renderer.release()  # its buffers, and its hold on the shared geometry, even on an error
        prefix = "sky" if row == "sky" else "sun"
        # the --stats keys of this pass family (unchanged names)
        for key in ("tiles", "triangle_tiles", "commands", "triangle_culled_triangle_tiles",
                    "block_culled_triangle_tiles", "written_triangle_tiles"):
            counts[f"{prefix}_{key}"] = getattr(stats, key)
        if row == "sky":
            counts["small_node_elements"] = stats.proxy_only_elements
            counts["sky_coverage_culled_triangle_tiles"] = stats.coverage_culled_triangle_tiles
        # lists made on the worker thread while the device drew cost the pass only the time it
        # waited for them; the rest ran alongside the occlusion passes (reported, not booked)
        hidden = max(stats.lists_s - stats.lists_waited_s, 0.0)
        counts["candidate_lists_overlapped_s"] = counts.get("candidate_lists_overlapped_s", 0.0) + hidden
        _move_candidate_time(timings, candidates, f"occlusion_{row}", hidden)


def _move_candidate_time(timings, candidates, row, hidden=0.0):
    """List building runs inside the occlusion batches; book it as candidate limitation, less
    the `hidden` seconds of it that ran on a worker thread while the device drew."""
    if candidates is None:
        return
    spent = max(candidates.unbooked_seconds() - hidden, 0.0)
    timings[row] -= spent
    timings["candidate_limitation"] += spent


def two_contexts(renderer, make_renderer, second, eyes, normals, mask, draw, stats):
    """`OcclusionRenderer.render_batches` over two GL contexts: `renderer` (of the calling
    thread's context) draws batches 0, 2, 4, ... and a renderer of `second` (a
    `gpu.context.SecondContext`, on its own thread) batches 1, 3, 5, ...; yields (rows, H, S) as
    render_batches does, in the order they finish. llvmpipe does a draw's vertex work and its
    binning on the thread that draws, on one core, while the other waits: the second context's
    culling and rasterising fill that time (measured: benchmarks/receivers.py and
    docs/tried.md). Each context's batches are whole batches of the one-context run, in the same
    order, so every tile lies where it would: the numbers are the same to the bit (a test).
    eyes, normals, mask: the pass's (P, ...) arrays; draw: its draw-list callable (point indices
    of the pass) or None; stats: the `PassStats` that both contexts' counts are added to."""
    per_batch, total = renderer.points_per_batch, len(eyes)
    n_batches = -(-total // per_batch)

    def points_of(parity):
        """(index of each of the context's points in the pass, first row of each of its batches)."""
        firsts = np.arange(parity, n_batches, 2) * per_batch
        index = np.concatenate([np.arange(f, min(f + per_batch, total)) for f in firsts])
        return index, firsts

    def batches(r, parity, own_stats):
        index, firsts = points_of(parity)
        lists = (lambda p, v: draw(index[np.asarray(p)], v)) if draw is not None else None
        for k, (rows, H, S) in enumerate(r.render_batches(eyes[index], normals[index], mask[index], lists, stats=own_stats)):
            yield slice(firsts[k], firsts[k] + rows.stop - rows.start), H, S

    handed, stop, second_stats = queue.Queue(maxsize=4), threading.Event(), PassStats()
    done = object()

    def run_second():
        r = make_renderer(second.gl)
        try:
            for item in batches(r, 1, second_stats):
                while not stop.is_set():
                    try:
                        handed.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            handed.put(done)
        except BaseException as exc:  # handed on to the calling thread, which raises it
            handed.put(exc)
        finally:
            r.release()

    job = second.submit(run_second)

    def take(block):
        item = handed.get(block=block)
        if isinstance(item, BaseException):
            raise item
        return item

    second_done = False

    def from_second(wait):
        """The second context's finished batches: those ready (or, with wait, all of them)."""
        nonlocal second_done
        while not second_done and (wait or not handed.empty()):
            item = take(wait)
            second_done = item is done
            if not second_done:
                yield item

    try:
        for item in batches(renderer, 0, stats):
            yield item
            yield from from_second(False)
        yield from from_second(True)
        job.result()
        # the second context's waits for its lists and steps keep its own thread waiting, not
        # this one: the Table 1 rows hold this thread's wall time, so its lists count as made
        # alongside (`candidate_lists_overlapped_s`), as lists made on a worker do
        second_stats.lists_waited_s = second_stats.steps_waited_s = 0.0
        stats.add(vars(second_stats))
    finally:  # (also when the caller stops early: the second context's thread stops too)
        stop.set()
        while not job.done():  # let it see the stop, and make room for a put in progress
            try:
                handed.get(timeout=0.05)
            except queue.Empty:
                pass


@single_blas_thread
def sky_element_visibility(gl, scene, illum: Illumination, points, normals, options, timings: Timings,
                           candidates=None, progress=None, quiet=True) -> np.ndarray:
    """(p, n) float32 H_i of eq. 1 (paper §2.1): the unoccluded share of each of the box's sky
    elements (1 - coverage; 1 for elements the passes do not draw: below the horizon or behind
    the receiver's plane) at world points with unit normals, from the skylight passes alone.
    The daylight coefficients (`box.daylight_coefficients`) weigh it by each hour's sky."""
    work = _PointPasses(gl, scene, illum, points, normals, options, timings, candidates, quiet, progress, None, None)
    box, P = illum.box, work.n_points
    H = np.ones((P, len(box.C)), np.float32)
    if scene.n_polygons and box.sky_volumes and P:
        def keep(rows, H_batch, S):
            H[rows] = H_batch

        work.run("skylight", box.sky_volumes, np.arange(P), box.volumes_in_front(work.normals, box.sky_volumes),
                 candidates.sky_lists if candidates is not None else None, keep, horizon=True)
    return H


@single_blas_thread
def sun_visible_fractions(gl, scene, illum: Illumination, points, normals, options, timings: Timings,
                          candidates=None) -> np.ndarray:
    """(p,) the sun disc's visible share at world points with unit normals (layer-3 passes of
    paper §3 (1) alone; 0 where the surface faces away from the sun or the sun is down)."""
    if not illum.sun.above_horizon or len(points) == 0:
        return np.zeros(len(points))
    work = _PointPasses(gl, scene, illum, points, normals, options, timings, candidates, True, None, None, None)
    plan = plan_effects(scene, illum, options.forced_effects, None)
    work.direct_light(plan)
    return work.fraction

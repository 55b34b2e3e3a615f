"""Studies over time: shadow-hours, daily irradiation and sky factor at receiver points, one
Dask task per time step (the occlusion machinery of paper §3-§4 over many suns).

What a study computes per point (receivers with unit normals, world metres):

- ``sun_hours``: the sun's visible fraction integrated over the window while the sun is above
  the horizon, hours; penumbra counts partly, and a surface facing away from the sun sees none.
- ``shade_hours``: the rest of the sun-up time, ``integral of (1 - fraction)``, hours.
- ``H_direct``, ``H_sky``, ``H_total``: the corrected direct, sky and total irradiance
  (``lumiscape irradiance``'s ``E_sun``, ``E_sky``; §5's seasonal correction) integrated over
  the window, Wh/m^2.
- ``sky_factor``: the uniform-sky ``E_sky / (pi L)``, the cosine-weighted share of the sky
  hemisphere the receiver sees (1 for an open horizontal point, 0.5 for an open facade),
  the quantity daylight regulations use; one extra task, independent of the time.

Time integration: samples at ``from, from + step, ..., to`` (the last step may be shorter),
each weighted by the trapezoid rule, so a step's sample stands for half of each neighbouring
interval. Times are local clock times in the scene's zone (its UTC offset, or ``site.timezone``),
or true solar times (hour angle 15 deg per hour from solar noon, the equation of time from
NREL SPA, Reda & Andreas 2004, through pvlib).

Execution: each time step is an independent task (the sun moves, so the culling indices are
built per step) run on Dask (``distributed``): a `LocalCluster` of worker processes, each with
its own GL context and one rasteriser thread per core it gets, or an existing cluster given by
its scheduler address. The scene is sent to the workers once (no shared file system needed).
A failed task is retried (``retries`` times) and reported; a step that still fails is named in
the error, never dropped. Each finished step is saved at once in the cache folder, keyed by a
fingerprint of everything that decides its numbers (geometry, settings, receivers, time), so
an interrupted study resumes from the steps already written.
"""
from __future__ import annotations

import datetime as _dt
import gc
import hashlib
import json
import os
import sys
import threading
import time as _time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lumiscape.errors import InputError, notice
from lumiscape.sky.sun import equation_of_time_minutes

#: The sky factor's task key in results and the cache (not a time).
SKY_FACTOR_STEP = "sky_factor"
STEP_UNITS = {"s": 1.0, "sec": 1.0, "min": 60.0, "m": 60.0, "h": 3600.0, "hour": 3600.0}


class StudyFailed(RuntimeError):
    """Some steps failed after their retries; the others are saved in the cache."""


# ---------------------------------------------------------------------------- time window

#: Most time steps a study runs without --max-steps (one a minute over a day is 1,441).
MAX_STEPS = 1441

def parse_step(text) -> float:
    """Seconds from ``10min``, ``600s``, ``0.5h`` or a bare number of minutes; 1 s to 24 h."""
    raw = str(text).strip().lower()
    number, unit = raw, "min"
    for u in sorted(STEP_UNITS, key=len, reverse=True):
        if raw.endswith(u):
            number, unit = raw[: -len(u)].strip(), u
            break
    try:
        seconds = float(number) * STEP_UNITS[unit]
    except ValueError:
        raise InputError(f"--step {text!r}: expected a duration like 10min, 600s or 0.5h") from None
    if not np.isfinite(seconds) or not 1.0 <= seconds <= 86400.0:
        raise InputError(f"--step {text!r}: must lie between 1 s and 24 h")
    return seconds


def parse_clock(text, name) -> float:
    """Hours after midnight from ``HH:MM`` or ``HH:MM:SS`` (``24:00`` allowed)."""
    parts = str(text).strip().split(":")
    try:
        if not 2 <= len(parts) <= 3:
            raise ValueError
        h, m = int(parts[0]), int(parts[1])
        s = float(parts[2]) if len(parts) == 3 else 0.0
    except ValueError:
        raise InputError(f"{name} {text!r}: expected a time of day HH:MM") from None
    hours = h + m / 60.0 + s / 3600.0
    if not (0 <= m < 60 and 0 <= s < 60 and 0.0 <= hours <= 24.0):
        raise InputError(f"{name} {text!r}: must lie between 00:00 and 24:00")
    return hours


def solar_to_clock(date, solar_hours, latitude, longitude, tz) -> _dt.datetime:
    """The aware local clock time in zone `tz` when the true solar time at `longitude` is
    `solar_hours` on `date` (two fixed-point passes on the equation of time, < 0.1 s)."""
    midnight = _dt.datetime(date.year, date.month, date.day, tzinfo=tz)
    moment = midnight + _dt.timedelta(hours=solar_hours)
    for _ in range(2):
        offset_h = moment.utcoffset().total_seconds() / 3600.0
        eot = equation_of_time_minutes(latitude, longitude, moment)
        clock_h = solar_hours - (longitude / 15.0 - offset_h) - eot / 60.0
        moment = midnight + _dt.timedelta(hours=clock_h)
    return moment


@dataclass(frozen=True)
class StudyWindow:
    """The sample times (aware local datetimes) and their trapezoid weights in hours."""

    times: tuple
    weights_h: np.ndarray
    solar_time: bool = False

    @classmethod
    def build(cls, date, start_h, end_h, step_s, tz, latitude=0.0, longitude=0.0, solar_time=False,
              max_steps=MAX_STEPS):
        """Samples from `start_h` to `end_h` (hours of the day, clock or true solar time); at
        most `max_steps` of them (each is a full set of occlusion passes)."""
        if end_h <= start_h:
            raise InputError(f"--to must be after --from (got {start_h:g} h to {end_h:g} h)")
        step_h = step_s / 3600.0
        n = int(np.floor((end_h - start_h) / step_h + 1e-9))
        hours = start_h + step_h * np.arange(n + 1)
        if end_h - hours[-1] > 1e-9:
            hours = np.append(hours, end_h)  # a shorter last interval ends the window exactly
        if len(hours) > max_steps:
            raise InputError(f"--step {step_s:g} s: {len(hours)} steps in the window (at most {max_steps}; "
                             f"give --max-steps {len(hours)} to run them all)")
        dt = np.diff(hours)
        weights = np.zeros(len(hours))
        weights[:-1] += dt / 2
        weights[1:] += dt / 2
        if solar_time:
            times = tuple(solar_to_clock(date, h, latitude, longitude, tz) for h in hours)
        else:
            midnight = _dt.datetime(date.year, date.month, date.day, tzinfo=tz)
            times = tuple(midnight + _dt.timedelta(hours=float(h)) for h in hours)
        return cls(times, weights, solar_time)


# ------------------------------------------------------------------------ one step (worker)

@dataclass
class StepSetup:
    """Everything a worker needs besides the scene: settings, receivers, GL backend."""

    box_settings: object
    options: object
    points: np.ndarray
    normals: np.ndarray
    gl_backend: str | None = None


_WORKER = threading.local()  # one GL context per worker thread (GL contexts are per thread)


def _worker_context(backend):
    from lumiscape.gpu import create_context

    contexts = getattr(_WORKER, "contexts", None)
    if contexts is None:
        contexts = _WORKER.contexts = {}
    key = backend or os.environ.get("LUMISCAPE_GL", "egl")
    if key not in contexts:
        contexts[key] = create_context(key)
    ctx = contexts[key]
    ctx.make_current()
    return ctx


def _lit(scene, setup: StepSetup, illum):
    from lumiscape.culling.candidates import CandidateSelector
    from lumiscape.render.points import light_points
    from lumiscape.render.timings import Timings

    timings = Timings()
    gl = _worker_context(setup.gl_backend)
    candidates = None
    if setup.options.method == "proposed" and scene.n_polygons:
        candidates = CandidateSelector(scene, illum.box, setup.options, setup.points, setup.normals, None)
    return light_points(gl, scene, illum, setup.points, setup.normals, setup.options, timings, candidates=candidates)


def compute_step(scene, setup: StepSetup, when: _dt.datetime) -> dict:
    """One time step: broadband E_sky, E_sun (W/m^2) and the sun's visible fraction per point."""
    from lumiscape.render.pipeline import moment_illumination

    t0 = _time.perf_counter()
    illum = moment_illumination(scene, setup.box_settings, when)
    lit = _lit(scene, setup, illum)
    up = bool(illum.sun.above_horizon and illum.sun_up)
    return {"E_sky": lit.E_sky.sum(1), "E_sun": lit.E_sun.sum(1),
            "fraction": lit.sun_fraction if up else np.zeros(len(setup.points)),
            "sun_up": np.array(up), "altitude_deg": np.array(illum.sun.altitude_deg),
            "seconds": np.array(_time.perf_counter() - t0)}


def compute_sky_factor(scene, setup: StepSetup) -> dict:
    """Uniform-sky ``E_sky / (pi L)`` per point: the box of a zenith sun, no direct light."""
    from lumiscape.box.lighting import build_illumination
    from lumiscape.sky.sun import SunPosition

    t0 = _time.perf_counter()
    illum = build_illumination(SunPosition(90.0, 180.0, 1.0), {"model": "uniform", "zenith_radiance": 1.0},
                               setup.box_settings, scene.latitude, scene.longitude, scene.time.month,
                               scene.elevation, correct=False)
    lit = _lit(scene, setup, illum)
    open_sky = float(illum.box.horizontal_sky_irradiance().sum())  # pi L, exactly (the box's moments)
    return {"sky_factor": lit.E_sky.sum(1) / open_sky, "seconds": np.array(_time.perf_counter() - t0)}


# ----------------------------------------------------------------------------- the study

@dataclass
class StudyResult:
    """Per-point results (n,) and per-step arrays (steps, n); see the module docstring."""

    points: np.ndarray
    normals: np.ndarray
    times: tuple
    weights_h: np.ndarray
    sun_hours: np.ndarray
    shade_hours: np.ndarray
    H_direct: np.ndarray
    H_sky: np.ndarray
    sky_factor: np.ndarray
    E_sky: np.ndarray
    E_sun: np.ndarray
    fraction: np.ndarray
    sun_up: np.ndarray
    stats: dict = field(default_factory=dict)

    @property
    def H_total(self):
        return self.H_direct + self.H_sky

    def columns(self):
        """(header, columns) for the CSV."""
        return (["x", "y", "z", "nx", "ny", "nz", "sun_hours", "shade_hours", "H_direct_Whm2", "H_sky_Whm2",
                 "H_total_Whm2", "sky_factor"],
                [self.points, self.normals, self.sun_hours, self.shade_hours, self.H_direct, self.H_sky,
                 self.H_total, self.sky_factor])


class TaskRunner:
    """Runs a study's independent tasks, each ``fn(scene, setup, *args) -> dict of arrays``,
    in this process or on Dask (the scene and setup sent to the workers once), with retries,
    and saves each finished task at once in the cache folder under the study's fingerprint,
    so that an interrupted study resumes. Subclasses give `tasks`, `task_call(task) ->
    (fn, args)`, `_step_key(task)` (a file-name part), `_label(task)`, `_fingerprint()` and
    `_combine(results, stats)`; they set `scene`, `setup`, `cache_dir` and `n_points`."""

    scene = setup = cache_dir = None
    fingerprint = ""

    @property
    def n_points(self) -> int:
        """The receivers' count (`setup.points`)."""
        return len(self.setup.points)

    # ------------------------------------------------------------------ cache
    def _cache_file(self, task):
        return self.cache_dir / f"{self.fingerprint}_{self._step_key(task)}.npz"

    def _load_cached(self, task):
        if self.cache_dir is None:
            return None
        path = self._cache_file(task)
        if not path.exists():
            return None
        try:
            with np.load(path) as data:
                out = {k: data[k] for k in data.files}
            damaged = not self._valid_cached(task, out)
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
            damaged = True  # truncated, garbage or not an archive of ours
        if damaged:
            notice(f"step cache {path} is damaged: computing that step again")
            return None
        return out

    def _valid_cached(self, task, values) -> bool:
        """A cached task's arrays have the shapes this study expects (per-point arrays (n,))."""
        return not any(v.ndim == 1 and len(v) != self.n_points for v in values.values())

    def _save(self, task, values):
        if self.cache_dir is None:
            return
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        path = self._cache_file(task)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, **values)
        os.replace(tmp, path)

    def clear_cache(self):
        """Remove this study's cached tasks (``--no-resume``)."""
        if self.cache_dir is not None and self.cache_dir.is_dir():
            for f in self.cache_dir.glob(f"{self.fingerprint}_*.npz"):
                f.unlink()

    # ------------------------------------------------------------------ run
    def run(self, client=None, workers=None, scheduler=None, retries=2, quiet=True):
        """Run the missing tasks and combine all of them.

        client: a `distributed.Client` to use; else `scheduler` (an address) to connect to;
        else a `LocalCluster` of `workers` processes (default: one per core); ``workers=0``
        runs every task in this process without Dask.
        """
        from lumiscape.render.timings import Progress

        t0 = _time.perf_counter()
        results, missing = {}, []
        for task in self.tasks():
            cached = self._load_cached(task)
            if cached is None:
                missing.append(task)
            else:
                results[task] = cached
        bar = Progress(len(missing), self.progress_label, quiet)
        stats = {"tasks": len(self.tasks()), "reused": len(results), "computed": 0, "retried": [],
                 "failed": [], "fingerprint": self.fingerprint}
        if missing:
            if workers == 0 and client is None and scheduler is None:
                stats["executor"] = "in-process"
                self._run_serial(missing, results, stats, bar, retries)
            else:
                self._run_dask(missing, results, stats, bar, retries, client, workers, scheduler)
        if stats["failed"]:
            first = stats["failed"][0]
            raise StudyFailed(f"{len(stats['failed'])} of {len(self.tasks())} study steps failed after {retries} "
                              f"retries (first: {first['step']}: {first['error']})"
                              + (f"; the finished steps are saved in {self.cache_dir}, run again to resume"
                                 if self.cache_dir else ""))
        stats["seconds"] = _time.perf_counter() - t0
        return self._combine(results, stats)

    progress_label = "study steps"

    def _finish(self, task, values, results, stats, bar):
        values = {k: np.asarray(v) for k, v in values.items()}
        self._save(task, values)
        results[task] = values
        stats["computed"] += 1
        bar(1)

    def _run_serial(self, missing, results, stats, bar, retries):
        for task in missing:
            fn, args = self.task_call(task)
            for attempt in range(retries + 1):
                try:
                    values = fn(self.scene, self.setup, *args)
                except InputError:
                    raise
                except Exception as exc:  # noqa: BLE001 - reported, then retried or named
                    self._report_error(task, attempt, retries, exc, stats)
                    continue
                self._finish(task, values, results, stats, bar)
                break

    def _report_error(self, task, attempt, retries, exc, stats):
        record = {"step": self._label(task), "attempt": attempt + 1, "error": f"{type(exc).__name__}: {exc}"}
        if attempt < retries:
            stats["retried"].append(record)
            print(f"lumiscape: study step {record['step']} failed ({record['error']}); retrying", file=sys.stderr)
        else:
            stats["failed"].append(record)

    def _run_dask(self, missing, results, stats, bar, retries, client, workers, scheduler):
        from distributed import as_completed

        own = client is None
        if own:
            client, cluster = connect(workers, scheduler)
        try:
            stats["executor"] = "dask"
            stats["workers"] = len(client.nthreads())
            scene_f, setup_f = client.scatter([self.scene, self.setup], broadcast=True, hash=False)
            pending = {}  # future key -> (task, attempt)

            def submit(task, attempt):
                fn, args = self.task_call(task)
                fut = client.submit(fn, scene_f, setup_f, *args, pure=False)
                pending[fut.key] = (task, attempt)
                return fut

            done = as_completed([submit(task, 0) for task in missing])
            for fut in done:
                task, attempt = pending.pop(fut.key)
                if fut.status == "finished":
                    self._finish(task, fut.result(), results, stats, bar)
                else:
                    exc = fut.exception()
                    if isinstance(exc, InputError):
                        raise exc
                    self._report_error(task, attempt, retries, exc, stats)
                    if attempt < retries:
                        done.add(submit(task, attempt + 1))
                fut.release()
        finally:
            if own:
                client.close()
                if cluster is not None:
                    cluster.close()


class Study(TaskRunner):
    """A study of one scene over receivers and a time window.

    scene: a loaded `scene.Scene`; box_settings, options: from `render.options.options_from_config`;
    points, normals: (n, 3) world metres and unit vectors; window: a `StudyWindow`.
    cache_dir: folder for finished steps (None: no cache, no resume).
    """

    def __init__(self, scene, box_settings, options, points, normals, window: StudyWindow, gl_backend=None,
                 cache_dir=None, sky_factor=True):
        self.scene = scene
        self.setup = StepSetup(box_settings, options, np.asarray(points, float), np.asarray(normals, float),
                               gl_backend)
        self.window = window
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.want_sky_factor = sky_factor
        self.fingerprint = self._fingerprint()

    def _fingerprint(self) -> str:
        """A hash of everything but the time that decides a step's numbers."""
        h = hashlib.sha256()
        s = self.scene
        for arr in (s.vertices, s.triangles, s.triangle_object, self.setup.points, self.setup.normals):
            h.update(np.ascontiguousarray(arr).tobytes())
        config = {k: v for k, v in s.config.items() if k != "camera"}
        site = {k: v for k, v in config.get("site", {}).items() if k != "time"}  # the step gives the time
        config = {**config, "site": site}
        h.update(json.dumps(config, sort_keys=True, default=str).encode())
        h.update(repr((self.setup.box_settings, self.setup.options)).encode())
        return h.hexdigest()[:16]

    def _step_key(self, index):
        if index == SKY_FACTOR_STEP:
            return SKY_FACTOR_STEP
        return self.window.times[index].astimezone(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")

    # ------------------------------------------------------------------ run
    def tasks(self):
        """Task ids: step indices, then the sky factor."""
        ids = list(range(len(self.window.times)))
        return ids + ([SKY_FACTOR_STEP] if self.want_sky_factor else [])

    def run(self, client=None, workers=None, scheduler=None, retries=2, quiet=True, step_function=None) -> StudyResult:
        """`TaskRunner.run`; step_function replaces `compute_step` (tests inject failures with it)."""
        self.step_function = step_function or compute_step
        return super().run(client, workers, scheduler, retries, quiet)

    def task_call(self, task):
        if task == SKY_FACTOR_STEP:
            return compute_sky_factor, ()
        return getattr(self, "step_function", compute_step), (self.window.times[task],)

    def _label(self, task):
        return SKY_FACTOR_STEP if task == SKY_FACTOR_STEP else self.window.times[task].isoformat()

    def _combine(self, results, stats) -> StudyResult:
        steps = range(len(self.window.times))
        w = self.window.weights_h
        E_sky = np.stack([results[k]["E_sky"] for k in steps])
        E_sun = np.stack([results[k]["E_sun"] for k in steps])
        fraction = np.stack([results[k]["fraction"] for k in steps])
        up = np.array([bool(results[k]["sun_up"]) for k in steps])
        wu = (w * up)[:, None]
        sky_factor = results[SKY_FACTOR_STEP]["sky_factor"] if self.want_sky_factor else np.full(len(self.setup.points), np.nan)
        stats["step_seconds"] = float(sum(float(results[k]["seconds"]) for k in results))
        stats["steps"] = len(self.window.times)
        return StudyResult(self.setup.points, self.setup.normals, self.window.times, w,
                           sun_hours=(wu * fraction).sum(0), shade_hours=(wu * (1.0 - fraction)).sum(0),
                           H_direct=(w[:, None] * E_sun).sum(0), H_sky=(w[:, None] * E_sky).sum(0),
                           sky_factor=sky_factor, E_sky=E_sky, E_sun=E_sun, fraction=fraction, sun_up=up,
                           stats=stats)


def local_cluster(workers, threads=None):
    """A `distributed.LocalCluster` of `workers` processes with one task thread each, and
    `threads` rasteriser and numpy threads per worker (default: the cores shared out).

    Set before each worker starts: ``LP_NUM_THREADS`` (llvmpipe; an existing value is kept),
    ``OMP/OPENBLAS/MKL_NUM_THREADS``, and glibc's trim threshold raised from Dask's 64 KiB to
    64 MiB, since a step allocates and frees arrays of tens of MB and trimming them each time
    makes the next step fault them in again.
    """
    import logging

    import dask
    from distributed import LocalCluster

    cores = os.cpu_count() or 1
    per = str(threads or max(1, cores // workers))
    pre = {"MALLOC_TRIM_THRESHOLD_": str(64 << 20), "OMP_NUM_THREADS": per, "OPENBLAS_NUM_THREADS": per,
           "MKL_NUM_THREADS": per}
    env = {"LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS", per) if threads is None else per}
    with dask.config.set({"distributed.nanny.pre-spawn-environ": pre}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                            silence_logs=logging.ERROR, env=env)


def pin_worker_threads(cpus):
    """Pin every thread of this worker process to `cpus` (Linux; run with `Client.run`), so a
    benchmark measures per core: llvmpipe's rasteriser threads would otherwise take idle cores."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), set(cpus))
        except OSError:
            pass
    return sorted(os.sched_getaffinity(0))


#: Seconds to reach a `--scheduler` and finish Dask's handshake with it (a server that accepts
#: the connection and never answers would otherwise hold the study for ever).
CONNECT_TIMEOUT_S = 15.0
#: Seconds to wait for a scheduler to have at least one worker.
WORKER_WAIT_S = 30.0


def scheduler_address(text: str) -> str:
    """`text` checked as a Dask address, ``tcp://HOST:PORT`` (``tls://``, ``ws://``, ``wss://``,
    ``inproc://`` too) or ``HOST:PORT``; an InputError names what is wrong."""
    from urllib.parse import urlsplit

    text = str(text).strip()
    address = text if "://" in text else f"tcp://{text}"
    parts = urlsplit(address)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme == "inproc" and parts.netloc:
        return address
    if parts.scheme not in ("tcp", "tls", "ws", "wss") or not parts.hostname or port is None or parts.path not in ("", "/"):
        raise InputError(f"--scheduler {text!r}: expected a Dask address such as tcp://HOST:PORT")
    return address


def connect(workers=None, scheduler=None):
    """(client, cluster): a client of the cluster at `scheduler` (cluster None), or of a new
    `local_cluster` of `workers` processes (default: one per core). Connecting to a scheduler
    takes at most `CONNECT_TIMEOUT_S` (handshake included) and waiting for its first worker at
    most `WORKER_WAIT_S`; each failure is an InputError that says what is wrong."""
    import logging

    from distributed import Client

    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    if scheduler:
        address = scheduler_address(scheduler)
        box, lock = {}, threading.Lock()

        def attempt():
            try:
                client = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
            except BaseException as exc:  # noqa: BLE001 - reported below, whatever it is
                # the error's type and words, not the error: its traceback holds the half-made
                # Client, which the garbage collector would close later on whatever thread it
                # runs, maybe one starting another event loop: distributed's LoopRunner then
                # deadlocks (seen once in CI). Collected here instead, where no loop is held.
                box["error"] = (type(exc), " ".join(str(exc).split()))
                del exc
                gc.collect()
                return
            with lock:
                if box.get("abandoned"):
                    client.close()
                else:
                    box["client"] = client

        # distributed's own timeout covers the TCP connection, not a peer that never answers
        # the handshake: bound the whole attempt from outside.
        thread = threading.Thread(target=attempt, daemon=True, name="lumiscape-connect")
        thread.start()
        thread.join(CONNECT_TIMEOUT_S + 2.0)
        with lock:
            box["abandoned"] = thread.is_alive()
            late = box.pop("client", None) if box["abandoned"] else None
        if late is not None:
            late.close()
        if box["abandoned"]:
            raise InputError(f"--scheduler {scheduler}: no Dask scheduler answered within {CONNECT_TIMEOUT_S:g} s")
        if "error" in box:
            kind, words = box["error"]
            if issubclass(kind, (OSError, TimeoutError)):
                reason = f"cannot connect ({words or kind.__name__})"
            else:  # e.g. an HTTP server: its reply read as a message length (MemoryError)
                reason = f"not a Dask scheduler ({kind.__name__})"
            raise InputError(f"--scheduler {scheduler}: {reason}")
        client = box["client"]
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except Exception:  # noqa: BLE001 - distributed raises TimeoutError (of several kinds)
            client.close()
            raise InputError(f"--scheduler {scheduler}: the scheduler has no workers "
                             f"(none joined within {WORKER_WAIT_S:g} s)") from None
        return client, None
    n = (os.cpu_count() or 1) if workers is None else int(workers)
    if not 1 <= n <= 512:
        raise InputError(f"--workers {n}: expected 0 (no Dask) to 512")
    cluster = local_cluster(n)
    return Client(cluster), cluster

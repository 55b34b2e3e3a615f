"""The render pipeline, one way through (paper §3-§6): scene -> sun and sky -> receiving
parallelepiped -> candidate culling -> GL occlusion passes -> illuminance -> shading ->
image and numbers. Times are kept in the rows of the paper's Table 1.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lumiscape.box.illuminance import open_sky_irradiance
from lumiscape.box.lighting import Illumination, build_illumination
from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.errors import InputError
from lumiscape.render.effects import plan_effects
from lumiscape.render.options import RenderOptions
from lumiscape.render.points import PointLighting, light_points
from lumiscape.render.shading import background_radiance, open_sky_specular, reflect, surface_radiance
from lumiscape.render.timings import TIMING_ROWS, Timings
from lumiscape.render.visible import extract_visible_surfaces
from lumiscape.scene.camera import Camera
from lumiscape.sky.sun import solar_position
from lumiscape.threads import single_blas_thread




def moment_illumination(scene, box_settings, when=None) -> Illumination:
    """Sun, sky and box for the scene's site and time (or `when`)."""
    moment = when or scene.time
    sun = solar_position(scene.latitude, scene.longitude, moment, scene.elevation)
    return build_illumination(sun, scene.section("atmosphere"), box_settings, scene.latitude,
                              scene.longitude, moment.month, scene.elevation)


@dataclass
class RenderResult:
    """Images (rows, cols, ...) rows top to bottom: radiance (3 channels, W m^-2 sr^-1), broadband
    E_sky, E_sun (W/m^2), sun_fraction, illuminance_lux; stats: Table 1 timings and counts;
    irradiance_rgb (rows, cols, 3): E_sky + E_sun per channel (the light's colour, W/m^2);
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
    """The standard layers of an EXR renderer, (rows, cols) float each, by channel name:
    ``Z`` distance along the camera's viewing axis (m; OpenEXR's convention: the camera-space z
    of `Camera.world_to_camera`), ``P.X P.Y P.Z`` world position (m), ``N.X N.Y N.Z`` world unit
    normal turned toward the camera, ``A`` 1 on scene pixels and 0 on sky and background,
    ``object_id`` the index of the scene's object (its order in the scene, from 0) plus 1, 0 on
    the background, ``albedo.R albedo.G albedo.B`` the linear diffuse reflectance (material x
    vertex colour x texture). Background pixels hold 0 in Z, P, N and albedo."""
    rows, cols = camera.height, camera.width
    out = {}

    def image(values):
        img = np.zeros(rows * cols)
        img[vis.pixels] = values
        return img.reshape(rows, cols)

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


@single_blas_thread
def render(gl, scene, camera: Camera, box_settings: BoxSettings, options: RenderOptions, quiet=True,
           illumination=None, timings=None, culling_index=None) -> RenderResult:
    """Render one image of `scene` from `camera` (paper §3, §6). culling_index: a shared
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

    def lighting(sel, passes=("skylight", "direct_light")):
        """Light the visible points `sel` (indices into vis.points) with the pass families
        `passes`; adaptive points call it several times, and all calls share one culling index
        (it depends on the sun, not on the points)."""
        nonlocal culling_index
        candidates = None
        if options.method == "proposed" and scene.n_polygons:
            from lumiscape.culling.candidates import CandidateSelector, CullingIndex

            with timings("candidate_limitation"):
                if culling_index is None:
                    culling_index = CullingIndex(scene, illum.box, options)
                index = culling_index
                candidates = CandidateSelector(scene, illum.box, options, vis.points[sel], vis.normals[sel],
                                               vis.primitive.ravel()[vis.pixels][sel], index=index)
            candidates.mark_booked()  # (booked by the block above)
        return light_points(gl, scene, illum, vis.points[sel], vis.normals[sel], options, timings,
                            mirror=mirror[sel] if plan.runs("specular") else None,
                            shininess=np.where(specular, shin, np.nan)[sel], quiet=quiet,
                            candidates=candidates, plan=plan, passes=passes), candidates

    if options.point_stride > 1 and len(vis.pixels) and plan.runs("skylight"):
        lit, candidates = _adaptive_lighting(vis, camera, scene, illum, options, plan, lighting, mirror,
                                             np.where(specular, shin, np.nan), timings, shiny=ks > 0)
    else:
        lit, candidates = lighting(np.arange(len(vis.points)))
    with timings("other"):
        rows, cols = camera.height, camera.width
        radiance = np.zeros((rows * cols, 3))
        background = np.ones(rows * cols, bool)
        background[vis.pixels] = False
        radiance[background] = background_radiance(illum, camera.pixel_rays().reshape(-1, 3)[background],
                                                   options.ground_albedo)
        radiance[vis.pixels] = surface_radiance(diffuse, ks, shin, vis.normals, mirror, lit.E_sky, lit.E_sun,
                                                illum.sun.direction, lit.sky_spec)
        layers = {}
        for name, values in (("E_sky", lit.E_sky.sum(1)), ("E_sun", lit.E_sun.sum(1)),
                             ("sun_fraction", lit.sun_fraction), ("illuminance_lux", lit.lux)):
            img = np.zeros(rows * cols)
            img[vis.pixels] = values
            layers[name] = img.reshape(rows, cols)
    timings["total"] = time.perf_counter() - t_start
    # "other" is everything not in another row (file output is added by the caller).
    timings["other"] = max(timings["total"] - sum(timings[k] for k in TIMING_ROWS if k not in ("total", "other")), 0.0)
    counts = dict(lit.counts)
    effects = counts.pop("effects")
    counts.update({"pixels": rows * cols, "background_pixels": int(background.sum()),
                   "box_elements": int(len(illum.box.C)), "sky_elements": int(illum.box.sky_mask.sum()),
                   "sun_elements": int(len(illum.box.sun_cell_i)), "removed_degenerate": scene.removed_degenerate})
    if candidates is not None:
        counts.update(candidates.counts)
    stats = {"timings": dict(timings), "counts": counts, "effects": effects, "method": options.method, "gl": gl.info()}
    irradiance_rgb = np.zeros((rows * cols, 3))
    irradiance_rgb[vis.pixels] = lit.E_sky + lit.E_sun
    return RenderResult(radiance.reshape(rows, cols, 3), layers["E_sky"], layers["E_sun"], layers["sun_fraction"],
                        layers["illuminance_lux"], illum.horizontal_global() / np.pi, stats, illum,
                        irradiance_rgb.reshape(rows, cols, 3), geometry_layers(vis, camera),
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
    try:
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
    finally:
        # the scene's own geometry again, whether the frames ran to the end, failed or were
        # abandoned (a generator closed early)
        scene.vertices[:] = base


def _adaptive_lighting(vis, camera, scene, illum, options, plan, lighting, mirror, shininess, timings, shiny):
    """PointLighting of every visible point with adaptive skylight points
    (`interpolation.lattice_skylight`, which is `adaptive_skylight` on a lattice of 1) and the
    sun at every point; shiny (n,) bool: points whose sky specular term reaches the image (a
    specular reflectance above 0). Returns (PointLighting, the candidate selector of the sun's
    call)."""
    from lumiscape.render.interpolation import FLOOR_SHARE, PixelGeometry, lattice_skylight, sun_allowance

    everywhere = np.arange(len(vis.points))
    sun, candidates = lighting(everywhere, passes=("direct_light",))
    box, normals = illum.box, vis.normals
    spec_pixels = np.isfinite(shininess) if plan.runs("specular") else np.zeros(len(normals), bool)
    with timings("illuminance_sky"):
        open_values = open_sky_irradiance(box, normals)
        if spec_pixels.any():
            spec_open = np.zeros((len(normals), 3))
            sel = np.nonzero(spec_pixels)[0]
            spec_open[sel] = open_sky_specular(box, normals[sel], mirror[sel], shininess[sel])
            open_values = np.hstack([open_values, spec_open])
        geometry = PixelGeometry.of(vis, camera, scene)
    calls = []

    def sky(points):
        lit, _ = lighting(points, passes=("skylight",))
        calls.append(lit.counts)
        return lit.E_sky if open_values.shape[1] == 3 else np.hstack([lit.E_sky, lit.sky_spec])

    # (the refinement's own bookkeeping falls in "other"; its passes book their rows)
    floor = FLOOR_SHARE * np.tile(box.horizontal_sky_irradiance(), open_values.shape[1] // 3)
    allowance = None
    if options.interpolation_basis == "total":
        # the tolerance a share of what each pixel shows: its sun, computed above, plus its sky;
        # not where the sky's specular term, which follows E_sky's cells, shows (it is no share
        # of E_sun); where it is forced on for a purely diffuse material it shows nothing
        allowance = sun_allowance(geometry, sun.E_sun, open_values, exempt=spec_pixels & shiny)
    values, adaptive_counts = lattice_skylight(geometry, camera.height, options.point_lattice, options.point_stride,
                                               options.interpolation, sky, open_values, floor, allowance)
    counts = dict(sun.counts)
    for part in calls:
        for key, value in part.items():
            if isinstance(value, (int, float)) and key not in ("polygons", "points"):
                counts[key] = counts.get(key, 0) + value
    counts.update(adaptive_counts)
    spec = values[:, 3:6] if values.shape[1] == 6 else None
    return PointLighting(values[:, :3], sun.E_sun, sun.sun_fraction, spec, counts), candidates

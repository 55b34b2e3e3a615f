"""Render options from a scene's [render] table, and the quality presets (element grids)."""
from __future__ import annotations

from dataclasses import dataclass, field

from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.sky.atmosphere import SKY_TABLE_SIZE
from lumiscape.errors import InputError, require_range
from lumiscape.render.effects import parse_forced
from lumiscape.render.interpolation import INTERPOLATION_BASES, INTERPOLATION_RULES

METHODS = ("proposed", "conventional")


@dataclass
class RenderOptions:
    """How to compute, beyond the box's element grid (scene ``[render]`` table).

    method: 'proposed' (§4 candidate culling) or 'conventional' (every polygon everywhere).
    supersample: coverage pixels per element side (1 = the paper's 0/1 H_i; the default 2
    measured 2.6x more accurate for 3-11% more time, benchmarks/accuracy.py).
    behind_surface, small_node, cplanes: the three reductions of §4, each switchable.
    small_node_factor: eq. 2 fires when ``l_R^2 / l_OR^2 < factor * dS`` (1 = the paper; the
    draft preset's 32 draws many more nodes as their boxes: faster, darker skylight).
    point_stride, interpolation: adaptive calculation points (`render.interpolation`): the
    coarsest cell side in pixels (1 = every visible pixel is a calculation point, as in the
    paper and Table 1) and the refinement rule, `strict` or `loose`. This dataclass's default
    is one point per pixel; scene files, `options_from_config` and the command line default to
    DEFAULT_POINT_STRIDE. point_lattice: skylight points only on every n-th pixel row and
    column, the pixels between taking those on their own surface (1 = any pixel; the draft
    preset's 2; `interpolation.lattice_skylight`). interpolation_basis: what the rule's
    tolerance is a share of in an image: 'total', the pixel's E_sky + E_sun (the sun is
    computed at every pixel first, so the tolerance bounds the error of what the pixel shows),
    or 'sky', E_sky alone (every E_sky value held to the tolerance by itself).
    cplane_spacing: metres between c-plane cutting planes (0 = scene-scale default).
    near_first: near-first coverage culling in the skylight passes (ours, not the paper's; exact:
    `occlusion.DrawRanges`); near_distance: metres from a point beyond which candidates wait for
    the second pass (0 = scene-scale default, `culling.default_near_distance`).
    triangle_cull: per-triangle culling on the GL device before each proposed-method draw (ours,
    not the paper's; exact: `occlusion.OcclusionRenderer`).
    overlap: keep the GL device busy while the CPU works: candidate lists, the CPU steps
    between passes and each batch's illuminance on worker threads, two batches in flight
    (`occlusion.OcclusionRenderer.render_batches`); changes no number.
    sample_weights: with supersample > 1, each coverage sample of an element counts by its own
    share of the element's light on the receiver (sky radiance x cosine x solid angle, from the
    box's sub-cell moments) rather than equally (eq. 1's H_i; `occlusion.coverage`). False: the
    equal count, as before (benchmarks/sky_bias.py compares the two).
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
    point_lattice: int = 1
    interpolation: str = "strict"
    interpolation_basis: str = "total"
    small_node_factor: float = 1.0
    near_first: bool = True
    near_distance: float = 0.0
    triangle_cull: bool = True
    overlap: bool = True
    sample_weights: bool = True


#: The coarsest cell of adaptive calculation points when a scene does not say (`interpolation`):
#: measured by benchmarks/adaptive.py against every pixel computed.
DEFAULT_POINT_STRIDE = 8
#: Named settings taken from the accuracy benchmark's Pareto front (benchmarks/accuracy.py);
#: `--quality NAME` applies one, and scene values and `--set` override it.
QUALITY_PRESETS = {
    "draft": {"N1": 5, "Nc": 1, "N2": 3, "N3": 5, "supersample": 1, "small_node_factor": 32.0,
              "point_stride": DEFAULT_POINT_STRIDE, "point_lattice": 2, "interpolation": "loose", "sky_table": 33},
    "default": {"N1": 11, "Nc": 3, "N2": 9, "N3": 9, "supersample": 2,
                "point_stride": DEFAULT_POINT_STRIDE, "interpolation": "strict"},
    "accurate": {"N1": 15, "Nc": 5, "N2": 11, "N3": 15, "supersample": 4, "point_stride": 1},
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
        subcells=cfg.get("subcells", 4), limb_darkening=_flag(cfg, "limb_darkening", False),
        sky_table=cfg.get("sky_table", SKY_TABLE_SIZE))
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
        point_stride=require_range("render.point_stride", cfg.get("point_stride", DEFAULT_POINT_STRIDE), 1, 32, integer=True),
        point_lattice=require_range("render.point_lattice", cfg.get("point_lattice", 1), 1, 4, integer=True),
        interpolation=_choice(cfg, "interpolation", "strict", INTERPOLATION_RULES),
        interpolation_basis=_choice(cfg, "interpolation_basis", "total", INTERPOLATION_BASES),
        small_node_factor=require_range("render.small_node_factor", cfg.get("small_node_factor", 1.0), 1.0, 1e4),
        near_first=_flag(cfg, "near_first", True),
        near_distance=require_range("render.near_distance", cfg.get("near_distance", 0.0), 0.0, 1e7),
        triangle_cull=_flag(cfg, "triangle_cull", True), overlap=_flag(cfg, "overlap", True),
        sample_weights=_flag(cfg, "sample_weights", True))
    return box, opts

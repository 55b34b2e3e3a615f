"""Every value that the Python side and the shaders share, in one place.

The shaders get them as ``#define`` lines at compile time (`SHADER_DEFINES`, through
`lumiscape.gpu.shaders.program` and `compute`), so a shader never spells one of them out;
tests/test_layout.py fails if it does.
"""
from __future__ import annotations

from lumiscape.box.parallelepiped import SEEN_COSINE
from lumiscape.scene.models import WRAP_MODES

#: View volumes a point can draw (skylight layers and faces, the sun's layer 3): the shaders'
#: arrays of per-volume uniforms.
VOLUME_SLOTS = 8
#: Triangles in one aligned block of the index pool (block_cull.comp tests each block's box
#: first; a culling unit holds at most this many). Measured on the default view (64 x 48):
#: boxes of 8, 16, 32 and 64 triangles would drop 52%, 41%, 27% and 15% of the pairs before
#: the triangle test.
TRIANGLE_CULL_BLOCK = 16
#: Invocations of a block_cull.comp work group (one unit each).
BLOCK_CULL_GROUP = 64
#: Units of a triangle_cull.comp work group (one invocation per triangle of each unit).
UNITS_PER_GROUP = 16
#: Pixel centres a culling test looks at one by one at most (more: the triangle is kept).
MAX_CENTRES = 16
#: 32-bit words of one indirect draw command: count, instances, first, base vertex, base
#: instance (the tile's record).
COMMAND_WORDS = 5
#: Clip distances of the occlusion vertex shader: the four sides of the tile and the near plane.
CLIP_DISTANCES = 5
#: vec4 records per tile of the instance buffer: eye and volume, tile placement, normal.
TILE_RECORD_VECS = 3
#: A coverage sample is drawn when its direction is this far in front of the receiver's plane
#: (cosine): half of eq. 1's own threshold, so that every sample eq. 1 counts is drawn despite
#: float32 rounding.
FRONT_COSINE = 0.5 * SEEN_COSINE
#: The drawability tests' slack, as a share of the longest ray through a tile's centres.
DRAWABLE_SLACK = 1e-4
#: Coverage that triangle culling writes itself needs the triangle's depths within this factor
#: (the fragment shader's interpolated position stays on the ray within float32 rounding).
WRITE_DEPTH_RATIO = 16.0
#: Storage-buffer bindings of the culling passes (and the coverage image's unit).
BINDINGS = {"POOL": 1, "RECORDS": 2, "UNITS": 3, "INDIRECT": 4, "KEPT": 5, "SURVIVORS": 6, "DISPATCH": 7,
            "BLOCKS": 8, "WRITTEN": 9, "CORNERS": 10}
COVERAGE_IMAGE_UNIT = 0
BOX_COVERAGE_IMAGE_UNIT = 1
#: Texture units of the visible-surface pass: one per pair of wrap modes (s, t), 3 * s + t.
WRAP_PAIRS = len(WRAP_MODES) ** 2
#: A material's texture layer when it has no texture.
NO_TEXTURE = -1
#: Storage-buffer bindings of the visible-surface pass.
VISIBLE_BINDINGS = {"TRIANGLE_NORMALS": 0, "TRIANGLE_IDS": 1, "MATERIALS": 2}


def _glsl(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


SHADER_DEFINES = {
    "VOLUME_SLOTS": VOLUME_SLOTS, "TRIANGLE_CULL_BLOCK": TRIANGLE_CULL_BLOCK, "BLOCK_CULL_GROUP": BLOCK_CULL_GROUP,
    "UNITS_PER_GROUP": UNITS_PER_GROUP, "TRIANGLE_CULL_GROUP": UNITS_PER_GROUP * TRIANGLE_CULL_BLOCK,
    "MAX_CENTRES": MAX_CENTRES, "COMMAND_WORDS": COMMAND_WORDS, "CLIP_DISTANCES": CLIP_DISTANCES, "TILE_RECORD_VECS": TILE_RECORD_VECS,
    "FRONT_COSINE": FRONT_COSINE, "DRAWABLE_SLACK": DRAWABLE_SLACK, "WRITE_DEPTH_RATIO": WRITE_DEPTH_RATIO,
    "COVERAGE_IMAGE_UNIT": COVERAGE_IMAGE_UNIT, "BOX_COVERAGE_IMAGE_UNIT": BOX_COVERAGE_IMAGE_UNIT, "WRAP_PAIRS": WRAP_PAIRS, "NO_TEXTURE": NO_TEXTURE,
    **{f"BINDING_{k}": v for k, v in BINDINGS.items()},
    **{f"BINDING_{k}": v for k, v in VISIBLE_BINDINGS.items()},
}
SHADER_DEFINE_TEXT = {k: _glsl(v) for k, v in SHADER_DEFINES.items()}

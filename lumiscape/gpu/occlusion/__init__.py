"""The GL occlusion passes (paper §2.1 (2), §3), split by job: `layout` (where tiles lie, no
GL), `planner` (draw plans, no GL), `open_pixels` (the test between passes, no GL), `coverage`
(element samples and the reduction to H and S, no GL), `scheduler` (batches of CPU steps in
order, with worker threads, no GL), `stats` and `renderer` (the GL resources, passes and
readback)."""
from lumiscape.gpu.occlusion.layout import TileLayout, make_layout, pixel_centre_points
from lumiscape.gpu.occlusion.renderer import OcclusionRenderer

__all__ = ["OcclusionRenderer", "TileLayout", "make_layout", "pixel_centre_points"]

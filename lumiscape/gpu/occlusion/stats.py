"""What one family of occlusion passes did: counts of work and seconds of waiting (no GL)."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PassStats:
    """Counts of one family of passes (skylight or direct light) over all its batches.

    tiles, commands (indirect draws), triangle_tiles (triangle-tile pairs drawn), batches;
    proxy_only_elements: sky elements covered by small-node boxes alone (eq. 2);
    coverage_culled_triangle_tiles: pairs near-first culling left out; triangle_culled_ and
    block_culled_triangle_tiles: pairs the culling shaders dropped; written_triangle_tiles:
    pairs whose coverage the culling pass wrote itself. Seconds: lists_s making the candidate
    lists, lists_waited_s of it that the batches waited for, steps_waited_s that the main thread
    waited for the other CPU steps.
    """

    tiles: int = 0
    commands: int = 0
    triangle_tiles: int = 0
    batches: int = 0
    proxy_only_elements: int = 0
    coverage_culled_triangle_tiles: int = 0
    triangle_culled_triangle_tiles: int = 0
    block_culled_triangle_tiles: int = 0
    written_triangle_tiles: int = 0
    lists_s: float = 0.0
    lists_waited_s: float = 0.0
    steps_waited_s: float = 0.0

    def add(self, counts: dict):
        """Add a batch's counts (keys: the field names)."""
        for key, value in counts.items():
            setattr(self, key, getattr(self, key) + value)

"""Stage 4, candidate culling (paper §4): the scene tree with bounding boxes, eq. 2's small-node
replacement, c-plane space subdivision and the per-tile candidate lists."""

"""Stage 4, candidate culling (paper §4): the scene tree with bounding boxes, eq. 2's small-node
replacement, c-plane space subdivision and the per-tile candidate lists.

Modules: `geometry` (box and plane tests, eq. 2's bound), `tree` (the scene tree), `cplanes`
(c-plane indices), `candidates` (the per-sun index and the per-point candidate lists) and
`draw_ranges` (what culling hands to the occlusion passes)."""

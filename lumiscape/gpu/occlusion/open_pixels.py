"""The open-pixel test between a batch's passes (no GL; near-first coverage culling, ours and
exact): may a far range's box still cover a pixel that is not yet covered and that the
fragment shader can draw? See `culling.draw_ranges.DrawRanges`."""
from __future__ import annotations

import numpy as np

from lumiscape.culling.geometry import boxes_meet_planes

#: Pixels by which the open pixels' rectangle is widened before far ranges are tested against
#: it: a triangle the rasteriser lets cover a pixel centre reaches within float32 rounding of it.
OPEN_RECT_MARGIN = 0.01
#: Pixels by which projections (triangles and block boxes in triangle culling, range boxes in
#: the open-pixel test) are widened before they are tested for pixel centres. The culling
#: shaders project as the vertex shader does (float32: some 1e-3 px apart at most in a
#: 16384-pixel target) and the rasteriser snaps vertices to 1/256 px (llvmpipe, NVIDIA): 1/16 px
#: covers both with room (tests/gpu/test_occlusion.py fails at 0).
PIXEL_CENTRE_MARGIN = 1.0 / 16.0


def ranges_meet_open_pixels(elements, near, image, ranges, sel, pi, slot, eyes, normals):
    """bool over `sel` (indices of ranges with boxes): may the range's box cover an open
    pixel of its tile? Open: drawable (above the horizon in skylight passes, in front of the
    receiver) and, with `image` (the coverage so far) given, not yet covered. See
    `DrawRanges`. Two conservative tests, both must pass: the box reaches the view volume of
    the open pixels' rectangle (widened OPEN_RECT_MARGIN px; any box), and, for a box wholly
    beyond the near plane, the bounds of its corners' projections (widened
    PIXEL_CENTRE_MARGIN px) hold the centre of an open pixel (the rasteriser covers centres
    only). elements: the pass's `coverage.ElementMap`; near: its near plane, m."""
    lay = elements.layout
    tiles = len(pi)
    planes = np.zeros((tiles, 4, 3))
    has_open = np.zeros(tiles, bool)
    centre_ok = np.ones(len(sel), bool)
    owner = ranges.tile[sel]
    tile_x, tile_y = elements.tile_origins(pi, slot)
    chunks = []  # (slot, tiles): about 4M pixels at a time bounds the temporaries
    for s_index in range(len(lay.volumes)):
        t_all = np.nonzero(slot == s_index)[0]
        step = max(1, (1 << 22) // elements.slot_pixel_dirs[s_index][..., 0].size)
        chunks += [(s_index, t_all[a:a + step]) for a in range(0, len(t_all), step)]
    position = np.full(tiles, -1, np.int64)
    for s_index, t in chunks:
        v = lay.volumes[s_index]
        dirs = elements.slot_pixel_dirs[s_index]  # (h, w, 3)
        h, w = dirs.shape[:2]
        # drawable: the shader can write there (margins: doubtful pixels count as drawable)
        nrm = normals[pi[t]]
        # (a matrix product: einsum's own loop took 15 times as long here)
        open_ = (nrm @ dirs.reshape(-1, 3).T).reshape(len(t), h, w) > -1e-4
        open_ |= ~nrm.any(axis=1)[:, None, None]
        if elements.horizon:
            open_ &= (dirs[..., 2] > -1e-4)[None]
        if image is not None:
            rows = tile_y[t][:, None, None] + np.arange(h)[None, :, None]
            cols = tile_x[t][:, None, None] + np.arange(w)[None, None, :]
            open_ &= image[rows * elements.fb_width + cols] == 0  # (t, h, w)
        row_any, col_any = open_.any(axis=2), open_.any(axis=1)
        has_open[t] = row_any.any(axis=1)
        j0 = np.argmax(row_any, axis=1)
        j1 = h - 1 - np.argmax(row_any[:, ::-1], axis=1)
        i0 = np.argmax(col_any, axis=1)
        i1 = w - 1 - np.argmax(col_any[:, ::-1], axis=1)
        vol = elements.box.volumes[v]
        px, py = 2 * vol.half_i / w, 2 * vol.half_j / h
        # the open pixels' rectangle, widened by OPEN_RECT_MARGIN pixels (rasterisation ties)
        m = OPEN_RECT_MARGIN
        x0 = np.maximum(-vol.half_i + (i0 - m) * px, -vol.half_i)
        x1 = np.minimum(-vol.half_i + (i1 + 1 + m) * px, vol.half_i)
        y0 = np.maximum(-vol.half_j + (j0 - m) * py, -vol.half_j)
        y1 = np.minimum(-vol.half_j + (j1 + 1 + m) * py, vol.half_j)
        corners = np.stack([vol.point(x0, y0), vol.point(x1, y0), vol.point(x1, y1), vol.point(x0, y1)], axis=1)
        mid = corners.mean(axis=1)
        for side in range(4):
            plane = np.cross(corners[:, side], corners[:, (side + 1) % 4])
            plane /= np.linalg.norm(plane, axis=1, keepdims=True)
            planes[t, side] = plane * np.sign(np.einsum("tk,tk->t", plane, mid))[:, None]
        # the boxes of this chunk's ranges: does their projection hold an open pixel centre?
        position[t] = np.arange(len(t))
        mine = np.nonzero(position[owner] >= 0)[0]
        position[t] = -1
        if not len(mine):
            continue
        local = np.searchsorted(t, owner[mine])
        sat = np.zeros((len(t), h + 1, w + 1), np.int32)  # open pixels at or below-left
        np.cumsum(np.cumsum(open_, axis=1, dtype=np.int32), axis=2, out=sat[:, 1:, 1:])
        centre_ok[mine] = box_holds_open_centre(
            *ranges.boxes(sel[mine]), eyes[pi[owner[mine]]], vol.projection(),
            near, w, h, sat, local)
    meets = has_open[owner] & centre_ok
    if image is not None:  # (before any coverage, the open rectangle adds little to the centre test)
        idx = np.nonzero(meets)[0]
        meets[idx] = boxes_meet_planes(*ranges.boxes(sel[idx]), eyes[pi], planes, owner[idx])
    return meets


def box_holds_open_centre(lo, hi, eyes, projection, near, w, h, sat, tile):
    """(n,) bool: may box n (lo, hi (n, 3), scene frame) cover an open pixel centre of its tile?
    eyes (n, 3); projection: the view volume's 3x3 window projection; w, h: tile pixels;
    sat (t, h + 1, w + 1): summed open-pixel counts of the tiles, box n in tile[n]. A box with a
    corner at or before the near plane passes (the clipper may make anything of it)."""
    n = len(lo)
    if n == 0:
        return np.zeros(0, bool)
    # columns, float32 (the margin is thousands of times float32's rounding here); the corners
    # in Gray-code order, each one edge from the one before
    P = np.asarray(projection, np.float32)
    c = P @ (np.asarray(lo, np.float32) - np.asarray(eyes, np.float32)).T  # (3, n): corner lo
    edge = [P[:, d:d + 1] * (np.asarray(hi[:, d], np.float32) - np.asarray(lo[:, d], np.float32))[None] for d in range(3)]
    beyond = np.ones(n, bool)
    x0 = np.full(n, np.inf, np.float32)
    x1 = np.full(n, -np.inf, np.float32)
    y0, y1 = x0.copy(), x1.copy()
    for step in range(8):
        if step:
            d = (step & -step).bit_length() - 1  # the bit that flips from Gray code step - 1 to step
            c = c + edge[d] if (step ^ (step >> 1)) >> d & 1 else c - edge[d]
        beyond &= c[2] > near
        z = np.where(c[2] > near, c[2], np.float32(1.0))
        x, y = c[0] / z, c[1] / z
        np.minimum(x0, x, out=x0)
        np.maximum(x1, x, out=x1)
        np.minimum(y0, y, out=y0)
        np.maximum(y1, y, out=y1)
    m = PIXEL_CENTRE_MARGIN
    # pixel centres c + 0.5 within [min - m, max + m]: c from ceil(min - m - 0.5) to floor(max + m - 0.5)
    with np.errstate(invalid="ignore"):
        i0 = np.clip(np.ceil((x0 + 1.0) * (0.5 * w) - m - 0.5), 0, w).astype(np.int64)
        i1 = np.clip(np.floor((x1 + 1.0) * (0.5 * w) + m - 0.5), -1, w - 1).astype(np.int64)
        j0 = np.clip(np.ceil((y0 + 1.0) * (0.5 * h) - m - 0.5), 0, h).astype(np.int64)
        j1 = np.clip(np.floor((y1 + 1.0) * (0.5 * h) + m - 0.5), -1, h - 1).astype(np.int64)
    some = (i0 <= i1) & (j0 <= j1)
    i0, j0 = np.minimum(i0, w - 1), np.minimum(j0, h - 1)
    i1, j1 = np.maximum(i1, i0), np.maximum(j1, j0)
    count = (sat[tile, j1 + 1, i1 + 1] - sat[tile, j0, i1 + 1] - sat[tile, j1 + 1, i0] + sat[tile, j0, i0])
    return ~beyond | (some & (count > 0))

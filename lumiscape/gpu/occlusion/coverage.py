"""From coverage to H and S (no GL): which target pixels are the coverage samples of each
box element, and the reduction of a batch's coverage image to H_i (1 - covered share of each
sky element, for eq. 1) and the visible share of each layer-3 element of the sun's disc."""
from __future__ import annotations

import numpy as np

from lumiscape.arrays import distinct_rows
from lumiscape.gpu.constants import FRONT_COSINE
from lumiscape.gpu.occlusion.layout import pixel_centre_points, unit_vectors


class ElementMap:
    """The coverage samples of every element in a point's block, and the batch reducer.

    sky_offsets (n_sky, k^2) pixel offsets from a block's origin; sky_slot (n_sky,) the
    element's volume slot or -1 (not drawn by this pass); sample_dirs (n_sky, k^2, 3) unit
    world directions of the samples; sample_above: which lie above the horizon; sample_moment
    (n_sky, k^2, 3) or None: each sample's cosine moment (W/m^2, channels summed), which
    weighs it in `sky_coverage`; sun_offsets,
    sun_slot likewise for the layer-3 elements; slot_pixel_dirs: per slot (h, w, 3) unit
    directions through each coverage pixel's centre. A map that draws no sky volume (the
    sun's passes: `draws_sky` False) leaves the sky samples' directions and moments unset
    (zeros, None): nothing reads them.
    """

    def __init__(self, box, layout, slot_of_volume, supersample, fb_width, blocks_per_row, horizon, sample_weights=True):
        """Pixel offsets (relative to a block's origin, as dy * fb_width + dx) of every element."""
        self.box, self.layout, self.slot_of_volume, self.supersample = box, layout, slot_of_volume, int(supersample)
        self.fb_width, self.blocks_per_row, self.horizon = int(fb_width), int(blocks_per_row), bool(horizon)
        box, ss, lay = self.box, self.supersample, self.layout  # ss x ss coverage samples per element
        sub = np.arange(ss)
        dx, dy = np.meshgrid(sub, sub, indexing="ij")
        dx, dy = dx.ravel(), dy.ravel()

        slot_lookup = np.full(len(box.volumes), -1, np.int64)
        for v, slot_index in self.slot_of_volume.items():
            slot_lookup[v] = slot_index

        def offsets(vol_idx, ci, cj):
            slot = slot_lookup[np.asarray(vol_idx, np.int64)]
            ox = np.where(slot >= 0, lay.offsets[np.maximum(slot, 0), 0], 0)
            px = ox[:, None] + ci[:, None] * ss + dx[None, :]
            py = cj[:, None] * ss + dy[None, :]
            flat = (py * self.fb_width + px).astype(np.int64)
            flat[slot < 0] = 0  # not drawn by this renderer: read anywhere, then forced to 1
            return flat, slot

        self.sky_offsets, self.sky_slot = offsets(box.volume_index, box.cell_i, box.cell_j)
        self.draws_sky = bool((self.sky_slot >= 0).any())
        # coverage samples of each sky element that lie above the horizon (see module docstring);
        # a renderer of the sun's passes alone reads none of them
        above = np.zeros(self.sky_offsets.shape, bool)
        self.sample_dirs = np.zeros(self.sky_offsets.shape + (3,), np.float32)
        for v in set(box.volume_index.tolist()) if self.draws_sky else ():
            sel = np.nonzero(box.volume_index == v)[0]
            grid = pixel_centre_points(box.volumes[v], ss)
            d = grid[box.cell_j[sel][:, None] * ss + dy[None, :], box.cell_i[sel][:, None] * ss + dx[None, :]]
            self.sample_dirs[sel] = unit_vectors(d)
            above[sel] = d[..., 2] >= 0.0
        self.sample_above = above
        n_above = above.sum(axis=1)
        self.sky_samples = np.maximum(n_above, 1).astype(np.float32) if self.horizon else np.full(len(above), ss * ss, np.float32)
        # An element whose samples all lie below the horizon (a sliver of sky) takes the H of the
        # nearest element, by direction, that has samples above it.
        mine = self.sky_slot >= 0
        sliver = np.nonzero(mine & (n_above == 0) & (box.C.sum(axis=1) > 0))[0] if self.horizon else np.zeros(0, int)
        donors = np.nonzero(mine & (n_above > 0))[0]
        self.sliver, self.sliver_donor = sliver, np.zeros(0, int)
        if len(sliver) and len(donors):
            self.sliver_donor = donors[np.argmax(box.direction[sliver] @ box.direction[donors].T, axis=1)]
        else:
            self.sliver = np.zeros(0, int)
        # each coverage sample's own cosine moment (sky radiance times direction, integrated
        # over the sample's part of its element): eq. 1 weighs the samples by it (`sky_coverage`)
        self.sample_moment = None
        if sample_weights and box.subcell_G is not None and ss > 1 and self.draws_sky:
            m = int(round(np.sqrt(box.subcell_G.shape[1])))
            edges_s, edges_m = np.arange(ss + 1) / ss, np.arange(m + 1) / m
            # share of sub-cell a inside sample row d, along one axis of the element
            share = np.clip(np.minimum(edges_s[1:, None], edges_m[None, 1:])
                            - np.maximum(edges_s[:-1, None], edges_m[None, :-1]), 0.0, None) * m
            # sample k = dx * ss + dy, sub-cell a * m + b: the product of the two axes' shares
            self.sample_moment = np.einsum("km,emc->ekc", np.kron(share, share), box.subcell_G.sum(axis=2)).astype(np.float32)
        self.sun_offsets, sun_slot = offsets(np.full(len(box.sun_cell_i), box.sun_volume), box.sun_cell_i, box.sun_cell_j)
        # the same samples as indices into one point's block of pixels, row by row (`_block_samples`)
        bw = lay.block[0]
        def in_block(flat):
            return ((flat // self.fb_width) * bw + flat % self.fb_width).ravel()

        self.sky_in_block, self.sun_in_block = in_block(self.sky_offsets), in_block(self.sun_offsets)
        self.sun_slot = self.slot_of_volume.get(box.sun_volume, -1)
        # unit direction through each coverage pixel's centre, per slot: (h, w, 3), row j col i
        self.slot_pixel_dirs = [unit_vectors(pixel_centre_points(box.volumes[v], ss)) for v in lay.volumes]

    def tile_origins(self, pi, slot):
        """Pixel (x, y) of the lower-left corner of tile (point pi, volume slot) in the target."""
        lay = self.layout
        return ((pi % self.blocks_per_row) * lay.block[0] + lay.offsets[slot, 0],
                (pi // self.blocks_per_row) * lay.block[1] + lay.offsets[slot, 1])

    def _block_grid(self, image, n):
        """A view (block rows, bh, blocks a row, bw) of the target's blocks of n points."""
        (bw, bh), per_row = self.layout.block, self.blocks_per_row
        rows = -(-n // per_row)
        return image[:rows * bh * self.fb_width].reshape(rows, bh, self.fb_width)[:, :, :per_row * bw].reshape(rows, bh, per_row, bw)

    def _blocks(self, image, n, which=None):
        """(n, block pixels) uint8: each point's block of the target (or only the points
        `which`), row by row: one copy of the blocks instead of an index per sample."""
        grid = self._block_grid(image, n)
        if which is not None:
            return grid[which // self.blocks_per_row, :, which % self.blocks_per_row, :].reshape(len(which), -1)
        return grid.transpose(0, 2, 1, 3).reshape(-1, grid.shape[1] * grid.shape[3])[:n]

    def _block_samples(self, image, n):
        """(n, n_sky, k^2) uint8: the coverage samples of every sky element of the batch's points."""
        return np.take(self._blocks(image, n), self.sky_in_block, axis=1).reshape((n,) + self.sky_offsets.shape)

    def batch_result(self, image, only, n, normals, tile_mask):
        """(H, S, proxy-only element count) of a batch from its coverage (see `render_batches`)."""
        proxy_only = 0
        if not self.draws_sky:  # the direct-light pass: no sky element to read
            H = np.ones((n, len(self.box.C)), dtype=np.float32)
        else:
            H = self.sky_coverage(image, n, normals, tile_mask)
        if only is not None and self.draws_sky:
            drawn_sky = tile_mask[:, np.maximum(self.sky_slot, 0)] & (self.sky_slot >= 0)[None, :]
            proxy_only = int((self._block_samples(only.view(np.uint8), n).any(axis=2) & drawn_sky).sum())
        if self.sun_slot >= 0 and len(self.sun_offsets):
            S = self.sun_visibility(image, n)
            S[~tile_mask[:, self.sun_slot]] = 1.0
        else:
            S = np.ones((n, len(self.sun_offsets)), dtype=np.float32)
        return H, S, proxy_only

    def sun_visibility(self, image, n):
        """S (n, n_sun) float32: the unoccluded share of each layer-3 element of the batch's
        n points. A tile left wholly open (or wholly covered) gives exactly 1 (0) for every
        element without gathering its samples: a wide disc has thousands, and most tiles are
        one or the other (a swept disc's, `studies.annual`, nearly all)."""
        lay, slot = self.layout, self.sun_slot
        (ox, oy), (w, h) = lay.offsets[slot], lay.sizes[slot]
        tiles = self._block_grid(image, n)[:, oy:oy + h, :, ox:ox + w]
        open_ = (tiles.max(axis=(1, 3)).ravel()[:n] == 0)
        shut = (tiles.min(axis=(1, 3)).ravel()[:n] == 255)
        S = np.ones((n, len(self.sun_offsets)), dtype=np.float32)
        S[shut] = 0.0
        mixed = np.nonzero(~(open_ | shut))[0]
        if len(mixed):
            samples = np.take(self._blocks(image, n, mixed), self.sun_in_block, axis=1).reshape((len(mixed),) + self.sun_offsets.shape)
            cover = samples.mean(axis=2, dtype=np.float32) / 255.0
            S[mixed] = 1.0 - cover
        return S

    def sky_coverage(self, image, n, normals, tile_mask):
        """H (n, n_sky) of the n points of one batch from its coverage image (see `render_batches`)."""
        gathered = self._block_samples(image, n)  # (n, e, s) uint8
        covered = _sample_sums(gathered) / np.float32(255.0)
        planes = bool(np.any(normals))
        if planes:
            # the samples that the shader can draw: above the horizon (in the skylight passes)
            # and in front of this receiver's plane; these depend on the normal alone, and the
            # points of a flat surface share one: once per distinct normal
            distinct, which = distinct_rows(normals.astype(np.float32))
            front = np.einsum("dk,esk->des", distinct, self.sample_dirs) > FRONT_COSINE
            valid = front & self.sample_above[None] if self.horizon else front
            no_plane = ~distinct.any(axis=1)  # no receiver plane: every sample above the horizon
            valid[no_plane] = self.sample_above[None] if self.horizon else True
        if self.supersample > 1 and planes:
            # judge each element by its drawable samples
            samples = np.maximum(valid.sum(axis=2), 1).astype(np.float32)
            samples[:, ~self.sample_above.any(axis=1)] = 1.0
            cover = np.minimum(covered / samples[which], 1.0)  # a sample on the shader's threshold may count
            if self.sample_moment is not None:
                # each drawable sample weighted by what it gives this receiver, L cos(theta) over
                # its own solid angle, not 1 / (samples): the covered part of an element at a
                # wall's foot lies low, where the cosine is small (issue: sky bias)
                weight = np.einsum("dk,esk->des", distinct, self.sample_moment)
                np.maximum(weight, 0.0, out=weight)
                weight *= valid
                weight[no_plane] = 0.0
                # only elements partly covered change, so only their samples are weighed: wholly
                # open and wholly covered ones keep exactly 0 and 1 (a closed crack stays dark)
                pb, pe = np.nonzero((cover > 0.0) & (cover < 1.0))
                w = weight[which[pb], pe]  # (m, s) float32
                total = w.sum(axis=1)
                hidden = np.einsum("ms,ms->m", gathered[pb, pe], w, dtype=np.float32) / np.float32(255.0)
                ok = total > 0.0
                cover[pb[ok], pe[ok]] = np.minimum(hidden[ok] / total[ok], 1.0)
        else:
            cover = covered / self.sky_samples
        H = 1.0 - cover
        drawn_sky = tile_mask[:, np.maximum(self.sky_slot, 0)] & (self.sky_slot >= 0)[None, :]
        H[~drawn_sky] = 1.0
        if len(self.sliver):
            H[:, self.sliver] = H[:, self.sliver_donor]
        if planes:
            self._borrow_undrawable(H, distinct, which, valid)
        return H

    def _borrow_undrawable(self, H, distinct, which, valid):
        """An element that may give a receiver light (part of it lies in front of the receiver's
        plane: `ReceivingBox.front_elements`) but none of whose samples the shader can draw
        there (its centre or its samples lie behind the plane) takes, in place, the H of the
        nearest element by direction that has a drawable sample, for the points of each
        distinct normal; with none to take from, 0 (a receiver whose every drawable sample is
        covered stays exactly dark)."""
        mine = self.sky_slot >= 0
        mine[self.sliver] = False  # (slivers of sky below the horizon have their donors)
        drawable = valid.any(axis=2) & mine[None, :]
        lit = self.box.front_elements(distinct)
        pair_d, pair_e = np.nonzero(lit & ~drawable & mine[None, :])  # (sorted by normal)
        if not len(pair_d):
            return
        # the nearest drawable element among each one's 24 nearest; failing those, among all
        # (one order per box, so that ties fall alike in every batch)
        donor, none = np.zeros(len(pair_e), np.int64), np.zeros(len(pair_e), bool)
        todo = np.arange(len(pair_e))
        for k in (24, len(self.box.direction)):
            nearest = self.box.nearest_elements(k)[pair_e[todo]]  # (m, k)
            ok = drawable[pair_d[todo][:, None], nearest]
            found = ok.any(axis=1)
            donor[todo[found]] = nearest[found, ok[found].argmax(axis=1)]
            todo = todo[~found]
            if not len(todo):
                break
        none[todo] = True
        # every (point, element) of the pairs: the points of a pair's normal, in turn
        order = np.argsort(which, kind="stable")
        starts = np.searchsorted(which[order], np.arange(len(distinct) + 1))
        per_pair = np.diff(starts)[pair_d]
        offset = np.arange(int(per_pair.sum())) - np.repeat(np.cumsum(per_pair) - per_pair, per_pair)
        point = order[np.repeat(starts[pair_d], per_pair) + offset]
        value = H[point, np.repeat(donor, per_pair)]  # (donors are drawable: none of them changes here)
        value[np.repeat(none, per_pair)] = 0.0
        H[point, np.repeat(pair_e, per_pair)] = value


def _sample_sums(samples) -> np.ndarray:
    """(..., ) float32: the sums of uint8 coverage samples (..., k) over their last axis, exactly
    (integers far below 2^24). Added slice by slice in uint16 (or int32 past 257 samples): numpy
    reduces a short last axis slowly, a few times slower for the 4 to 9 samples of an element."""
    k = samples.shape[-1]
    if k == 0:
        return np.zeros(samples.shape[:-1], np.float32)
    total = samples[..., 0].astype(np.uint16 if 255 * k < 1 << 16 else np.int32)
    for j in range(1, k):
        total += samples[..., j]
    return total.astype(np.float32)


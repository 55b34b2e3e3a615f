"""GL occlusion passes: which box elements each calculation point sees (paper
§2.1 (2), §3, Table 1 rows "occlusion test").

For every calculation point and every view volume of the receiving parallelepiped (the
faces of layer 1, layer 2 and layer 3), the eye is the (lifted) point, the volume's window is
a tile of one framebuffer, the candidate triangles are drawn and the coverage is read back:
``H_i = 1 - coverage`` of element i. Many points' tiles fill one framebuffer ("batch"); each
(point, volume) tile is one command of one ``glMultiDrawElementsIndirect`` whose
``baseInstance`` selects the tile's eye, window and receiver plane, and whose index range is
the tile's candidate list (every triangle for the conventional method). Python loops over
batches only.

Near-first coverage culling (ours, exact; `DrawRanges`): with candidate lists that give each
range a pass, a batch is drawn in passes into the same target, each later pass only with the
ranges whose boxes reach the pixels the passes before it left open.

Triangle culling (ours, exact; ``triangle_cull``): the candidate ranges of a call are not drawn
as they are. Two compute passes on the GL device test them first, all (tile, triangle) pairs
at once: ``block_cull.comp`` tests the bounding box of each aligned block of
TRIANGLE_CULL_BLOCK triangles of the index pool, ``triangle_cull.comp`` each triangle of the
blocks left, and the survivors are appended to one index list per tile, which one indirect
command per tile draws. A triangle is dropped only where it cannot produce a fragment that
the fragment shader keeps, judged as the rasteriser and the fragment shader judge: outside the
planes through the eye that bound the tile's pixel centres, or with no pixel centre within
PIXEL_CENTRE_MARGIN of its projection, or only centres in directions that the fragment shader
discards (the few centres in a small triangle's bounds are tested one by one). Where the
triangle lies is never asked: a triangle wholly behind the receiver can still cover a centre
at a rasterisation tie, the fragment extrapolated in front of the plane, and the culled draw
must give what the full draw gives. The
candidate lists of the paper's §4 hold every polygon whose node reaches a volume; on the
default view about 4% of those pairs survive, and those are the pairs that cost the rasteriser.
Each coverage channel is written with MAX blending, so that the result, real polygons and
small-node boxes apart, is a union whatever the order of the triangles. A small triangle
whose every pixel centre is surely covered or surely not (COVERAGE_WRITE_MARGIN,
COVERAGE_WRITE_SLACK) is not drawn at all: the culling pass stores its coverage into its
channel's target itself (real polygons, or small-node boxes), exactly what the rasteriser and
the fragment shader would leave.

Overlap (ours; `render_batches`): the CPU work of a batch (its candidate lists, the plans of
its passes, the open-pixel test between them) runs on worker threads while the main thread
draws the other batch in flight into its own target; the calls that wait for the device let
go of the GIL (`gl.context.DeviceCalls`). Only the order of the work changes.

Frames and units: positions are metres in the scene frame (world minus the scene origin,
see `scene.Scene.origin`), float32 on the GPU; directions are world unit vectors.

Receiver handling: the eye is the point lifted along its normal by a scale-aware offset
(`lift_offset`); fragments behind the receiver's tangent plane are discarded in the fragment
shader (they cannot hide a direction that lights the receiver); the near plane sits at a
quarter of the lift so that occluders touching the receiver are still drawn.

Horizon: in the skylight passes, fragments below the eye's horizontal plane are discarded as
well (the ground hides those directions; elements there carry no sky). An element that
straddles the horizon is judged by its coverage samples above it only; one whose samples all
lie below it (its sky part is a sliver) takes the H of the nearest element with samples above.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lumiscape.culling.draw_ranges import DrawRanges
from lumiscape.gpu.constants import (BINDINGS, BLOCK_CULL_GROUP, BOX_COVERAGE_IMAGE_UNIT, CLIP_DISTANCES, COMMAND_WORDS, COVERAGE_IMAGE_UNIT, DRAWABLE_SLACK,
                                     TRIANGLE_CULL_BLOCK, VOLUME_SLOTS)
from lumiscape.gpu.occlusion.coverage import ElementMap
from lumiscape.gpu.occlusion.layout import make_layout, memory_budget_bytes
from lumiscape.gpu.occlusion.open_pixels import PIXEL_CENTRE_MARGIN, ranges_meet_open_pixels
from lumiscape.gpu.occlusion.scheduler import run_batches
from lumiscape.gpu.occlusion.stats import PassStats
from lumiscape.gpu.occlusion.planner import TRIANGLE_CULL_PAIRS_PER_CALL, WORK_PER_CALL, plan_draw, split_by_work
from lumiscape.gpu.shaders import compute, program

#: Writing coverage in the culling pass (exact; see triangle_cull.comp): a pixel centre counts as
#: surely inside (or outside) a triangle when it lies COVERAGE_WRITE_MARGIN pixels inside (or
#: outside) an edge: the projections differ by some 1e-3 px and the rasteriser snaps by at most
#: 1/512 px, so 1/64 px leaves a factor of 3 (tests/gpu/test_occlusion.py puts edges 0.003 to 0.03
#: px from centres). A direction is surely drawable (or not) when it clears the horizon and the
#: receiver plane by COVERAGE_WRITE_SLACK of the tile's longest centre ray.
COVERAGE_WRITE_MARGIN = 1.0 / 64.0
COVERAGE_WRITE_SLACK = 1e-2
#: Batches in flight with `render_batches(overlap=True)`: one drawn while the other waits for
#: its CPU step (measured: a third adds nothing on the default view).
IN_FLIGHT = 2


@dataclass
class FirstPass:
    """What a batch's first pass draws (made on the CPU): its `DrawRanges`; keep (n,) the
    ranges with triangles; passes, the number of near-first passes; drawn (n,) the ranges of
    the first pass; culled, the triangle-tile pairs the open-pixel test left out; plan, the
    `planner.plan_draw` of the drawn ranges."""

    ranges: DrawRanges
    keep: np.ndarray
    passes: int
    drawn: np.ndarray
    culled: int
    plan: dict


class DrawGeometry:
    """What every renderer of one GL context draws from, built once per geometry: the vertex
    records (x, y, z, proxy flag; float32 scene-frame metres), the static index pool and, for
    triangle culling, each pool entry's vertex record and the bounding boxes of the pool's
    aligned blocks of TRIANGLE_CULL_BLOCK triangles. A study evaluates thousands of sun
    positions over the same scene; each makes a renderer, and `shared_geometry` hands them one
    of these instead of an upload, a read-back and a block reduction each."""

    def __init__(self, ctx, records, pool):
        self.ctx = ctx
        self.records, self.pool = records, pool
        self.vbo = ctx.buffer(records.tobytes() or b"\0" * 16)
        self.ibo = ctx.buffer(pool.tobytes() or b"\0" * 12)
        self.cull_corners = self.cull_block_boxes = None
        self.scratch_buffers = {}
        self.users = 0
        self.evicted = False

    def cull_buffers(self):
        """(corner records, block boxes) of triangle culling, made on first use."""
        if self.cull_corners is None:
            records, pool = self.records, self.pool
            # every pool entry's vertex record, gathered once: triangle_cull.comp reads its
            # triangle's corners directly instead of through the index pool (about a tenth faster
            # on llvmpipe); (a pool may hold entries no range draws, e.g. small-node boxes when
            # they are off: any vertex stands in for them, and a larger block box is still a bound)
            gathered = records[np.minimum(pool, len(records) - 1)] if len(pool) else np.zeros((1, 4), "f4")
            self.cull_corners = self.ctx.buffer(np.ascontiguousarray(gathered, dtype="f4").tobytes())
            # from the float32 positions the GL draws (exact)
            B = 3 * TRIANGLE_CULL_BLOCK
            n_blocks = -(-len(gathered) // B)
            padded = np.concatenate([gathered, np.repeat(gathered[-1:], n_blocks * B - len(gathered), axis=0)])
            corners = padded[:, :3].reshape(n_blocks, B, 3)
            boxes = np.zeros((n_blocks, 2, 4), dtype="f4")
            boxes[:, 0, :3] = corners.min(axis=1)
            boxes[:, 1, :3] = corners.max(axis=1)
            self.cull_block_boxes = self.ctx.buffer(boxes.tobytes())
        return self.cull_corners, self.cull_block_boxes

    def scratch(self, name, nbytes, dynamic=False):
        """The context's work buffer `name` of triangle culling (its culling units, their
        survivors, the kept index list), at least `nbytes` long: one for every renderer of this
        geometry, since a render makes a renderer per call and pass family, a study one per sun
        position, and each used to grow its own (at 320 x 240, 15 allocations of 473 MB in all,
        0.86 s; shared, 11 of 296 MB, 0.40 s). A renderer fills and draws it within one call on
        the context's own thread, so renderers never overlap in it. It is held while the
        context keeps the geometry (`GEOMETRIES_KEPT`), grown by a quarter more than asked when
        it must grow; a renderer that finds it replaced rebuilds its vertex arrays over it, and
        builds every new one over the current one (`OcclusionRenderer._make_cull_vao`)."""
        buffer = self.scratch_buffers.get(name)
        if buffer is None or buffer.size < nbytes:
            if buffer is not None:
                buffer.release()
            buffer = self.ctx.buffer(reserve=int(nbytes * 1.25) + 64, dynamic=dynamic)
            self.scratch_buffers[name] = buffer
        return buffer

    def leave(self):
        """A renderer is done with it: release it once it is out of the cache and unused."""
        self.users -= 1
        if self.evicted and self.users <= 0:
            self._release()

    def _release(self):
        for obj in (self.vbo, self.ibo, self.cull_corners, self.cull_block_boxes, *self.scratch_buffers.values()):
            if obj is not None:
                obj.release()
        self.scratch_buffers = {}


#: Geometries each GL context keeps (`shared_geometry`): a render's skylight and direct-light
#: passes share one; a second covers a caller that alternates two scenes.
GEOMETRIES_KEPT = 2


def shared_geometry(gl, records, pool) -> DrawGeometry:
    """The context's `DrawGeometry` of these vertex records (n, 4) float32 and index pool (m,)
    uint32, made (and the least recently used one dropped) when it has none of them. Matched
    by content (a BLAKE2 digest), so that an index rebuilt with the same boxes, or moving
    objects that moved, are found or not found as they should be."""
    import hashlib

    key = hashlib.blake2b(np.array([len(records), len(pool)], np.int64).tobytes(), digest_size=16)
    key.update(memoryview(np.ascontiguousarray(records)).cast("B"))
    key.update(memoryview(np.ascontiguousarray(pool)).cast("B"))
    key = key.digest()
    cache = gl.__dict__.setdefault("_draw_geometries", {})
    geometry = cache.pop(key, None)
    if geometry is None:
        geometry = DrawGeometry(gl.ctx, records, pool)
    cache[key] = geometry  # most recently used last
    while len(cache) > GEOMETRIES_KEPT:
        old = cache.pop(next(iter(cache)))
        old.evicted = True
        if old.users <= 0:
            old._release()
    geometry.users += 1
    return geometry


class OcclusionRenderer:
    """Draws candidate triangles into view-volume tiles and reads back the coverage.

    gl: a `GLContext`; box: a `ReceivingBox`; vertices (V, 3) scene-frame metres; triangles
    (T, 3) vertex indices; volumes: indices into box.volumes drawn by this renderer (the sky's
    volumes for the skylight pass, layer 3 for the direct-light pass). supersample: each
    element drawn as supersample x supersample pixels (H fractional). index_pool: the index list that draw ranges
    point into (default: `triangles`). triangle_cull: test every (tile, triangle) pair of the
    draw ranges on the device before drawing (module docstring). sample_weights: weigh each
    coverage sample by its own moment (`coverage.ElementMap`).
    """

    def __init__(self, gl, box, vertices, triangles, volumes, supersample=1, framebuffer_size=None,
                 near=0.0, proxy_vertices=None, max_points=None, horizon=True, index_pool=None,
                 triangle_cull=False, coverage_write=True, sample_weights=True):
        self.gl, self.ctx, self.box = gl, gl.ctx, box
        gl.make_current()
        self.near = float(near)
        self.supersample = int(supersample)
        active = list(volumes)
        self.layout = make_layout(box, active, self.supersample)
        self.slot_of_volume = {v: s for s, v in enumerate(active)}
        limit = min(int(self.ctx.info["GL_MAX_TEXTURE_SIZE"]), 4096)
        self.fb_width = int(framebuffer_size or limit)
        self.fb_width = max(self.fb_width, self.layout.block[0])
        self.blocks_per_row = self.fb_width // self.layout.block[0]
        self.max_rows = max(1, (framebuffer_size or limit) // self.layout.block[1])
        self.points_per_batch = self.blocks_per_row * self.max_rows
        # ... and by memory: the per-batch gathers hold about 12 bytes per coverage sample.
        samples = (len(box.C) + len(box.sun_cell_i)) * self.supersample ** 2
        by_memory = int(memory_budget_bytes() // max(12 * samples, 1))
        self.points_per_batch = max(1, min(self.points_per_batch, by_memory))
        if max_points:
            self.points_per_batch = max(1, min(self.points_per_batch, int(max_points)))
        self.n_triangles = int(len(triangles))

        self.horizon = bool(horizon)
        self.prog = program(self.ctx, "occlusion")  # shared: `_set_uniforms` before each batch
        proj = np.zeros((VOLUME_SLOTS, 3, 3), dtype="f4")
        for v in active:
            # GLSL mat3 is column-major: upload the transpose so that M * q gives rows . q.
            proj[self.slot_of_volume[v]] = box.volumes[v].projection().T
        self.uniforms = {"horizon": self.horizon, "projections": proj.tobytes(), "near": self.near}
        # Vertex records (x, y, z, proxy): proxy = 1 marks the bounding boxes that stand in for
        # small nodes (eq. 2); their coverage goes to a second channel so that the stats can
        # count the elements whose occlusion rests on a box alone.
        parts = [np.column_stack([np.asarray(vertices, float), np.zeros(len(vertices))])]
        if proxy_vertices is not None and len(proxy_vertices):
            parts.append(np.column_stack([np.asarray(proxy_vertices, float), np.ones(len(proxy_vertices))]))
        self.channels = 2 if len(parts) > 1 else 1
        records = np.ascontiguousarray(np.concatenate(parts), dtype="f4")
        # One static index buffer: every triangle (conventional), or the candidate selector's
        # leaf-ordered pool that the per-tile draw ranges point into (proposed).
        self.full_indices = np.ascontiguousarray(triangles, dtype="u4").ravel()
        pool = self.full_indices if index_pool is None else np.ascontiguousarray(index_pool, dtype="u4")
        self.geometry = shared_geometry(gl, records, pool)
        self.vbo, self.ibo = self.geometry.vbo, self.geometry.ibo
        self.indirect = self.ctx.buffer(reserve=4 * COMMAND_WORDS, dynamic=True)
        # Two sets of what one batch draws into (target, instance records, vertex arrays): with
        # `render_batches(overlap=True)` a batch is drawn while the one before it waits for its
        # open-pixel test on the worker thread. Every GL call names the set it draws into.
        self._targets = [_Target(self.ctx) for _ in range(IN_FLIGHT)]
        for target in self._targets:
            self._make_vao(target)
        self.elements = ElementMap(box, self.layout, self.slot_of_volume, self.supersample, self.fb_width, self.blocks_per_row,
                                   self.horizon, sample_weights)
        self.triangle_cull = bool(triangle_cull)
        self.coverage_write = bool(coverage_write) and self.triangle_cull
        if self.triangle_cull:
            self._init_triangle_cull(proj)

    def _vertex_array(self, target, index_buffer):
        """A vertex array of the scene's vertices and `target`'s instance records over
        `index_buffer`."""
        return self.ctx.vertex_array(
            self.prog, [(self.vbo, "4f", "in_position"),
                        (target.instance, "4f 4f 4f/i", "in_eye", "in_tile", "in_normal")],
            index_buffer=index_buffer, index_element_size=4)

    def _make_vao(self, target):
        """`target`'s vertex array over the static index pool."""
        if target.vao is not None:
            target.vao.release()
        target.vao = self._vertex_array(target, self.ibo)

    def _init_triangle_cull(self, projections):
        """Shaders, uniforms and buffers of triangle culling; the index pool's block boxes."""
        largest = int(self.ctx.info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE") or 1 << 27)
        self.cull_pairs_per_call = max(1 << 16, min(TRIANGLE_CULL_PAIRS_PER_CALL, largest // 12))
        self.cull_blocks_pass = compute(self.ctx, "block_cull")
        self.cull = compute(self.ctx, "triangle_cull")
        pixels = np.zeros((VOLUME_SLOTS, 2), dtype="f4")
        pixels[:len(self.layout.volumes)] = self.layout.sizes
        # direction through tile pixel coordinates (x, y): origin + x dx + y dy, per slot
        origin, dx, dy = (np.zeros((VOLUME_SLOTS, 3), dtype="f4") for _ in range(3))
        # the drawability tests' slack: DRAWABLE_SLACK of the longest ray through the tile (the
        # corners' are the longest), looser than that of each centre's own and linear in the centre
        longest = np.zeros(VOLUME_SLOTS, dtype="f4")
        for slot_index, v in enumerate(self.layout.volumes):
            vol = self.box.volumes[v]
            w, h = self.layout.sizes[slot_index]
            origin[slot_index] = vol.point(-vol.half_i, -vol.half_j)
            dx[slot_index] = (2.0 * vol.half_i / w) * vol.e_i
            dy[slot_index] = (2.0 * vol.half_j / h) * vol.e_j
            corners = vol.point(np.array([-1.0, 1.0, -1.0, 1.0]) * vol.half_i, np.array([-1.0, -1.0, 1.0, 1.0]) * vol.half_j)
            longest[slot_index] = np.linalg.norm(corners, axis=-1).max()
        loose = DRAWABLE_SLACK * longest
        common = {"projections": projections.tobytes(), "tile_pixels": pixels.tobytes(), "near": self.near,
                  "pixel_margin": PIXEL_CENTRE_MARGIN, "horizon": self.horizon, "window_origin": origin.tobytes(),
                  "window_dx": dx.tobytes(), "window_dy": dy.tobytes(),
                  "window_loose": loose.tobytes()}
        self.cull_uniforms = common  # both culling passes read these
        self.write_uniforms = {"write_coverage": self.coverage_write, "write_margin": COVERAGE_WRITE_MARGIN,
                               "window_sure": (COVERAGE_WRITE_SLACK * longest).astype("f4").tobytes()}
        self.cull_corners, self.cull_block_boxes = self.geometry.cull_buffers()
        self.cull_dispatch = self.ctx.buffer(reserve=20, dynamic=True)
        self.cull_indirect = self.ctx.buffer(reserve=4 * COMMAND_WORDS * BLOCK_CULL_GROUP, dynamic=True)
        self.cull_written = self.ctx.buffer(reserve=4)
        self._make_cull_vaos()

    @staticmethod
    def _set_uniforms(prog, values):
        """Write uniforms (bytes for arrays and matrices, else values): programs are shared."""
        for name, value in values.items():
            if isinstance(value, bytes):
                prog[name].write(value)
            else:
                prog[name].value = value

    def _make_cull_vao(self, target):
        """`target`'s vertex array over the culling pass's output index list."""
        if target.cull_vao is not None:
            target.cull_vao.release()
        # the geometry's kept list as it is now: another renderer of the context may have grown
        # (and released) the one this renderer saw last
        target.cull_kept = self.geometry.scratch("kept", 0)
        target.cull_vao = self._vertex_array(target, target.cull_kept)

    def _make_cull_vaos(self):
        for target in self._targets:
            self._make_cull_vao(target)

    def _rows(self, n_points):
        return -(-int(n_points) // self.blocks_per_row)

    def _framebuffer(self, target, height):
        """`target`'s framebuffer, at least `height` rows tall: sized to the batch (a few rows
        for a small pass), grown when a batch needs more; tiles map into it by its current
        height."""
        if target.fbo is None or target.height < height:
            if target.fbo is not None:
                target.fbo.release()
                for tex in target.textures:
                    tex.release()
            # one single-channel target per coverage channel (real polygons, small-node boxes):
            # the culling pass then writes real coverage without reading what the boxes left
            target.textures = [self.ctx.texture((self.fb_width, height), 1, dtype="f1") for _ in range(self.channels)]
            target.fbo = self.ctx.framebuffer(color_attachments=target.textures)
            target.height = height
        return target.fbo

    def render(self, eyes, normals, tile_mask, draw_lists=None):
        """Occlusion of every point's view volumes, all batches; see `render_batches`.

        Returns (H (P, n_sky) float32, sun_visible (P, n_sun) float32, `PassStats`).
        """
        P = len(eyes)
        H = np.ones((P, len(self.box.C)), dtype=np.float32)
        S = np.ones((P, len(self.box.sun_cell_i)), dtype=np.float32)
        stats = PassStats()
        for part, h, s in self.render_batches(eyes, normals, tile_mask, draw_lists, stats=stats):
            H[part], S[part] = h, s
        return H, S, stats

    def render_batches(self, eyes, normals, tile_mask, draw_lists=None, overlap=True, stats=None):
        """Yield (slice, H, sun_visible) per batch of points that fills one framebuffer.

        eyes (P, 3) scene-frame metres (already lifted); normals (P, 3) world unit normals
        (zeros: no receiver plane); tile_mask (P, n_slots) bool: which (point, volume slot)
        tiles to draw (the others read as unoccluded).
        draw_lists: None (every triangle in every tile: the conventional method) or a callable
        ``(point_indices, volumes) -> DrawRanges`` (or a tuple (tile, first, count)): draw
        commands as ranges of the index pool given at construction, each for tile ``tile`` (an
        index into the arguments); a tile may have several ranges or none.
        overlap: keep the GL device busy while the CPU works. The next batch's lists are made
        on one worker thread, and the CPU steps between a batch's passes (draw plans,
        open-pixel tests) run on another while the main thread draws the other batch in flight
        (two at most). The device calls let go of the GIL (`gl.context.DeviceCalls`), and
        draw_lists must not touch the GL context. Changes no number, only the order of work.
        stats: a `PassStats` that the batches' counts are added to as they finish (the caller's;
        None: none kept).
        H (b, n_sky): 1 - coverage of every sky element (1 for elements this renderer does not
        draw); sun_visible (b, n_sun): the same for layer-3 elements inside the disc.
        """
        self.gl.make_current()
        eyes = np.asarray(eyes, dtype=np.float64)
        normals = np.asarray(normals, dtype=np.float64)
        stats = stats if stats is not None else PassStats()
        starts = list(range(0, len(eyes), self.points_per_batch))
        volumes = np.asarray(self.layout.volumes)

        def lists(start):
            # the batch's tiles in the order of `instance_records` (np.nonzero of its mask), its
            # lists and the plan of its first pass
            part = slice(start, start + self.points_per_batch)
            pi, slot = np.nonzero(tile_mask[part])
            t0 = time.perf_counter()
            ranges = draw_lists(start + pi, volumes[slot])
            spent = time.perf_counter() - t0  # the lists alone (the plan is occlusion work)
            ranges = ranges if isinstance(ranges, DrawRanges) else DrawRanges(*ranges)
            return self._first_pass(ranges, pi, slot, eyes[part], normals[part]), spent

        def batch(index, lists_future, step):
            part = slice(starts[index], min(len(eyes), starts[index] + self.points_per_batch))
            return self._batch_steps(self._targets[index % IN_FLIGHT], eyes[part], normals[part], tile_mask[part],
                                     lists_future, step)

        batches = run_batches(len(starts), batch, (lambda index: lists(starts[index])) if draw_lists is not None else None,
                              in_flight=IN_FLIGHT, overlap=overlap, stats=stats)
        try:
            for index, (h, s_, batch_counts) in batches:
                stats.add({**batch_counts, "batches": 1})
                yield slice(starts[index], min(len(eyes), starts[index] + self.points_per_batch)), h, s_
        finally:
            batches.close()  # its worker threads end here, also when the caller stops early
            if self.channels == 2:
                self.ctx.blend_equation = self.ctx.FUNC_ADD
                self.ctx.disable(self.ctx.BLEND)

    def _begin_gl(self, target):
        """Bind `target`'s framebuffer and set the GL state of an occlusion draw into it."""
        fbo = target.fbo
        fbo.use()
        fbo.viewport = (0, 0, self.fb_width, target.height)
        self.ctx.disable(self.ctx.DEPTH_TEST | self.ctx.CULL_FACE | self.ctx.BLEND)
        if self.channels == 2:
            # each channel the union of its own polygons (real, small-node boxes), whatever the
            # draw order: the proxy-only count in the stats must not depend on it
            self.ctx.enable(self.ctx.BLEND)
            self.ctx.blend_equation = self.ctx.MAX
        self.gl.enable_clip_distances(CLIP_DISTANCES)
        self._set_uniforms(self.prog, self.uniforms)
        return fbo

    def _batch_steps(self, target, eyes, normals, tile_mask, lists, step):
        """One batch as a generator (see `render_batches`): the GL work runs here, on the main
        thread; each CPU step is handed out as a Future (``step(fn, *args)``), which the
        generator yields and whose result it is sent back. lists: the Future of the batch's
        first-pass work (`_first_pass`), or None for every triangle in every tile. Returns
        (H, S, stats)."""
        lay, n = self.layout, len(eyes)
        stats = {"triangle_culled_triangle_tiles": 0, "block_culled_triangle_tiles": 0, "written_triangle_tiles": 0}
        pi, slot, records = self.instance_records(target, eyes, normals, tile_mask)
        height = self._rows(n) * lay.block[1]
        if lists is None:
            ranges = DrawRanges(np.arange(len(pi)), np.zeros(len(pi), dtype=np.int64),
                                np.full(len(pi), len(self.full_indices), dtype=np.int64))
            first = self._first_pass(ranges, pi, slot, eyes, normals)
        else:
            first = yield lists
        ranges, culled = first.ranges, first.culled
        fbo = self._begin_gl(target)
        fbo.clear(0.0, 0.0, 0.0, 0.0, viewport=(0, 0, self.fb_width, height))  # only the rows this batch reads
        work = self._draw_plan(target, records, first.plan, stats)
        n_commands = int(first.drawn.sum())
        for band in range(1, first.passes):
            far = np.nonzero(first.keep & (ranges.band == band))[0]
            if not len(far):
                continue
            image = self._read(fbo, height)[0]
            later, plan = yield step(self._later_pass, image, ranges, far, pi, slot, eyes, normals)
            culled += int((ranges.count[far[~later[far]]] // 3).sum())
            fbo = self._begin_gl(target)
            work += self._draw_plan(target, None, plan, stats)  # into the same target: coverage is a union
            n_commands += int(later.sum())
        image, only = self._read(fbo, height)
        # (here, not on the worker: it is short, and the batch's target is free once it is done)
        H, S, proxy_only = self.elements.batch_result(image, only, n, normals, tile_mask)
        stats.update({"tiles": int(len(pi)), "commands": n_commands, "triangle_tiles": int(work),
                      "proxy_only_elements": proxy_only, "coverage_culled_triangle_tiles": culled})
        return H, S, stats

    def _first_pass(self, ranges, pi, slot, eyes, normals) -> "FirstPass":
        """CPU work before a batch's first pass (no GL): which ranges it draws and its plan."""
        keep = ranges.count > 0
        passes = int(ranges.band[keep].max()) + 1 if ranges.band is not None and keep.any() else 1
        first_pass = keep & (ranges.band == 0) if passes > 1 else keep.copy()
        culled = 0
        if ranges.box is not None and not self.triangle_cull:
            # boxes given: drop the ranges that cannot reach a drawable pixel (triangle culling
            # does this and more on the device)
            cand = np.nonzero(first_pass)[0]
            meets = ranges_meet_open_pixels(self.elements, self.near, None, ranges, cand, pi, slot, eyes, normals)
            culled += int((ranges.count[cand[~meets]] // 3).sum())
            first_pass[cand[~meets]] = False
        return FirstPass(ranges, keep, passes, first_pass, culled, self._plan_draw(ranges, first_pass))

    def _later_pass(self, image, ranges, far, pi, slot, eyes, normals):
        """CPU work before a later pass (no GL): (which ranges it draws, its plan)."""
        meets = ranges_meet_open_pixels(self.elements, self.near, image, ranges, far, pi, slot, eyes, normals)
        later = np.zeros(len(ranges.count), bool)
        later[far[meets]] = True
        return later, self._plan_draw(ranges, later)

    def _plan_draw(self, ranges, which):
        """`planner.plan_draw` with this renderer's culling call size (None: no culling)."""
        return plan_draw(ranges, which, self.cull_pairs_per_call if self.triangle_cull else None)

    def _draw_plan(self, target, records, plan, stats) -> int:
        """Upload `records` (unless None) into `target` and the plan's commands, and draw them
        into `target`; returns the triangle-tile pairs drawn."""
        if self.triangle_cull:
            self._upload(target, records, None)
            return self._draw_culled(target, plan, stats)
        commands, work = plan["commands"], plan["work"]
        self._upload(target, records, commands)
        bounds = split_by_work(work, WORK_PER_CALL)
        for a, b in zip(bounds[:-1], bounds[1:]):
            self.gl.device.draw_indirect(target.vao, self.indirect, int(b - a), int(a))
        return int(work.sum())

    def _draw_culled(self, target, plan, stats) -> int:
        """Draw a plan's calls through triangle culling (block_cull.comp, then
        triangle_cull.comp); returns the triangle-tile pairs drawn (the culled and the written
        ones go to `stats`)."""
        drawn = written = 0
        for units, indirect, total in plan["calls"]:
            _ensure(self, ("cull_indirect", indirect), ("cull_dispatch", np.array([0, 1, 1, 0, 0], dtype="u4")))
            # the context's work buffers (`DrawGeometry.scratch`), asked for each call: another
            # renderer of the context may have grown them since this one's last call
            unit_buffer = self.geometry.scratch("units", units.nbytes, dynamic=True)
            unit_buffer.write(units.tobytes())
            survivors = self.geometry.scratch("survivors", units.nbytes)
            kept = self.geometry.scratch("kept", 12 * total)
            if target.cull_kept is not kept:
                self._make_cull_vao(target)
            self.cull_written.write(np.zeros(1, dtype="u4").tobytes())
            # the bindings the two culling shaders declare (constants.BINDINGS)
            for name, buf in (("POOL", self.ibo), ("RECORDS", target.instance), ("UNITS", unit_buffer),
                              ("INDIRECT", self.cull_indirect), ("KEPT", kept), ("SURVIVORS", survivors),
                              ("DISPATCH", self.cull_dispatch), ("BLOCKS", self.cull_block_boxes),
                              ("WRITTEN", self.cull_written), ("CORNERS", self.cull_corners)):
                buf.bind_to_storage_buffer(BINDINGS[name])
            target.textures[0].bind_to_image(COVERAGE_IMAGE_UNIT, read=False, write=True)
            # (with one channel there are no boxes, and nothing is stored through this unit)
            target.textures[-1].bind_to_image(BOX_COVERAGE_IMAGE_UNIT, read=False, write=True)
            self._set_uniforms(self.cull_blocks_pass, {**self.cull_uniforms, "n_units": len(units)})
            self._set_uniforms(self.cull, {**self.cull_uniforms, **self.write_uniforms,
                                           "target_size": (float(self.fb_width), float(target.height))})
            device = self.gl.device  # (no GIL held while the device works: see `render_batches`)
            device.dispatch(self.cull_blocks_pass, -(-len(units) // BLOCK_CULL_GROUP))
            device.barrier()
            device.dispatch_indirect(self.cull, self.cull_dispatch)
            device.barrier()
            device.draw_indirect(target.cull_vao, self.cull_indirect, len(indirect))
            device.finish()  # before the reads below, which would wait holding the GIL
            kept = np.frombuffer(self.cull_indirect.read(4 * COMMAND_WORDS * len(indirect)), dtype="u4").reshape(-1, COMMAND_WORDS)[:, 0]
            drawn += int(kept.sum()) // 3
            written += int(np.frombuffer(self.cull_written.read(4), dtype="u4")[0])
            stats["block_culled_triangle_tiles"] += total - int(np.frombuffer(self.cull_dispatch.read(20), dtype="u4")[4])
        stats["triangle_culled_triangle_tiles"] += int(plan["work"].sum()) - drawn - written
        stats["written_triangle_tiles"] += written
        return drawn

    def _read(self, fbo, height):
        """(coverage (pixels,) uint8, proxy-only mask or None) of the batch's rows."""
        self.gl.device.finish()  # wait here, without the GIL, not in the read
        def channel(attachment):
            raw = fbo.read(viewport=(0, 0, self.fb_width, height), components=1, attachment=attachment, dtype="f1")
            return np.frombuffer(raw, dtype=np.uint8)

        real = channel(0)
        if self.channels == 2:
            boxes = channel(1)
            return np.maximum(real, boxes), (boxes > 0) & (real == 0)
        return real, None

    def instance_records(self, target, eyes, normals, tile_mask):
        """(point index, volume slot, records (n, 12) float32) of the tiles of one batch drawn
        into `target` (its framebuffer grown to the batch first: NDC follows its height).

        A record holds the eye (scene frame) and the volume slot, the tile's centre and half
        size in the framebuffer's NDC, and the receiver normal.
        """
        lay = self.layout
        self._framebuffer(target, self._rows(len(eyes)) * lay.block[1])
        pi, slot = np.nonzero(tile_mask)
        tile_x, tile_y = self.elements.tile_origins(pi, slot)
        fb_width, fb_height = float(self.fb_width), float(target.height)
        records = np.zeros((len(pi), 12), dtype="f4")
        records[:, 0:3] = eyes[pi]
        records[:, 3] = slot
        records[:, 4] = (tile_x + lay.sizes[slot, 0] / 2.0) / fb_width * 2.0 - 1.0
        records[:, 5] = (tile_y + lay.sizes[slot, 1] / 2.0) / fb_height * 2.0 - 1.0
        records[:, 6] = lay.sizes[slot, 0] / fb_width
        records[:, 7] = lay.sizes[slot, 1] / fb_height
        records[:, 8:11] = normals[pi]
        return pi, slot, records

    def _upload(self, target, records, commands):
        """Write a batch's instance records into `target` (its vertex arrays rebuilt when the
        buffer grows) and its draw commands (unless None)."""
        if records is not None and _ensure(target, ("instance", records)):
            self._make_vao(target)
            if target.cull_vao is not None:
                self._make_cull_vao(target)
        if commands is not None:
            _ensure(self, ("indirect", commands))

    def release(self):
        for target in self._targets:
            target.release()
        self.indirect.release()
        if self.triangle_cull:
            for obj in (self.cull_dispatch, self.cull_indirect, self.cull_written):  # (the rest: the geometry's)
                obj.release()
        if self.geometry is not None:  # once, however often release is called
            self.geometry.leave()
            self.geometry = None


def _grow(owner, name, nbytes, dynamic=True) -> bool:
    """Make buffer attribute `name` of `owner` (a renderer or a `_Target`) hold at least
    `nbytes` (a quarter more when it must grow: calls vary); True if it was replaced (vertex
    arrays that use it must be rebuilt)."""
    old = getattr(owner, name)
    if nbytes <= old.size:
        return False
    ctx = old.ctx
    old.release()
    setattr(owner, name, ctx.buffer(reserve=int(nbytes * 1.25) + 64, dynamic=dynamic))
    return True


def _ensure(owner, *named) -> bool:
    """Write each (buffer attribute name of `owner`, array), growing the buffer when it is too
    small; True if any buffer was replaced."""
    grown = False
    for name, array in named:
        data = array.tobytes()
        grown |= _grow(owner, name, len(data))
        if data:
            getattr(owner, name).write(data)
    return grown


class _Target:
    """What one batch in flight draws into: the coverage targets (one single-channel texture
    per channel, `height` rows), its instance records and the vertex arrays that read them.
    The renderer owns it and passes it to every call that draws."""

    def __init__(self, ctx):
        self.fbo, self.textures, self.height = None, [], 0
        self.instance = ctx.buffer(reserve=16 * 12, dynamic=True)
        self.vao = self.cull_vao = None
        self.cull_kept = None  # the kept index list that cull_vao reads

    def release(self):
        for obj in (self.vao, self.cull_vao, self.instance, self.fbo, *self.textures):
            if obj is not None:
                obj.release()



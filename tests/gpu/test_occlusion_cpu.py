"""The occlusion passes' CPU parts, without a GL context (issue: redesign): the draw planner,
the coverage reducer and the open-pixel test, each against what it must give by construction."""
import numpy as np
import pytest

from lumiscape.box.parallelepiped import BoxSettings, build_box
from lumiscape.culling.draw_ranges import DrawRanges
from lumiscape.sky.sun import SunPosition
from lumiscape.gpu.constants import COMMAND_WORDS, TRIANGLE_CULL_BLOCK
from lumiscape.gpu.occlusion.coverage import ElementMap
from lumiscape.gpu.occlusion.layout import make_layout
from lumiscape.gpu.occlusion.open_pixels import ranges_meet_open_pixels
from lumiscape.gpu.occlusion.planner import plan_draw, split_by_work


def test_split_by_work_keeps_every_call_near_the_limit():
    work = np.array([5, 5, 5, 20, 1, 1, 1, 30])
    bounds = split_by_work(work, 10)
    assert bounds[0] == 0 and bounds[-1] == len(work) and np.all(np.diff(bounds) > 0)
    sums = [work[a:b].sum() for a, b in zip(bounds[:-1], bounds[1:])]
    assert sum(sums) == work.sum()
    # a call stays under the limit but for its last command (the one that crosses it)
    assert all(s - work[b - 1] < 10 for s, b in zip(sums, bounds[1:]))
    assert split_by_work(np.zeros(0, int), 10).tolist() == [0]


def test_culled_plan_cuts_ranges_at_block_boundaries_and_covers_each_triangle_once():
    B = TRIANGLE_CULL_BLOCK
    rng = np.random.default_rng(3)
    first_tri = rng.integers(0, 10 * B, 40)
    count_tri = rng.integers(0, 3 * B, 40)
    ranges = DrawRanges(rng.integers(0, 7, 40), 3 * first_tri, 3 * count_tri)
    which = count_tri % 5 != 0
    plan = plan_draw(ranges, which, cull_pairs_per_call=200)
    commands = plan["commands"]
    assert commands.shape == (which.sum(), COMMAND_WORDS)
    assert np.array_equal(commands[:, 0], 3 * count_tri[which]) and np.array_equal(commands[:, 4], ranges.tile[which])
    covered = {}
    for units, indirect, total in plan["calls"]:
        start, tile, command, n = (units[:, i].astype(np.int64) for i in range(4))
        assert np.all(n >= 1) and np.all(n <= B)
        assert np.all((start // 3) // B == (start // 3 + n - 1) // B)  # inside one aligned block
        assert total == n.sum()
        # one indirect command per tile of the call, their slices of the output list back to back
        assert np.array_equal(np.sort(indirect[:, 4]), np.unique(tile)) and indirect[0, 2] == 0
        for s, t, c in zip(start // 3, tile, n):
            for tri in range(s, s + c):
                covered[(t, tri)] = covered.get((t, tri), 0) + 1
    expected = {}
    for f, c, t in zip(first_tri[which], count_tri[which], ranges.tile[which]):
        for tri in range(f, f + c):
            expected[(t, tri)] = expected.get((t, tri), 0) + 1
    assert covered == expected
    assert plan_draw(ranges, which)["calls"] is None  # without culling: plain commands


@pytest.fixture(scope="module")
def box():
    def uniform(directions):  # a uniform sky, 0 below the horizon
        return np.where((np.asarray(directions)[:, 2] > 0)[:, None], 1.0, 0.0) * np.ones(3)

    return build_box(BoxSettings(N1=5, Nc=1, N2=3, N3=3), SunPosition(50.0, 150.0), uniform)


def _elements(box, k=2, horizon=True):
    volumes = box.sky_volumes
    layout = make_layout(box, volumes, k)
    fb_width = 4 * layout.block[0]
    return ElementMap(box, layout, {v: s for s, v in enumerate(volumes)}, k, fb_width, 4, horizon), layout


def test_reducer_reads_each_element_from_its_own_samples(box):
    """Cover exactly the samples of some elements in one point's block (and nothing of
    another point's): H is 0 there, 1 elsewhere; a half-covered element reads 1/2."""
    elements, layout = _elements(box, k=2, horizon=False)
    n = 2
    image = np.zeros(layout.block[1] * elements.fb_width, np.uint8)
    hidden = np.nonzero(elements.sky_slot >= 0)[0][::3]
    image[elements.sky_offsets[hidden].ravel()] = 255
    half = np.nonzero(elements.sky_slot >= 0)[0][1]
    image[elements.sky_offsets[half, :2]] = 255
    mask = np.ones((n, len(layout.volumes)), bool)
    H, S, _ = elements.batch_result(image, None, n, np.zeros((n, 3)), mask)
    drawn = elements.sky_slot >= 0
    expected = np.ones(drawn.shape)
    expected[hidden] = 0.0
    expected[half] = 0.5
    assert np.allclose(H[0], expected) and np.all(H[1] == 1.0)  # point 1's block is the next one
    mask[0] = False  # tiles not drawn read as open
    assert np.all(elements.batch_result(image, None, n, np.zeros((n, 3)), mask)[0] == 1.0)


def test_open_pixel_test_drops_boxes_outside_the_open_pixels_only(box):
    """One tile of a skylight volume with its left half covered: a box in front of the right
    half may still cover an open pixel; one whose every direction falls in the left half may not;
    with nothing covered, both may."""
    elements, layout = _elements(box, k=1, horizon=False)
    slot = 0
    vol = box.volumes[layout.volumes[slot]]
    w, h = layout.sizes[slot]
    image = np.zeros(layout.block[1] * elements.fb_width, np.uint8)
    x0, y0 = layout.offsets[slot]
    for j in range(h):
        image[(y0 + j) * elements.fb_width + x0: (y0 + j) * elements.fb_width + x0 + w // 2] = 255

    def box_at(u):  # a small box 50 m out through window coordinate (u, 0), u in [-1, 1]
        c = 50.0 * vol.point(u * vol.half_i, 0.0) / np.linalg.norm(vol.point(u * vol.half_i, 0.0))
        return c - 0.2, c + 0.2

    lo, hi = zip(box_at(-0.8), box_at(0.8))
    ranges = DrawRanges(np.zeros(2, int), np.zeros(2, int), np.full(2, 3), band=np.ones(2, int),
                        box=np.arange(2), box_lo=np.array(lo), box_hi=np.array(hi))
    args = (ranges, np.arange(2), np.array([0]), np.array([slot]), np.zeros((1, 3)), np.zeros((1, 3)))
    assert ranges_meet_open_pixels(elements, 0.01, image, *args).tolist() == [False, True]
    assert ranges_meet_open_pixels(elements, 0.01, np.zeros_like(image), *args).tolist() == [True, True]


@pytest.mark.parametrize("overlap", [False, True])
def test_scheduler_runs_batches_in_order_with_lists_ahead(overlap):
    """Batches of fake CPU steps: results come out in batch order, each batch sees its own
    lists and its steps' results, at most `in_flight` batches are open at once, and the time
    fields are filled; an error in a step reaches the caller."""
    import threading
    from types import SimpleNamespace

    from lumiscape.gpu.occlusion.scheduler import run_batches

    open_now, most = [0], [0]
    lock = threading.Lock()

    def make_lists(k):
        return f"lists {k}", 0.001

    def make_batch(k, lists_future, step):
        with lock:
            open_now[0] += 1
            most[0] = max(most[0], open_now[0])
        lists = yield lists_future
        doubled = yield step(lambda x: 2 * x, k)
        tripled = yield step(lambda x: 3 * x, k)
        with lock:
            open_now[0] -= 1
        return lists, doubled + tripled

    stats = SimpleNamespace(lists_s=0.0, lists_waited_s=0.0, steps_waited_s=0.0)
    out = list(run_batches(7, make_batch, make_lists, in_flight=2, overlap=overlap, stats=stats))
    assert [k for k, _ in out] == list(range(7))
    assert [r for _, r in out] == [(f"lists {k}", 5 * k) for k in range(7)]
    assert most[0] <= (2 if overlap else 1) and stats.lists_s == pytest.approx(0.007)

    def failing(k, lists_future, step):
        yield step(lambda: 1 / 0)
        return k

    with pytest.raises(ZeroDivisionError):
        list(run_batches(3, failing, None, overlap=overlap))


@pytest.mark.parametrize("k", [0, 1, 4, 9, 258])
def test_coverage_sample_sums_are_exact_for_any_sample_count(k):
    from lumiscape.gpu.occlusion.coverage import _sample_sums

    rng = np.random.default_rng(k)
    samples = rng.choice(np.array([0, 1, 128, 254, 255], np.uint8), size=(7, 5, k))
    samples[0] = 255  # every sample covered: the largest sum (past uint16 at k = 258)
    sums = _sample_sums(samples)
    assert sums.dtype == np.float32 and sums.shape == (7, 5)
    assert np.array_equal(sums, samples.astype(np.int64).sum(axis=2).astype(np.float32))

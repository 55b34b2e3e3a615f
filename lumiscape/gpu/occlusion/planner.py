"""Draw plans of the occlusion passes, made on the CPU (no GL): indirect commands, and for
triangle culling the unit tables of each call."""
from __future__ import annotations

import numpy as np

from lumiscape.gpu.constants import COMMAND_WORDS, TRIANGLE_CULL_BLOCK

#: Triangle-tile pairs per indirect draw call: keeps calls short (progress, watchdogs).
WORK_PER_CALL = 40_000_000
#: Triangle-tile pairs per culled draw call, each unit (see `OcclusionRenderer`) counting 8 more:
#: bounds the output index list (12 bytes a pair, 92 MiB; llvmpipe's shader storage blocks hold
#: 128 MiB, and a device with less gets fewer) and the second level's dispatch (at most 1M units,
#: 16 a work group: 62,500 groups, under GL's 65,535). 8M measured a few % faster than 4M.
TRIANGLE_CULL_PAIRS_PER_CALL = 8_000_000
TRIANGLE_CULL_UNIT_WEIGHT = 8


def plan_draw(ranges, which, cull_pairs_per_call=None) -> dict:
    """What drawing ranges `which` (bool over `ranges`, a `culling.DrawRanges`) takes: the
    indirect commands (COMMAND_WORDS each), each range's triangle count (`work`) and, with
    triangle culling (`cull_pairs_per_call` given), the calls' unit tables."""
    commands = np.zeros((int(which.sum()), COMMAND_WORDS), dtype="u4")
    commands[:, 0] = ranges.count[which]
    commands[:, 1] = 1
    commands[:, 2] = ranges.first[which]
    commands[:, 4] = ranges.tile[which]
    work = commands[:, 0].astype(np.int64) // 3
    return {"commands": commands, "work": work,
            "calls": plan_culled_calls(commands, work, cull_pairs_per_call) if cull_pairs_per_call else None}


def plan_culled_calls(commands, work, cull_pairs_per_call) -> list:
    """The calls of a culled draw: per call its unit table (a range's triangles cut at the
    pool's block boundaries: (first index, tile, command, count) uint32), one indirect command
    per tile, and its triangle-tile pairs; calls hold at most `cull_pairs_per_call` pairs, each
    unit counting TRIANGLE_CULL_UNIT_WEIGHT more."""
    B = TRIANGLE_CULL_BLOCK
    first_tri = commands[:, 2].astype(np.int64) // 3
    n_units = np.where(work > 0, (first_tri + work - 1) // B - first_tri // B + 1, 0)
    calls = []
    # calls of at most TRIANGLE_CULL_PAIRS_PER_CALL pairs and an eighth as many units
    bounds = split_by_work(work + TRIANGLE_CULL_UNIT_WEIGHT * n_units, cull_pairs_per_call)
    for a, b in zip(bounds[:-1], bounds[1:]):
        w = work[a:b]
        total = int(w.sum())
        if total == 0:
            continue
        # one draw command per tile: the kept triangles of all its ranges share one slice of
        # the output list (coverage is a union; llvmpipe pays about 1 us a command)
        tiles, which_tile = np.unique(commands[a:b, 4], return_inverse=True)
        per_tile = np.bincount(which_tile, weights=w, minlength=len(tiles)).astype(np.int64)
        indirect = np.zeros((len(tiles), COMMAND_WORDS), dtype="u4")
        indirect[:, 1] = 1
        indirect[1:, 2] = 3 * np.cumsum(per_tile[:-1])
        indirect[:, 4] = tiles
        nu = n_units[a:b]
        command = np.repeat(np.arange(len(w)), nu)
        nth = np.arange(int(nu.sum())) - np.repeat(np.cumsum(nu) - nu, nu)  # unit's place in its command
        head = first_tri[a:b][command]
        start = np.maximum(head, (head // B + nth) * B)
        stop = np.minimum(head + w[command], (head // B + nth + 1) * B)
        units = np.empty((len(command), 4), dtype="u4")
        units[:, 0] = 3 * start
        units[:, 1] = commands[a:b, 4][command]
        units[:, 2] = which_tile[command]
        units[:, 3] = stop - start
        calls.append((units, indirect, total))
    return calls


def split_by_work(work, limit):
    """Command boundaries so that each call draws about `limit` triangle-tiles at most."""
    if len(work) == 0:
        return np.array([0])
    cum = np.cumsum(work)
    cuts = np.searchsorted(cum, np.arange(limit, cum[-1], limit), side="left") + 1
    return np.unique(np.concatenate([[0], cuts, [len(work)]]))

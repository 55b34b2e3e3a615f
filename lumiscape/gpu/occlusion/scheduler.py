"""The batch scheduler of the occlusion passes (no GL): batches as generators of CPU steps,
run in order with the next batch's lists made ahead and up to `in_flight` batches open.

A batch is a generator that yields Futures (of its candidate lists, or of CPU steps handed out
with ``step(fn, *args)``), is sent each Future's result back, and returns its result. With
`overlap`, the lists run on one worker thread and the steps on another, while the calling
thread resumes whichever open batch can go on (the GL work of a batch runs in its generator,
on the calling thread); without, everything runs in line. Results come out in batch order.
"""
from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor


def run_batches(n_batches, make_batch, make_lists=None, in_flight=2, overlap=True, stats=None):
    """Yield (index, result) for index = 0 .. n_batches - 1, in order.

    make_batch(index, lists_future or None, step) -> the batch's generator (see the module
    docstring); make_lists(index) -> (value, seconds it took), or None for batches without lists.
    stats (optional): an object with float fields lists_s (seconds making lists),
    lists_waited_s (of them, the seconds a batch waited for) and steps_waited_s (seconds the
    calling thread waited for other steps), which are added to.
    """
    # one batch has nothing to overlap with: threads would only cost their start (about a
    # millisecond each, many times over in the small calls of a refinement or a sun path)
    workers = ([ThreadPoolExecutor(1, thread_name_prefix=f"lumiscape-{name}") for name in ("lists", "steps")]
               if overlap and n_batches > 1 else [])

    def run(worker, fn, *args):
        if workers:
            return workers[worker].submit(fn, *args)
        done = Future()
        done.set_result(fn(*args))
        return done

    def step(fn, *args):  # a CPU step of a batch, for the steps worker
        return run(1, fn, *args)

    listing = {}  # batch -> future of its lists
    list_futures = set()  # (their results carry the time they took)
    active = []  # batches open, oldest first: [index, generator, awaited future or None]
    finished = {}
    admitted = emitted = 0
    try:
        while emitted < n_batches:
            while len(active) < (in_flight if workers else 1) and admitted < n_batches:
                index = admitted
                if make_lists is not None:
                    for j in (index, index + 1) if workers else (index,):  # and the next one's, ahead
                        if j < n_batches and j not in listing:
                            listing[j] = run(0, make_lists, j)
                            list_futures.add(listing[j])
                active.append([index, make_batch(index, listing.pop(index) if make_lists is not None else None, step), None])
                admitted += 1
            # resume the oldest batch that can go on; if none can, wait for the oldest
            entry = next((e for e in active if e[2] is None or e[2].done()), active[0])
            index, steps, awaited = entry
            t0 = time.perf_counter()
            value = awaited.result() if awaited is not None else None
            if awaited in list_futures:
                list_futures.discard(awaited)
                value, spent = value
                if stats is not None:
                    # made on the worker, they cost the batch only the wait (at most the lists'
                    # own time: the rest of it was the plan); made here, all of it
                    stats.lists_waited_s += min(time.perf_counter() - t0, spent) if workers else spent
                    stats.lists_s += spent
            elif awaited is not None and stats is not None:
                stats.steps_waited_s += time.perf_counter() - t0
            try:
                entry[2] = steps.send(value) if awaited is not None else next(steps)
            except StopIteration as done:
                active.remove(entry)
                finished[index] = done.value
            while emitted in finished:
                yield emitted, finished.pop(emitted)
                emitted += 1
    finally:
        for worker in workers:
            worker.shutdown(wait=True, cancel_futures=True)

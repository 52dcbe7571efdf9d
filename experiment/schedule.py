"""Counterbalanced schedules: which observer rates which scale, from which viewpoints, in which order.

A schedule is a CSV file with one row per observer and session; the file, its writer and its
reader are :mod:`experiment.formats.schedule`. How it is balanced:

- **Scales.** Observer i (in id order) gets scale ``i mod n_scales``, so the scales' group sizes
  differ by at most one.
- **Viewpoint orders.** The k! orders of the k viewpoints fall into (k − 1)! blocks of k cyclic
  rotations; each block is a Latin square (every viewpoint once in every session position). Within a
  scale, observers take the orders block after block, so every viewpoint appears equally often in
  every position after each complete block and at most one time more or less in between, and all k!
  orders are used equally when the group size is a multiple of k!. For three viewpoints the two blocks
  together are a Williams design (first-order carry-over balanced).
- **Labels.** Without counterbalancing the first pole is on the left. With it, alternate observers of
  each scale see the poles swapped.
- **Seeds.** Every session gets its own seed (distinct across the schedule); it fixes the trial order
  and the walkers' start phases, so a session can be resumed or reproduced.

The schedule's own seed fixes which viewpoint plays which role in the blocks and the order of blocks
and rotations, per scale: the same seed and arguments give the same schedule.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence

import numpy as np

from stimuli.checks import check_number

from .formats.labels import Scale, check_bids_label
from .formats.schedule import MAX_SEED, ScheduleRow

logger = logging.getLogger(__name__)


MAX_OBSERVERS = 100_000
"""The most observers a schedule is made for (a hundred thousand take a few seconds)."""


def observer_ids(n: int) -> list[str]:
    """Default observer ids: ``01, 02, …`` zero-padded to the width of ``n`` (at least two)."""
    width = max(2, len(str(n)))
    return [f"{i + 1:0{width}d}" for i in range(n)]


def viewpoint_orders(viewpoints: Sequence[int]) -> list[list[tuple[int, ...]]]:
    """All orders of the viewpoints, grouped into blocks of cyclic rotations (Latin squares).

    Returns
    -------
    list of blocks; each block is a list of k orders (tuples), the k rotations of one order.
    """
    first, rest = viewpoints[0], list(viewpoints[1:])
    blocks = []
    for tail in itertools.permutations(rest):
        base = (first, *tail)
        blocks.append([base[r:] + base[:r] for r in range(len(base))])
    return blocks


def make_schedule(n_observers: int, scales: Sequence[Scale], viewpoints: Sequence[int] = (0, 30, 90),
                  *, seed: int = 0, counterbalance_labels: bool = False,
                  observers: Sequence[str] | None = None) -> list[ScheduleRow]:
    """Make a counterbalanced schedule (see the module docstring).

    Parameters
    ----------
    n_observers : int
        Number of observers, 1 … :data:`MAX_OBSERVERS`.
    scales : sequence of Scale
        The scales observers are split between.
    viewpoints : sequence of int
        Azimuths in degrees, one session each.
    seed : int
        Seed of the schedule's random choices.
    counterbalance_labels : bool
        Alternate which pole is on the left within each scale.
    observers : sequence of str, optional
        Observer ids (BIDS labels); by default :func:`observer_ids`.

    Returns
    -------
    list of ScheduleRow, ordered by observer, then session.
    """
    n_observers = int(check_number("n_observers", n_observers, low=1, high=MAX_OBSERVERS,
                                   integer=True))
    if not scales:
        raise ValueError("Give at least one scale.")
    if len(set(scales)) != len(scales):
        raise ValueError(f"A scale is listed twice in {[str(s) for s in scales]}.")
    viewpoints = [int(v) for v in viewpoints]
    if not viewpoints or len(set(viewpoints)) != len(viewpoints):
        raise ValueError(f"The viewpoints must be distinct and at least one, but got {viewpoints}.")
    ids = list(observers) if observers is not None else observer_ids(n_observers)
    if len(ids) != n_observers or len(set(ids)) != n_observers:
        raise ValueError(f"Give {n_observers} distinct observer ids, but got {ids}.")
    for oid in ids:
        check_bids_label("observer id", oid)

    rng = np.random.default_rng(seed)
    # One order sequence per scale: the viewpoints' roles, the blocks and the rotations shuffled.
    sequences = []
    for _ in scales:
        roles = [viewpoints[i] for i in rng.permutation(len(viewpoints))]
        blocks = viewpoint_orders(roles)
        sequence = []
        for b in rng.permutation(len(blocks)):
            block = blocks[b]
            sequence.extend(block[r] for r in rng.permutation(len(block)))
        sequences.append(sequence)
    n_sessions = len(viewpoints)
    seeds = rng.choice(MAX_SEED, size=n_observers * n_sessions, replace=False)

    rows = []
    for i, observer in enumerate(ids):
        s, j = i % len(scales), i // len(scales)
        scale = scales[s]
        order = sequences[s][j % len(sequences[s])]
        first_on_left = not (counterbalance_labels and j % 2 == 1)
        left, right = scale.labels(first_on_left)
        for k, viewpoint in enumerate(order):
            rows.append(ScheduleRow(observer, scale, left, right, k + 1, viewpoint,
                                    int(seeds[i * n_sessions + k])))
    for note in balance_notes(rows, scales):
        logger.info(note)
    return rows


def id_list(ids: Sequence[str], shown: int = 12) -> str:
    """Observer ids for a message: all of them in a small study; in a large one the first few and
    the last two ("001, 002, …, 299, 300; 300 in all")."""
    if len(ids) <= shown:
        return ", ".join(ids)
    return f"{', '.join(ids[:shown // 2])}, …, {', '.join(ids[-2:])}; {len(ids)} in all"


def balance_table(rows: Sequence[ScheduleRow]) -> list[str]:
    """Lines describing the balance of a schedule: per scale, observers and viewpoint positions."""
    lines = []
    scales = list(dict.fromkeys(r.scale for r in rows))
    for scale in scales:
        mine = [r for r in rows if r.scale == scale]
        observers = list(dict.fromkeys(r.observer for r in mine))
        left_first = len({r.observer for r in mine if r.left_label == scale.first})
        lines.append(f"{scale}: {len(observers)} observer(s) ({id_list(observers)}); first pole "
                     f"on the left for {left_first}")
        n_sessions = max(r.session for r in mine)
        views = sorted({r.viewpoint_deg for r in mine})
        for session in range(1, n_sessions + 1):
            counts = [sum(r.session == session and r.viewpoint_deg == v for r in mine)
                      for v in views]
            shown = ", ".join(f"{v}°×{c}" for v, c in zip(views, counts))
            lines.append(f"  session {session}: {shown}")
    return lines


def balance_notes(rows: Sequence[ScheduleRow], scales: Sequence[Scale] | None = None) -> list[str]:
    """A note for every scale whose observers cannot balance the viewpoint orders.

    With k viewpoints, every viewpoint is equally often in every session position when a scale has
    a multiple of k observers, and all k! orders are used equally when it has a multiple of k!
    (3 and 6 for three viewpoints). The notes say how many observers would balance the schedule.
    ``scales`` (default: those in ``rows``) may name scales that got no observer.
    """
    scales = list(scales) if scales is not None else list(dict.fromkeys(r.scale for r in rows))
    k = max(r.session for r in rows)
    n_orders = math.factorial(k)
    total = n_orders * len(scales)
    remedy = (f"{n_orders} observers per scale (or a multiple) would balance it: "
              + (f"with {len(scales)} scales, " if len(scales) > 1 else "")
              + f"--observers {total}, {2 * total}, …")
    orders = (f"its {n_orders} viewpoint orders cannot all be used equally often (that needs a "
              f"multiple of {n_orders})")
    notes = []
    for scale in scales:
        n = len({r.observer for r in rows if r.scale == scale})
        if n == 0:
            notes.append(f"note: {scale} has no observers (fewer observers than scales). {remedy}")
            continue
        if n % n_orders == 0:
            continue
        if n % k:
            problem = (f"{n} is not a multiple of {k}, so its viewpoints cannot be equally often "
                       f"in every session position" + (f", and {orders}" if n_orders > k else ""))
        else:
            problem = f"every viewpoint is equally often in every session position, but {orders}"
        notes.append(f"note: {scale} has {n} observer(s): {problem}. {remedy}")
    return notes

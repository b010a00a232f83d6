"""localize.extract: non-maximum suppression, top-k candidates and ray scores."""

from __future__ import annotations

import numpy as np
import pytest

from semtrack.localize.extract import nms_peaks, ray_scores, topk_candidates


def test_nms_separation_and_determinism():
    m = np.full((30, 30), -np.inf, np.float32)
    m[5:25, 5:25] = 0.0
    m[10, 10], m[10, 11], m[11, 10] = 5.0, 4.9, 4.8  # one mode with close neighbours
    m[20, 20] = 4.0
    m[20, 21] = 4.0  # a plateau of two cells
    m[14, 22] = 3.0
    vol = np.repeat(m[None], 4, axis=0)
    vol[2] += 0.5  # best heading bin 2
    for r in (1, 2):
        ij, k, v = topk_candidates(m + 0.5, vol, 3, r)
        assert len(ij) == 3
        d = np.abs(ij[:, None, :] - ij[None, :, :]).max(axis=2)
        assert np.all(d[~np.eye(3, dtype=bool)] > r)
        assert tuple(ij[0]) == (10, 10) and np.all(k == 2) and np.all(np.diff(v) <= 0)
        assert np.array_equal(ij, topk_candidates(m + 0.5, vol, 3, r)[0])
    peaks = nms_peaks(m, 1)
    assert peaks[10, 10] and not peaks[10, 11] and not peaks[0, 0]
    ij, _, _ = topk_candidates(m, vol, 2, 0)  # r = 0: the best cells, neighbours allowed
    assert [tuple(x) for x in ij] == [(10, 10), (10, 11)]


def test_ties_go_to_the_lowest_cell_index_whatever_k():
    """A volume of many equal peaks (a semantic-only volume ties by the thousand): the
    candidates are the tied peaks of lowest flat index, the same first ones for every k, not
    whichever of them a partial sort happened to take."""
    rng = np.random.default_rng(0)
    m = np.full((60, 60), -np.inf, np.float32)
    m[1:59:2, 1:59:2] = rng.choice([1.0, 2.0], size=(29, 29)).astype(np.float32)  # isolated peaks
    vol = m[None]
    tied = np.flatnonzero(m.ravel() == 2.0)
    for k in (1, 5, 30, 100):
        ij, _, v = topk_candidates(m, vol, k, 1)
        assert np.all(v == 2.0)
        assert np.array_equal(ij[:, 0] * 60 + ij[:, 1], tied[:k])


def _topk_reference(vol, k, r, hr):
    """Every entry of the volume against its window, in (value desc, cell, heading) order."""
    n_o, h, w = vol.shape
    every = hr is None or 2 * hr + 1 >= n_o
    entries = sorted(
        (-vol[o, i, j], i * w + j, o, i, j)
        for o in range(n_o)
        for i in range(h)
        for j in range(w)
        if np.isfinite(vol[o, i, j])
    )
    chosen = []
    for neg, _, o, i, j in entries:
        bins = range(n_o) if every else [(o + d) % n_o for d in range(-hr, hr + 1)]
        if -neg < max(vol[b, max(0, i - r) : i + r + 1, max(0, j - r) : j + r + 1].max() for b in bins):
            continue
        near = [(a, b, c) for a, b, c in chosen if max(abs(i - a), abs(j - b)) <= r]
        if all(not every and min((o - c) % n_o, (c - o) % n_o) > hr for _, _, c in near):
            chosen.append((i, j, o))
            if len(chosen) == k:
                break
    return chosen


def test_topk_matches_a_search_of_every_entry():
    """Random volumes, half of them with integer values (plateaus and ties), every window."""
    rng = np.random.default_rng(7)
    for t in range(80):
        n_o = int(rng.choice([1, 4, 6, 12]))
        h, w = (int(v) for v in rng.integers(3, 12, 2))
        vol = (rng.integers(0, 4, (n_o, h, w)) if t % 2 else rng.normal(size=(n_o, h, w))).astype(np.float32)
        vol[:, rng.random((h, w)) < 0.3] = -np.inf
        k, r = int(rng.integers(1, 8)), int(rng.integers(0, 3))
        for hr in [None, *range(n_o // 2 + 1)]:
            ij, head, v = topk_candidates(vol.max(axis=0), vol, k, r, hr)
            got = [(int(a), int(b), int(c)) for (a, b), c in zip(ij, head)]
            assert got == _topk_reference(vol, k, r, hr), (t, hr)
            assert np.array_equal(v, vol[head, ij[:, 0], ij[:, 1]])


def test_a_cell_beside_a_stronger_one_comes_back_at_its_own_heading():
    """The coarse rays from a cell centre can favour a wrong heading, and that cell then hides
    the cell beside it (the truth's, at the truth's heading) from a 2-D suppression."""
    vol = np.zeros((36, 20, 20), np.float32)
    vol[18, 10, 10] = 5.0  # a wrong heading, 180 deg from the truth's
    vol[0, 10, 11] = 4.0  # the truth's cell, at its heading
    vol[5, 3, 3] = 3.0
    ij, head, _ = topk_candidates(vol.max(axis=0), vol, 3, 1)  # one candidate per cell
    assert (10, 11) not in [tuple(x) for x in ij]
    ij, head, v = topk_candidates(vol.max(axis=0), vol, 3, 1, 1)  # peaks in cells and headings
    assert [(tuple(a), int(b)) for a, b in zip(ij, head)] == [((10, 10), 18), ((10, 11), 0), ((3, 3), 5)]


def test_ray_scores():
    d = np.array([1.0, 2.0, 3.0, 4.0])
    lab = np.array([0, 1, 2, 0])
    assert ray_scores(d, lab, d, lab, 0.6) == 0
    s = ray_scores(d, lab, d + 0.5, np.array([0, 1, 0, 0]), 0.6)
    assert s == pytest.approx(0.6 * 0.5 + 0.4 * 0.25)


@pytest.mark.parametrize("score", ["l1", "mismatch"])
def test_a_ray_that_hits_nothing_scores_as_a_wall(score):
    """Sensors and networks read a no-hit ray (UNKNOWN) as WALL, so every score must too: a
    camera in an exterior doorway looking out (every ray UNKNOWN at the range) then matches its
    own pose exactly, and not a pose behind the doorway that sees DOOR at the same depth."""
    from semtrack.localize.volume import semantic_cost_table
    from semtrack.semantics import RayClass

    d = np.full(4, 15.0)
    wall = np.zeros(4, np.int64)
    assert ray_scores(d, wall, d, np.full(4, int(RayClass.UNKNOWN), np.int8), 0.6) == 0
    assert ray_scores(d, wall, d, np.full(4, int(RayClass.DOOR), np.int8), 0.6) == pytest.approx(0.4)
    table = semantic_cost_table(score)
    np.testing.assert_array_equal(table[:, int(RayClass.UNKNOWN)], table[:, int(RayClass.WALL)])
    assert table[int(RayClass.WALL), int(RayClass.UNKNOWN)] == 0

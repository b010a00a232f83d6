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

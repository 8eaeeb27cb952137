"""The reproduce section's C5 curve: the local scale error against hops from the anchor, per
graph, as the median over seeds with the seeds' inter-quartile range, on constructed estimates
whose error is known at every pose."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from linslam.graph import PoseGraph
from reports.data import Results
from reports.sections import reproduce
from reports.sections.common import Context

N = 40


def _chain(scale: float) -> PoseGraph:
    """A straight chain along x (1 m per edge) whose vertex poses are the truth times `scale`."""
    truth = np.column_stack([np.arange(N, dtype=float), np.zeros(N), np.zeros(N)])
    i = np.arange(N - 1)
    return PoseGraph(n_poses=N, i=i, j=i + 1, measurement=np.tile([1.0, 0.0, 0.0], (N - 1, 1)),
                     information=np.tile(np.eye(3), (N - 1, 1, 1)), initial=truth * scale,
                     truth=truth)


def test_scale_by_distance_is_the_median_over_seeds_with_their_quartiles(tmp_path, monkeypatch):
    # linear-paper's map is 10 % too large at seed 0 and 30 % at seed 1 at every pose;
    # linear-best's is exact; the two graphs hold the same chains
    scales = {("linear-paper", 0): 1.1, ("linear-paper", 1): 1.3,
              ("linear-best", 0): 1.0, ("linear-best", 1): 1.0}
    rows = pd.DataFrame([{"status": "ok", "graph": g, "method": m, "method_base": m, "seed": s}
                         for g in ("manhattan", "intel") for (m, s) in scales])
    monkeypatch.setattr(reproduce, "estimate_graph",
                        lambda results, r: _chain(scales[(r["method"], r["seed"])]))
    monkeypatch.setattr(reproduce, "reference_poses", lambda results, r: _chain(1.0).truth)
    ctx = Context(Results(tmp_path, rows, {}), tmp_path / "report", "r")
    bands = reproduce.scale_by_distance(ctx, rows, bins=6)
    assert list(bands) == ["manhattan", "intel"]
    for curves in bands.values():
        paper, best = curves["linear-paper"], curves["linear-best"]
        assert paper.base == "linear-paper"
        assert np.all(np.diff(paper.x) > 0) and np.array_equal(paper.x, best.x)
        assert paper.x[0] >= 2 and paper.x[-1] <= N - 1  # poses within 1 m of the anchor left out
        assert np.allclose(paper.centre, 0.2)
        assert np.allclose(paper.low, 0.15) and np.allclose(paper.high, 0.25)
        assert np.allclose(best.centre, 0.0, atol=1e-12)


def test_scale_by_distance_without_estimates_is_empty(tmp_path, monkeypatch):
    rows = pd.DataFrame([{"status": "ok", "graph": "g", "method": "m", "method_base": "m",
                          "seed": 0}])
    monkeypatch.setattr(reproduce, "estimate_graph", lambda results, r: None)
    ctx = Context(Results(tmp_path, rows, {}), tmp_path / "report", "r")
    assert reproduce.scale_by_distance(ctx, rows) == {}


@pytest.mark.parametrize("timed", [True, False])
def test_the_time_axis_names_the_call(timed):
    rows = pd.DataFrame({"time.first_s": [1.0 if timed else np.nan], "total_s": [2.0]})
    assert reproduce._time_label(rows) == ("time of the first call" if timed
                                           else "time of one in-process call")

"""BLAS threads chosen by problem size (`linslam.linear.threads`) and reported by the solve."""

from __future__ import annotations

import dataclasses

import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from linslam.config import to_dict
from linslam.linear import threads
from linslam.linear.backend import solve_linear
from linslam.linear.config import LinearConfig, best_preset, paper_preset
from linslam.linear.sparse_solve import SUPERNODAL_ABOVE
from tests.linslam.linear.builders import grid_with_loops


def test_small_problems_take_one_thread_large_ones_the_usable_cores():
    cores = threads.usable_cores()
    assert cores >= 1
    with threadpool_limits(limits=cores, user_api="blas"):
        assert threads.choose_blas_threads(10) == 1
        assert threads.choose_blas_threads(SUPERNODAL_ABOVE) == 1
        assert threads.choose_blas_threads(SUPERNODAL_ABOVE + 1) == cores
    assert threads.choose_blas_threads(10, requested=3) == 3


def test_a_callers_blas_limit_caps_the_automatic_choice():
    with threadpool_limits(limits=1, user_api="blas"):
        assert threads.blas_limit() == 1
        assert threads.choose_blas_threads(SUPERNODAL_ABOVE + 1) == 1
        assert threads.choose_blas_threads(SUPERNODAL_ABOVE + 1, requested=2) == 2
    # small problems take one thread whatever the limit
    with threadpool_limits(limits=threads.usable_cores(), user_api="blas"):
        assert threads.choose_blas_threads(10) == 1


@pytest.mark.parametrize("preset", [paper_preset, best_preset])
def test_the_solve_reports_the_thread_count_it_used(preset, monkeypatch):
    g = grid_with_loops(5, 6)
    seen: list[int] = []
    original = threads.blas_threads

    def spy(count: int):
        seen.append(count)
        return original(count)

    monkeypatch.setattr("linslam.linear.backend.blas_threads", spy)
    assert solve_linear(g, preset()).diagnostics["blas_threads"] == 1
    fixed = LinearConfig(**{**dict(preset().flat_items()), "blas_threads": 2})
    assert solve_linear(g, fixed).diagnostics["blas_threads"] == 2
    assert seen == [1, 2]


def test_blas_is_limited_inside_the_block():
    with threads.blas_threads(1):
        assert all(d["num_threads"] == 1 for d in threadpool_info() if d["user_api"] == "blas")


def test_blas_threads_is_a_solver_option_with_its_flat_key_after_ordering():
    c = LinearConfig(blas_threads=2)
    assert c.solver_options.blas_threads == 2
    keys = list(to_dict(paper_preset()))
    assert keys[keys.index("ordering") + 1] == "blas_threads"
    assert to_dict(paper_preset())["blas_threads"] is None
    rest = {k: v for k, v in to_dict(c).items() if k != "blas_threads"}
    assert rest == {k: v for k, v in to_dict(paper_preset()).items() if k != "blas_threads"}
    with pytest.raises(ValueError, match="blas_threads"):
        dataclasses.replace(c.solver_options, blas_threads=0)

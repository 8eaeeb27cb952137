"""The error types: which are the user's input (exit 2) and which a back-end's failure (1)."""

from __future__ import annotations

from linslam.errors import GraphError, InputError, LinslamError, SolverError, SolverInputError


def test_numerical_failure_is_not_bad_input():
    err = SolverError("linear: the system is\nrank-deficient")
    assert isinstance(err, LinslamError) and not isinstance(err, InputError)
    assert str(err) == "linear: the system is rank-deficient"


def test_refused_input_is_both():
    err = SolverInputError("graph is disconnected")
    assert isinstance(err, SolverError) and isinstance(err, InputError)
    located = err.located("g.g2o", 3)
    assert type(located) is SolverInputError and str(located) == "g.g2o:3: graph is disconnected"
    assert isinstance(GraphError("x"), InputError)

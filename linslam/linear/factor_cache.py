"""The CHOLMOD handle (scikit-sparse, optional) and the small caches the solvers share.

`structure` (orderings, block patterns) and `sparse_solve` (factorizations) both read the
handle and keep least-recently-used caches; they live here so neither imports the other back.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable
from typing import Any, TypeVar

#: how many entries each cache keeps: a linear-best solve uses two patterns (k = 2 and 3) and
#: three symbolic factors per graph, so 32 serves the five orderings of `experiments.bench
#: --orderings` interleaved on two graphs without evicting what the next round needs (8 did
#: not, and re-analysed in every round)
CACHE_SIZE = 32

_T = TypeVar("_T")

_cholmod: Any = None
try:  # optional dependency
    from sksparse import cholmod as _sksparse_cholmod

    _cholmod = _sksparse_cholmod
except ImportError:  # pragma: no cover - depends on the installation
    pass


class LRU(OrderedDict[Hashable, _T]):
    """A small least-recently-used cache."""

    def __init__(self, size: int = CACHE_SIZE) -> None:
        super().__init__()
        self.size = size

    def fetch(self, key: Hashable) -> _T | None:
        if key in self:
            self.move_to_end(key)
            return self[key]
        return None

    def store(self, key: Hashable, value: _T) -> _T:
        self[key] = value
        while len(self) > self.size:
            self.popitem(last=False)
        return value


#: symbolic factorizations by pattern key (`sparse_solve.factorize`)
_SYMBOLIC: LRU[object] = LRU()


def clear_symbolic_cache() -> None:
    """Forget the cached symbolic factorizations."""
    _SYMBOLIC.clear()


def cholmod_available() -> bool:
    """True when scikit-sparse's CHOLMOD can be imported."""
    return _cholmod is not None

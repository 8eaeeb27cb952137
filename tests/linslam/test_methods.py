"""The registry (`linslam.methods`): providers loaded by name, the removal phase, `initial`."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from linslam.config import to_dict
from linslam.errors import InputError
from linslam.methods import WithRemoval, available_methods, get_method, provider_of

SCRIPT = """
import json, sys
import numpy as np
from linslam.methods import get_method
from tests.linslam.linear.builders import grid_with_loops
graph = grid_with_loops(4, 5)
method = get_method("linear-best")
est = method.solve(graph, method.config({"outlier_removal": "true"}))
print(json.dumps({"gtsam": "gtsam" in sys.modules,
                  "baselines": any(m.startswith("baselines") for m in sys.modules)}))
"""


def test_linear_best_loads_neither_gtsam_nor_the_baselines():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         check=True)
    assert json.loads(out.stdout.splitlines()[-1]) == {"gtsam": False, "baselines": False}


def test_every_name_has_its_provider_in_the_fallback_table():
    for name in available_methods():
        module = provider_of(name)
        assert module is not None, name
        assert get_method(name).backend.__module__ is not None
    assert provider_of("linear+lm") == "baselines.gtsam_backends"
    assert provider_of("linear-best") == "linslam.linear.backend"


def test_removal_methods_take_the_outlier_keys_first():
    accepts = {name for name, m in available_methods().items() if m.removal}
    assert accepts == {"linear", "linear-paper", "linear-best", "gtsam-lm", "gtsam-gnc",
                       "gtsam-lm-huber", "gtsam-lm-cauchy", "gtsam-lm-dcs", "lago+lm",
                       "linear+lm", "shonan+lm"}
    config = get_method("gtsam-lm").config({"outlier_removal": "true", "max_iterations": "5"})
    assert isinstance(config, WithRemoval)
    keys = list(to_dict(config))
    assert keys[0] == "outlier_removal" and "max_iterations" in keys
    with pytest.raises(InputError, match="GtsamConfig|LMConfig"):
        get_method("gtsam-lm").config({"axis_length": "3"})


def test_direct_methods_refuse_an_initial_estimate():
    from tests.linslam.linear.builders import grid_with_loops

    graph = grid_with_loops(4, 5)
    with pytest.raises(InputError, match="initial"):
        get_method("linear-best").solve(graph, None, np.zeros((graph.n_poses, 3)))

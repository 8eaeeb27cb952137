"""Data sets: generators (Manhattan-like, Intel-like, re-simulated real graphs), GPS synthesis,
outlier injection, and the registry of real data sets read from a data directory.

Entry points: `generate(GenerateConfig(...))` and `write_outputs(prefix, graph)` (what
`linslam generate` runs), and `datasets.registry` (`linslam datasets list | verify | fetch`).
"""

from datasets.generate import KINDS, GenerateConfig, generate, write_outputs
from datasets.gps import GpsConfig, attach_gps, synthesize_gps
from datasets.intel_like import IntelConfig, generate_intel
from datasets.manhattan import ManhattanConfig, generate_manhattan
from datasets.noise import NoiseModel
from datasets.outliers import OutlierConfig, inject_outliers
from datasets.resimulate import resimulate, resimulate_dataset

__all__ = [
    "KINDS",
    "GenerateConfig",
    "GpsConfig",
    "IntelConfig",
    "ManhattanConfig",
    "NoiseModel",
    "OutlierConfig",
    "attach_gps",
    "generate",
    "generate_intel",
    "generate_manhattan",
    "inject_outliers",
    "resimulate",
    "resimulate_dataset",
    "synthesize_gps",
    "write_outputs",
]

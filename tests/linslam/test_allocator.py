"""The allocator policy: with "keep", a large block freed and allocated again reuses the pages
it had (no page faults); with "system", glibc maps it afresh or grows its heap into new pages."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest

#: a child that allocates, touches and frees a 3 MiB block twice (below NumPy's 4 MiB
#: huge-page hint, above glibc's starting mmap threshold), then prints the minor page faults
#: of the second round and the policy in force
CHILD = """
import resource
import numpy as np
import linslam
from linslam.allocator import allocator_policy

def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt

size = 3 * 1024 * 1024 // 8
a = np.ones(size); del a
before = faults()
b = np.ones(size); del b
print(faults() - before, allocator_policy()["policy"])
"""

PAGES = 3 * 1024 * 1024 // 4096


def second_round_faults(policy: str) -> tuple[int, str]:
    env = dict(os.environ, LINSLAM_ALLOCATOR=policy)
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    return int(out[0]), out[1]


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="the policy is glibc's mallopt")
def test_keep_reuses_a_freed_block_and_system_faults_it_in_again():
    kept, policy = second_round_faults("keep")
    assert policy == "keep"
    assert kept < PAGES // 10
    fresh, policy = second_round_faults("system")
    assert policy == "system"
    assert fresh > PAGES // 2  # the rule can fail: glibc's own policy pays for the pages again


def test_the_policy_is_applied_at_import():
    import linslam  # noqa: F401
    from linslam.allocator import allocator_policy

    state = allocator_policy()
    expected = "system" if os.environ.get("LINSLAM_ALLOCATOR", "keep") == "system" else "keep"
    if platform.libc_ver()[0] != "glibc":
        expected = "unavailable" if expected == "keep" else expected
    assert state["policy"] == expected
    if expected == "keep":
        assert state["mmap_threshold"] == 32 * 1024 * 1024


def test_an_unknown_policy_is_one_line_and_exit_2_from_the_command_line():
    env = dict(os.environ, LINSLAM_ALLOCATOR="kepe")
    out = subprocess.run([sys.executable, "-c",
                          "import sys; from linslam.cli import main; sys.exit(main())",
                          "solve", "--method", "list"],
                         env=env, capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip() == "linslam: error: LINSLAM_ALLOCATOR='kepe': expected one of " \
                                 "keep, system"
    # the import itself does not fail, and leaves the C library's policy in force
    probe = subprocess.run([sys.executable, "-c", "import linslam.allocator as a; "
                            "print(a.allocator_policy()['policy'])"],
                           env=env, capture_output=True, text=True, check=True)
    assert probe.stdout.strip() == "system"

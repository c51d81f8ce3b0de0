"""A regression pin for the real solver: the cycle means of one smoke cycle
of the hoverfly at its case file's kinematics, from rest.

Any change to any kernel, to the grid generator, the kinematics or the load
reduction moves these numbers (they are not a validation: see
docs/validation.md for what they should be).  The tolerance, 1e-12, is far
below any physical change and above the last-bit differences seen between
a freshly compiled and a cached numba kernel (~1e-16).  A change that moves
them on purpose updates the pins in the same commit and says why.
"""

import pytest

from flapcfd.solver.run import run_case

#: C̄_V, C̄_H, C̄_M of cycle 1, level smoke, cases/hoverfly.toml, [cfd] defaults
#: (commit "regression pin", 2026-12-16; 1247 sub-iterations in the cycle).
PINNED = (1.9302529781904714, 0.059246596255810934, -0.10373636212422334)
PINNED_SUBITERATIONS = 1247


@pytest.mark.verification
def test_one_smoke_cycle_is_pinned(hoverfly_case):
    r = run_case(hoverfly_case, level="smoke", cycles=1, progress=None)
    got = (float(r.cycle_CV[0]), float(r.cycle_CH[0]), float(r.cycle_CM[0]))
    assert got == pytest.approx(PINNED, rel=0, abs=1e-12), got
    assert int(r.meta["n_sub"].sum()) == PINNED_SUBITERATIONS

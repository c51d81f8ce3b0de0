"""The region split of ``benchmarks/subiter_convergence.py --regions``: its
masks partition the grid, and the regions' squares add up to the norms the
solver's convergence test uses."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

from flapcfd.solver.run import make_setup


@pytest.fixture(scope="module")
def regions(repo_root):
    sys.path.insert(0, str(repo_root / "benchmarks"))
    try:
        import subiter_convergence
    finally:
        sys.path.pop(0)
    return subiter_convergence


@pytest.mark.parametrize("region", ["global", "near"])
def test_regions_partition_the_grid_and_sum_to_the_test_norms(hoverfly_case, regions, region):
    setup = make_setup(hoverfly_case, "smoke", threads=1)
    s = setup.solver
    s.settings = dataclasses.replace(s.settings, max_subiterations=3, residual_drop=1e-6,
                                     divergence_region=region)
    masks = regions.region_masks(s)
    count = sum(m.astype(int) for m in masks.values())
    assert (count == 1).all()
    mon = regions.RegionMonitor(s)
    s.sub_history = []
    norms = []

    def monitor(sol):
        mon(sol)
        norms.append(sol.region_divergence() if region != "global" else None)

    s.sub_monitor = monitor
    s.step()
    assert len(mon.rows) == 4  # the first residual and one after each of 3 sweeps
    vol_total = s._vol.sum()
    for (w, d, reg), (res, div_l2), dn in zip(mon.rows, s.sub_history, norms):
        assert np.sqrt(w / vol_total) == pytest.approx(res, rel=1e-10)
        assert sum(a for a, _ in reg.values()) == pytest.approx(w, rel=1e-12)
        assert sum(b for _, b in reg.values()) == pytest.approx(d, rel=1e-12)
        if region == "global":
            assert np.sqrt(d / vol_total) == pytest.approx(div_l2, rel=1e-10)
        else:
            wsum = (mon.weight * s._vol).sum()
            assert np.sqrt(d / wsum) == pytest.approx(dn, rel=1e-10)

"""Symmetry of the hovering wing (issue 4's verification): with a horizontal
stroke plane (β = 0), equal angles of attack in the two half-strokes
(αd = αu) and the stroke centred (φ̄ = 0), the upstroke is the mirror image
of the downstroke (x → −x in body axes, with the section's reflection
through its chord plane, which the flat plate and the O-grid share), so
the periodic flow has

    C_H(t + T/2) = −C_H(t),   C_V(t + T/2) = C_V(t),   mean C_H = 0.

The real CFD on level smoke, started from rest: the start-up transient and
the sub-iteration tolerance leave the symmetry approximate, so the checks
use the run's own periodicity tolerance (0.005 on the cycle means).  The
control run with αu = αd + 6° shows that the checks discriminate: its mean
C_H is about 0.17 after two cycles.
"""

from __future__ import annotations

import numpy as np
import pytest

from flapcfd.solver.run import run_case

pytestmark = pytest.mark.verification


def _last_cycle(result):
    n = result.meta["steps_per_cycle"]
    return np.asarray(result.CH)[-n:], np.asarray(result.CV)[-n:], n // 2


@pytest.fixture(scope="module")
def smoke_case(hoverfly_case):
    return hoverfly_case.with_values(cfd={"level": "smoke"})


def test_symmetric_hover_has_no_mean_horizontal_force(smoke_case):
    case = smoke_case.with_values(kinematics={"stroke_plane_deg": 0.0, "phi_bar_deg": 0.0,
                                              "alpha_d_deg": 33.0, "alpha_u_deg": 33.0})
    r = run_case(case, cycles=3, progress=None)
    tol = case["cfd"]["periodic_tolerance"]
    CH, CV, h = _last_cycle(r)
    assert abs(r.cycle_CH[-1]) < tol, r.cycle_CH
    assert r.cycle_CV[-1] > 1.0  # a real hover: the weight is W+ = 1.46
    # the time courses: each half-stroke mirrors the other (a few per cent
    # of the peak, the rest of the start-up transient)
    assert np.abs(CH[:h] + CH[h:]).max() < 0.05 * np.abs(CH).max()
    assert np.abs(CV[:h] - CV[h:]).max() < 0.05 * np.abs(CV).max()


def test_unequal_angles_of_attack_give_a_horizontal_force(smoke_case):
    case = smoke_case.with_values(kinematics={"stroke_plane_deg": 0.0, "phi_bar_deg": 0.0,
                                              "alpha_d_deg": 33.0, "alpha_u_deg": 39.0})
    r = run_case(case, cycles=2, progress=None)
    CH, _, h = _last_cycle(r)
    assert r.cycle_CH[-1] > 20 * case["cfd"]["periodic_tolerance"]
    assert np.abs(CH[:h] + CH[h:]).max() > 0.15 * np.abs(CH).max()

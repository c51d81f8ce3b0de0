"""The limit estimator of per-beat means (flapcfd.settling) on synthetic
sequences whose limits are known: the estimate and whether its stated error
bounds the true error."""

import math

import numpy as np
import pytest

from flapcfd.settling import (
    OSC_MIN_BEATS,
    RATIO_CAP,
    LimitEstimate,
    estimate_limit,
    settled,
    tolerance,
)


def _bounds(seq, limit, first=3):
    """(beats, estimate) for every prefix of ``seq`` from ``first`` beats on
    whose stated error does not bound the true error."""
    out = []
    for n in range(first, len(seq) + 1):
        e = estimate_limit(seq[:n])
        if abs(e.value - limit) > e.error * (1 + 1e-9) + 1e-13:
            out.append((n, e))
    return out


@pytest.mark.parametrize("r", [0.3, 0.6, 0.85, -0.5, -0.8])
def test_geometric_limit_is_extrapolated_exactly(r):
    seq = [1.0 + 2.0 * r**k for k in range(1, 13)]
    for n in range(4, len(seq) + 1):
        e = estimate_limit(seq[:n])
        assert e.method == "geometric"
        assert e.ratio == pytest.approx(r, rel=1e-9)
        assert e.value == pytest.approx(1.0, abs=1e-12)
        # the error is positive (a few beats never prove the model) and far
        # below the distance of the last value from the limit
        assert 0.0 < e.error < 0.25 * abs(seq[n - 1] - 1.0)
    assert _bounds(seq, 1.0) == []


def test_geometric_error_shrinks_with_the_last_change():
    seq = [0.5 * 0.6**k for k in range(1, 11)]
    errors = [estimate_limit(seq[:n]).error for n in range(4, 11)]
    assert all(b < a for a, b in zip(errors, errors[1:]))


def test_too_slow_a_geometric_approach_is_not_extrapolated():
    seq = [1.0 + 0.95**k for k in range(1, 9)]
    e = estimate_limit(seq)
    assert e.method == "last" and e.value == seq[-1]
    # the tail at ratio 0.95: 19 times the last change, which bounds it
    d = seq[-1] - seq[-2]
    assert e.error == pytest.approx(19.0 * abs(d))
    assert e.error >= abs(seq[-1] - 1.0)


def test_one_over_n_is_bounded_up_to_beat_16():
    """Slower than geometric: ratios n/(n+2) rise towards 1; the rising
    ratios widen the error, which bounds the true one over 16 beats."""
    seq = [1.0 / k for k in range(1, 17)]
    assert _bounds(seq, 0.0) == []
    e = estimate_limit(seq[:8])
    assert e.method == "geometric" and e.error > abs(e.value)
    # far out the bound fails: no rule on four beats bounds 1/n for every n
    assert _bounds([1.0 / k for k in range(1, 31)], 0.0, first=17)


def test_undamped_oscillation_falls_back_to_the_last_value():
    seq = [2.0 + 0.1 * (-1) ** k for k in range(1, 9)]
    e = estimate_limit(seq)
    assert e.method == "last" and e.value == seq[-1]
    assert e.error == pytest.approx(0.4)  # twice the largest change (0.2)
    assert e.error >= abs(e.value - 2.0)


def test_inconsistent_ratios_fall_back():
    seq = [0.0, 1.0, 1.2, 1.5]  # ratios 0.2 and 1.5
    e = estimate_limit(seq)
    assert e.method == "last" and e.value == 1.5
    assert e.error == pytest.approx(0.3 * 0.95 / 0.05)


def test_constant_and_short_sequences():
    e = estimate_limit([0.3, 0.3, 0.3])
    assert (e.method, e.value, e.error) == ("constant", 0.3, 0.0)
    one = estimate_limit([0.7])
    assert one.value == 0.7 and math.isinf(one.error)
    two = estimate_limit([1.0, 1.1])
    assert two.method == "last" and two.error == pytest.approx(0.1 * 9.0)
    with pytest.raises(ValueError):
        estimate_limit([])
    with pytest.raises(ValueError):
        estimate_limit([1.0, 2.0], window=2)


def test_only_the_window_counts():
    """A large first beat (the jump after a restart) is out of the window."""
    tail = [1.0 + 0.5**k for k in range(1, 5)]
    a = estimate_limit([40.0] + tail)
    b = estimate_limit(tail)
    assert a.value == b.value and a.error == b.error and a.beats == 5


def test_settled_is_relative_with_an_absolute_floor():
    est = [LimitEstimate(1.5, 0.009, "geometric", 0.5, 1.49, 6),
           LimitEstimate(0.0101, 0.0009, "geometric", 0.5, 0.01, 6)]
    ref = [1.0, 0.0]
    # responses 0.5 (2 % of it is 0.01) and 0.0101 (below the floor 0.001)
    assert settled(est, ref, rtol=0.02, atol=0.001)
    assert not settled(est, ref, rtol=0.01, atol=0.001)
    assert not settled(est, ref, rtol=0.02, atol=0.0005)
    assert tolerance(-0.2, 0.02, 0.001) == pytest.approx(0.004)
    with pytest.raises(ValueError):
        settled(est, [0.0], 0.02, 0.001)


def test_the_measured_w_series_does_not_look_settled():
    """Z_w from beats 1-8 of a CFD run (issue 12): still drifting at ratio
    about 0.7 and rising; the estimate goes past the last value and says
    that it is uncertain by more than the last change."""
    zw = np.array([-2.09, -1.12, -0.85, -0.72, -0.65, -0.61, -0.585, -0.567])
    e = estimate_limit(zw)
    assert e.value > zw[-1]
    assert e.error > 5 * abs(zw[-1] - zw[-2])


def _damped(n, limit=1.0, amp=0.3, rho=0.9, period=9.0, phase=0.4, slow=0.0, noise=0.0,
            seed=0):
    k = np.arange(1, n + 1)
    rng = np.random.default_rng(seed)
    return (limit + amp * rho**k * np.cos(2 * np.pi * k / period + phase)
            + slow * 0.7**k + noise * rng.standard_normal(n))


@pytest.mark.parametrize("rho,period", [(0.8, 5.0), (0.88, 8.5), (0.93, 12.0), (0.9, 7.0)])
def test_damped_oscillation_is_extrapolated_and_bounded(rho, period):
    """A damped oscillation about the limit (the q series' approach): from
    OSC_MIN_BEATS beats on the model takes it, and its limit is far closer
    than the last value; the stated error bounds the true one."""
    seq = _damped(30, rho=rho, period=period)
    for n in range(OSC_MIN_BEATS, 31):
        e = estimate_limit(seq[:n])
        assert e.method == "oscillation", n
        assert e.value == pytest.approx(1.0, abs=1e-9)
        assert e.ratio == pytest.approx(rho, rel=1e-6)
    assert _bounds(seq, 1.0, first=OSC_MIN_BEATS) == []


def test_damped_oscillation_with_a_second_mode_and_noise_is_bounded():
    """A slower second component (ratio 0.7) and noise of 1e-4: not the
    model's form, so the error widens, and it still bounds the true one."""
    for seed in range(5):
        seq = _damped(30, rho=0.88, period=8.5, slow=0.2, noise=1e-4, seed=seed)
        bad = [(n, e) for n, e in _bounds(seq, 1.0, first=OSC_MIN_BEATS)
               if e.method == "oscillation"]
        assert bad == [], seed
        e = estimate_limit(seq)
        assert e.method == "oscillation"
        assert abs(e.value - 1.0) < 0.2 * abs(seq[-1] - 1.0) + 3e-4
        assert e.error < 0.01


def test_short_or_undamped_oscillations_are_not_modelled():
    """Below OSC_MIN_BEATS beats, or undamped (modulus 1 > RATIO_CAP), the
    damped-oscillation model is not used."""
    short = _damped(OSC_MIN_BEATS - 1)
    assert estimate_limit(short).method != "oscillation"
    undamped = _damped(24, rho=1.0)
    assert estimate_limit(undamped).method == "last"
    assert RATIO_CAP < 1.0


def test_the_measured_q_series_moment_is_modelled():
    """M+ of the coarse q+ = -0.4 run, pitch axis 0.4 c, beats 15-30
    (docs/pipeline.md): a slow oscillation (period about 13 beats).  The
    old rule, a monotone window, gave 19 times the last change (0.084);
    the oscillation model gives the limit with an error below 0.01."""
    m = np.array([-0.0396, -0.0344, -0.0346, -0.0384, -0.0428, -0.0458, -0.0467, -0.0466,
                  -0.0472, -0.0501, -0.0545, -0.0585, -0.0599, -0.0583, -0.0546, -0.0502])
    e = estimate_limit(m)
    assert e.method == "oscillation"
    assert -0.06 < e.value < -0.04 and e.error < 0.01

"""Closed forms of the record statistics (harness.welch): the Welch estimate's
expectation of a flat PSD is flat, its degrees of freedom are Percival &
Walden's, and the settle time is that of the slowest decaying root.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.welch import WelchExpectation, welch_dof


def test_welch_expectation_of_white_noise_is_flat():
    """A flat PSD S0 on [f_lo, f_hi] seen through the Hann window is S0 in the
    interior bins (the kernel integrates to one)."""
    we = WelchExpectation(0.01, 512, 1.0, 30.0)
    E = we(np.full(we.nu.size, 2.5))
    interior = (we.f > 2.0) & (we.f < 29.0)
    assert np.allclose(E[interior], 2.5, rtol=2e-3)
    assert np.all(E[we.f < 0.5] < 1e-3)


def test_welch_dof():
    assert welch_dof(512, 512) == pytest.approx(2.0)
    # many Hann segments at 50 % overlap: nu / K -> 2 / (1 + 2 rho_1^2), rho_1 = 1/6
    K = 1 + (512 * 400 - 512) // 256
    assert welch_dof(512 * 400, 512) / K == pytest.approx(2.0 / (1.0 + 2.0 / 36.0), rel=2e-3)

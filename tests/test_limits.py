"""epw_mmae.limits: every allowed extreme gives finite, well-scaled numerics."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la
from epw_mmae import limits
from epw_mmae.aircraft import example_aircraft
from epw_mmae.engines import EngineInputs
from epw_mmae.statespace import build_model
from epw_mmae.stepping import discretise_zoh


@pytest.fixture(scope="module")
def model():
    return build_model(example_aircraft(), "flight", V=100.0, rho=1.225)


@pytest.mark.parametrize("b,d,H", [
    (limits.B_D_MAX, 0.0, 0.0),
    (limits.B_D_MAX, limits.D_D_MAX, limits.H_P_MAX),
    (0.0, limits.D_D_MAX, -limits.H_P_MAX),
    (0.0, 0.0, limits.H_P_MAX),
])
def test_extreme_mounts_give_a_finite_stable_discretisation(model, b, d, H):
    """Every bond at a bound: A, the discretisation over 0.01 s and the
    outputs are finite, and Φ has no eigenvalue beyond 1 + 1e-5 (no
    spurious growth; the free aircraft's neutral roots sit at 1)."""
    inputs = {e: EngineInputs(b_d=(b,) * 6, d_d=(d,) * 6, H_p=H)
              for e in model.aircraft.engine_names}
    s = model.system(inputs)
    for M in (s.A, s.B, s.C, s.D):
        assert np.isfinite(M).all()
    Phi, Gam = discretise_zoh(s.A, s.B, 0.01)
    assert np.isfinite(Phi).all() and np.isfinite(Gam).all()
    assert np.abs(la.eigvals(Phi)).max() < 1.0 + 1e-5


def test_flight_condition_messages_name_value_and_range():
    assert limits.check_flight_condition("flight", 100.0, 1.225) == []
    assert limits.check_flight_condition("ground", 0.0, 1.225) == []
    assert limits.check_flight_condition("flight", 0.0, 1.225, v_min_flight=10.0) == []
    (p,) = limits.check_flight_condition("flight", 5.0, 1.2, v_min_flight=limits.V_MIN_FLIGHT)
    assert "V: 5.0" in p and "10 <= V < 340.3" in p
    probs = limits.check_flight_condition("flight", float("nan"), -1.0)
    assert any("V: nan" in m for m in probs) and any("rho: -1.0" in m for m in probs)
    assert "case" in limits.check_flight_condition("cruise", 100.0, 1.0)[0]


def test_build_model_refuses_a_bad_flight_condition():
    from epw_mmae.aircraft import AircraftError
    with pytest.raises(AircraftError, match="V: 400.0"):
        build_model(example_aircraft(), "flight", V=400.0)
    with pytest.raises(AircraftError, match="rho"):
        build_model(example_aircraft(), "flight", V=100.0, rho=3.0)

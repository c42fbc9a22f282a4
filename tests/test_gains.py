"""Outer-loop gains: pole placement, CARE, and the paper's Sec. V numbers."""

import numpy as np
import pytest
import scipy.linalg

from vsc.control.gains import (
    OuterLoopGains,
    care_gains,
    gains_from_poles,
    lqr_chain_gains,
    paper_gains,
    pole_placement_gains,
)
from vsc.exceptions import GainError, ParameterError


def test_paper_convention_reproduces_section_v_gains():
    """CARE with Table I's weights in the 'paper' convention gives the printed gains."""
    g = paper_gains(2)
    for row in g.position:
        np.testing.assert_allclose(row, [3162.3, 1101.9, 192.0, 19.6], atol=0.051)
    for row in g.stiffness:
        np.testing.assert_allclose(row, [316.2, 25.1], atol=0.051)


def test_standard_convention_gives_literal_table_i_gains():
    """Q = diag(w, 0, ...), R = w_tau read literally: 1000, 464.7, 108.0, 14.7 and 100, 14.1."""
    g = care_gains(2, 1e6, 1e4, 1.0, convention="standard")
    np.testing.assert_allclose(g.position[0], [1000.0, 464.7, 108.0, 14.7], atol=0.051)
    np.testing.assert_allclose(g.stiffness[0], [100.0, 14.1], atol=0.051)


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.parametrize("ratio", [1e2, 1e5, 1e7])
def test_lqr_chain_solves_the_riccati_equation(order, ratio):
    """The gains are R⁻¹BᵀP with P the stabilizing CARE solution (residual ≈ 0)."""
    K = lqr_chain_gains(order, ratio, 1.0)
    A = np.eye(order, k=1)
    B = np.zeros((order, 1))
    B[-1] = 1
    Q = np.zeros((order, order))
    Q[0, 0] = ratio
    P = scipy.linalg.solve_continuous_are(A, B, Q, np.eye(1))
    residual = A.T @ P + P @ A - P @ B @ B.T @ P + Q
    assert np.max(np.abs(residual)) < 1e-6 * ratio
    np.testing.assert_allclose(K, (B.T @ P).ravel(), rtol=1e-12)
    # Butterworth pattern: P_0 = sqrt(w/R), poles on a circle of radius (w/R)^(1/2m)
    assert K[0] == pytest.approx(np.sqrt(ratio), rel=1e-9)
    closed = A - B @ K[None, :]
    np.testing.assert_allclose(np.abs(np.linalg.eigvals(closed)), ratio ** (1 / (2 * order)),
                               rtol=1e-6)


def test_pole_placement_places_the_poles():
    """The closed-loop chains have exactly the requested poles."""
    pos = [-2.0, -3.0 + 1j, -3.0 - 1j, -7.0]
    stf = [-4.0, -9.0]
    g = pole_placement_gains(3, pos, stf)
    pq, pk = g.poles()
    for j in range(3):
        np.testing.assert_allclose(np.sort_complex(pq[j]), np.sort_complex(pos), atol=1e-9)
        np.testing.assert_allclose(np.sort(pk[j].real), [-9.0, -4.0], atol=1e-9)


def test_gains_from_poles_matches_polynomial():
    """(s+1)(s+2)(s+3)(s+4) = s⁴ + 10 s³ + 35 s² + 50 s + 24."""
    np.testing.assert_allclose(gains_from_poles([-1, -2, -3, -4]), [24, 50, 35, 10])


def test_non_hurwitz_poles_are_refused():
    """A pole with a non-negative real part raises GainError carrying the poles."""
    with pytest.raises(GainError, match="not Hurwitz") as err:
        pole_placement_gains(2, [-1, -2, -3, 0.5], [-1, -1])
    assert any(p.real > 0 for p in err.value.poles)


def test_non_hurwitz_gains_are_refused():
    """Gains whose error polynomial is not Hurwitz raise GainError naming the joint."""
    with pytest.raises(GainError, match=r"position \(joint 1\)"):
        OuterLoopGains([[24, 50, 35, 10], [24, 50, -35, 10]], [[1, 2], [1, 2]])
    with pytest.raises(GainError, match="stiffness"):
        OuterLoopGains([[24, 50, 35, 10]], [[-1, 2]])


def test_bad_shapes_and_weights():
    """Wrong gain shapes, weights and conventions raise ParameterError saying what is valid."""
    with pytest.raises(ParameterError, match=r"shape \(n, 4\)"):
        OuterLoopGains([[1, 2, 3]], [[1, 2]])
    with pytest.raises(ParameterError, match="> 0"):
        care_gains(2, -1.0)
    with pytest.raises(ParameterError, match="convention"):
        care_gains(2, convention="matlab")
    with pytest.raises(ParameterError, match="conjugate"):
        gains_from_poles([-1 + 1j, -2, -3, -4])


def test_broadcast_to_joints():
    """One row of gains broadcasts to n joints; other mismatches are refused."""
    g = paper_gains(1).for_joints(7)
    assert g.position.shape == (7, 4) and g.stiffness.shape == (7, 2)
    with pytest.raises(ParameterError):
        paper_gains(2).for_joints(3)

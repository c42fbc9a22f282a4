"""The paper's closed-loop claims (Sec. IV-C, Sec. V), as properties of simulated runs.

Each run is short (about 1 s of simulated time) so the suite stays fast; the full
12 s Fig. 2 run with the same checks is ``scripts/reproduce_fig2.py``.
"""

import numpy as np
import pytest

import vsc
from vsc.control import (
    DynamicFeedbackLinearization,
    StaticFeedbackLinearization,
    initial_state,
    paper_gains,
    pole_placement_gains,
)
from vsc.control.error_dynamics import companion_matrix, predicted_errors
from vsc.control.linearization import Linearizer
from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.references import Polynomial, Sinusoid, Stack, StateVariableFilter, Sum
from vsc.simulation import simulate
from vsc.stiffness import AntagonisticStiffness

DURATION = 1.0


def q_refs(variant=0):
    if variant == 0:
        return Stack([
            Sum([StateVariableFilter(0.0, [(0.1, 0.5)], bandwidth=12.0, order=5),
                 Polynomial(0.0, 0.3, 0.5, 0.9)]),
            Sinusoid(0.4, 0.5, 0.0, 0.0),
        ])
    return Stack([Sinusoid(0.3, 0.8, 0.3, 0.1),
                  StateVariableFilter(0.0, [(0.2, -0.6)], bandwidth=9.0, order=5)])


def k_refs(variant=0):
    if variant == 0:
        return Stack([StateVariableFilter(50.0, [(0.2, 90.0)], bandwidth=10.0, order=3),
                      Sinusoid(30.0, 0.6, 0.0, 60.0)])
    return Stack([Sinusoid(25.0, 0.9, 1.0, 70.0),
                  StateVariableFilter(40.0, [(0.3, 85.0)], bandwidth=8.0, order=3)])


def run(plant, q_ref, k_ref, x0=None, controller=DynamicFeedbackLinearization, gains=None,
        **options):
    ctrl = controller(plant, q_ref, k_ref, gains)
    if x0 is None:
        x0 = initial_state(plant, q_ref, k_ref)
    options.setdefault("dt", 1e-3)
    return simulate(plant, ctrl, duration=DURATION, x0=x0, **options), ctrl


def test_tracking_is_exact_in_continuous_mode(two_link):
    """From the matching state, max |q − q_d| ≤ 1e-7 rad and max |k − k_d| ≤ 1e-6 N m/rad."""
    res, _ = run(two_link, q_refs(), k_refs())
    assert np.max(np.abs(res.q - res.q_des)) <= 1e-7
    assert np.max(np.abs(res.k - res.k_des)) <= 1e-6
    # the references really move: this is not a trivial rest state
    assert np.ptp(res.q_des[:, 0]) > 0.3 and np.ptp(res.k_des[:, 0]) > 20.0


def test_position_is_decoupled_from_stiffness(two_link):
    """The same q_d with two different k_d gives the same q (≤ 1e-8 rad)."""
    a, _ = run(two_link, q_refs(), k_refs(0))
    b, _ = run(two_link, q_refs(), k_refs(1))
    assert np.max(np.abs(a.k - b.k)) > 10.0
    assert np.max(np.abs(a.q - b.q)) <= 1e-8


def test_stiffness_is_decoupled_from_position(two_link):
    """The same k_d with two different q_d gives the same k (≤ 1e-8 N m/rad)."""
    a, _ = run(two_link, q_refs(0), k_refs())
    b, _ = run(two_link, q_refs(1), k_refs())
    assert np.max(np.abs(a.q - b.q)) > 0.3
    assert np.max(np.abs(a.k - b.k)) <= 1e-8


@pytest.mark.parametrize("gains", [paper_gains(2),
                                   pole_placement_gains(2, [-4, -5, -6, -7], [-8, -9])],
                         ids=["paper", "poles"])
def test_errors_follow_the_designed_poles(two_link, gains):
    """From a perturbed state the errors equal those of the linear system (33)–(34) (≤ 1e-6)."""
    q_ref, k_ref = q_refs(), k_refs()
    x0 = initial_state(two_link, q_ref, k_ref)
    x0[0:2] += [0.02, -0.01]
    x0[4:6] += [0.02, -0.01]
    x0[2:4] += [0.05, 0.0]
    x0[8:10] += [5.0, -3.0]
    res, ctrl = run(two_link, q_ref, k_ref, x0=x0, gains=gains)
    terms = Linearizer(two_link).terms(x0)
    qd, kd = ctrl.reference_derivatives(0.0)
    e0_q = qd[:4] - np.stack([terms.q, terms.dq, terms.ddq, terms.d3q])
    e0_k = kd[:2] - np.stack([terms.sigma, terms.dsigma])
    e_q, e_k = predicted_errors(gains, e0_q, e0_k, res.t)
    assert np.max(np.abs(e_q)) > 1e-3  # a real transient
    assert np.max(np.abs((res.q_des - res.q) - e_q)) <= 1e-6
    assert np.max(np.abs((res.k_des - res.k) - e_k)) <= 1e-6


def test_antagonistic_joint_tracks_position_and_joint_stiffness():
    """Static FL of an antagonistic (exponential) two-link arm tracks q_d and σ_d exactly."""
    arm = vsc.load_arm("two_link_planar")
    params = VsaParameters.from_file("two_link_planar", arm.n)
    model = AntagonisticStiffness("exponential", params.motor_inertia, params.motor_damping)
    plant = VariableStiffnessArm(arm, model, params)
    res, _ = run(plant, q_refs(), k_refs(), controller=StaticFeedbackLinearization)
    assert np.max(np.abs(res.q - res.q_des)) <= 1e-7
    assert np.max(np.abs(res.k - res.k_des)) <= 1e-6


def test_companion_matrix_has_the_gains_as_characteristic_polynomial():
    """eig(A_c) are the roots of λ⁴ + P3 λ³ + P2 λ² + P1 λ + P0 (eq. (33))."""
    g = paper_gains(1)
    eig = np.sort_complex(np.linalg.eigvals(companion_matrix(g.position[0])))
    np.testing.assert_allclose(eig, np.sort_complex(g.poles()[0][0]), rtol=1e-9)


PANDA_HOME = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def panda_refs(variant):
    home = np.array(PANDA_HOME)
    if variant == 0:
        q = Sum([Polynomial(home, home + 0.3, 0.1, 0.8),
                 Sinusoid(np.full(7, 0.05), 0.7, 0.0, 0.0)])
        k = Stack([StateVariableFilter(1500.0, [(0.2, 2200.0)], bandwidth=10.0, order=3)] * 4
                  + [Sinusoid(200.0, 0.5, 0.0, 500.0)] * 3)
    else:
        q = Sum([Polynomial(home, home - 0.2, 0.2, 0.9),
                 Sinusoid(np.full(7, 0.08), 0.4, 1.0, 0.0)])
        k = Stack([Sinusoid(400.0, 0.8, 0.0, 1200.0)] * 4
                  + [StateVariableFilter(600.0, [(0.3, 300.0)], bandwidth=8.0, order=3)] * 3)
    return q, k


def test_panda_tracks_and_decouples(panda):
    """On the 7-joint Panda: exact tracking, and q independent of k_d, k independent of q_d."""
    q0, k0 = panda_refs(0)
    q1, k1 = panda_refs(1)
    base, _ = run(panda, q0, k0)
    assert np.max(np.abs(base.q - base.q_des)) <= 1e-7
    assert np.max(np.abs(base.k - base.k_des)) <= 1e-6
    other_k, _ = run(panda, q0, k1)
    other_q, _ = run(panda, q1, k0)
    assert np.max(np.abs(other_k.k - base.k)) > 100.0
    assert np.max(np.abs(other_k.q - base.q)) <= 1e-8
    assert np.max(np.abs(other_q.q - base.q)) > 0.1
    assert np.max(np.abs(other_q.k - base.k)) <= 1e-8


def test_panda_errors_follow_the_designed_poles(panda):
    """On Panda, errors from a perturbed state follow the linear error dynamics (≤ 1e-6)."""
    q_ref, k_ref = panda_refs(0)
    n = panda.n
    x0 = initial_state(panda, q_ref, k_ref)
    x0[:n] += 0.01
    x0[2 * n:3 * n] += 0.01
    x0[4 * n:5 * n] += 50.0
    res, ctrl = run(panda, q_ref, k_ref, x0=x0)
    terms = Linearizer(panda).terms(x0)
    qd, kd = ctrl.reference_derivatives(0.0)
    e0_q = qd[:4] - np.stack([terms.q, terms.dq, terms.ddq, terms.d3q])
    e0_k = kd[:2] - np.stack([terms.sigma, terms.dsigma])
    e_q, e_k = predicted_errors(ctrl.gains, e0_q, e0_k, res.t)
    assert np.max(np.abs((res.q_des - res.q) - e_q)) <= 1e-6
    assert np.max(np.abs((res.k_des - res.k) - e_k)) <= 1e-6

"""The closed-loop eigenvalue analysis (vsc.simulation.analysis) and ``vsc poles``.

The one-sample map's Jacobian (central differences through the run's RK4) is checked
against an independent reference: the exact ZOH discretisation (``scipy.linalg.expm``) of
the continuous linearization of the plant, closed with the controller's own Jacobian.
"""

import numpy as np
import pytest
import scipy.linalg

from vsc.__main__ import main
from vsc.control import SampledDataController, compute_feedforward, initial_state
from vsc.exceptions import ParameterError
from vsc.references.analytic import Constant
from vsc.simulation.analysis import closed_loop_poles, internal_state, set_internal_state

T = 1e-3


def jacobian(f, z, h=1e-6):
    cols = []
    for i in range(z.size):
        dz = np.zeros_like(z)
        dz[i] = h * max(1.0, abs(z[i]))
        cols.append((f(z + dz) - f(z - dz)) / (2 * dz[i]))
    return np.array(cols).T


def expm_map(plant, controller, t, x):
    """The one-sample map's Jacobian from expm of the continuous linearization."""
    n = plant.n
    qd, kd = controller.reference_derivatives(t)
    ud = compute_feedforward(plant, qd, kd).input()
    A = jacobian(lambda y: plant.derivative(t, y, ud), x)
    B = jacobian(lambda v: plant.derivative(t, x, v), ud)
    G = np.zeros((8 * n, 8 * n))
    G[:6 * n, :6 * n], G[:6 * n, 6 * n:] = A, B
    E = scipy.linalg.expm(G * T)
    Phi, Gam = E[:6 * n, :6 * n], E[:6 * n, 6 * n:]
    w0 = internal_state(controller)

    def law(z):
        set_internal_state(controller, z[6 * n:])
        u = controller(t, z[:6 * n])
        return np.concatenate([u, internal_state(controller)])

    L = jacobian(law, np.concatenate([x, w0]))
    set_internal_state(controller, w0)
    Ku, Kw = L[:2 * n], L[2 * n:]
    top = np.hstack([Phi, np.zeros((6 * n, w0.size))]) + Gam @ Ku
    return np.vstack([top, Kw])


def test_one_sample_map_matches_the_exact_zoh_linearization(two_link):
    """At a set-point the central-difference map equals expm of the linearized loop."""
    c = SampledDataController(two_link, Constant([0.3, -0.5]), Constant([80.0, 150.0]), T)
    report = closed_loop_poles(two_link, c, control_period=T, substeps=8)
    x0 = initial_state(two_link, c.q_ref, c.k_ref, 0.0)
    reference = expm_map(two_link, c, 0.0, x0)
    ref_eig = np.linalg.eigvals(reference)
    for z in report.eigenvalues:
        assert np.min(np.abs(ref_eig - z)) < 1e-4 * max(abs(z), 1e-3)  # RK4 (8 steps) vs exact
    assert np.allclose(report.jacobian, reference, rtol=1e-4, atol=1e-4 * np.abs(reference).max())


def test_per_joint_design_is_not_its_poles_on_the_coupled_arm(two_link):
    """Issue 16's number: two-link, q = (0, 0), σ = (50, 60), T = 1 ms: −7.26 ± 38.1j."""
    c = SampledDataController(two_link, Constant([0.0, 0.0]), Constant([50.0, 60.0]), T)
    report = closed_loop_poles(two_link, c, control_period=T, substeps=4)
    lam = report.rates(report.others)
    slow = lam[np.argmax(lam.real)]
    assert -7.4 < slow.real < -7.1 and 37.5 < abs(slow.imag) < 38.5
    # the stiffness loop is decoupled: its poles are the designed ones
    assert report.stiffness_mismatch() < 1e-6
    assert report.designed.size == report.eigenvalues.size


def test_analysis_restores_the_internal_state_and_rejects_bad_options(two_link):
    """The controller's integrators are left as they were; bad periods are typed errors."""
    c = SampledDataController(two_link, Constant([0.0, 0.0]), Constant([50.0, 60.0]), T)
    c.internal_state = np.array([1e-3, -2e-3])
    closed_loop_poles(two_link, c, control_period=T, substeps=2)
    assert np.array_equal(c.internal_state, [1e-3, -2e-3])
    with pytest.raises(ParameterError, match="control_period"):
        closed_loop_poles(two_link, c, control_period=0.0)
    with pytest.raises(ParameterError, match="substeps"):
        closed_loop_poles(two_link, c, control_period=T, substeps=0)


def test_cli_poles_prints_true_and_designed(capsys):
    """``vsc poles`` prints both lists and the slowest rate; a continuous scenario: exit 2."""
    assert main(["poles", "fig2_digital", "--pose", "0", "0", "--stiffness", "50", "60"]) == 0
    out = capsys.readouterr().out
    assert "designed z" in out and "max Re lambda" in out
    assert main(["poles", "fig2"]) == 2
    assert "vsc: error:" in capsys.readouterr().err

"""The digital (sampled-data) controllers on mixed arms (issue 19).

Each joint's chain is designed on its own device (c B, c D_m and σ per joint), the
stiffness loop only on the joints whose u_k acts: a constant (series-elastic) joint's
design is the position chain alone. The claim about poles is checked on the TRUE plant:
the eigenvalues of the linearized one-sample map (:func:`vsc.simulation.analysis.
closed_loop_poles`) of a mixed 7-joint Panda and of the two-link mixed arm at seeded
random set-points, outside the stiffness loop within |z| ≤ e^{−20 T} (the coupled
design), the stiffness loop's the designed ones; then closed-loop runs from perturbed
starts, and the compiled loop against the Python one.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_mixed import mixed_plant, references

from vsc.control import (
    CoupledSampledDataController,
    SampledDataController,
    initial_state,
)
from vsc.exceptions import IncompatibleControllerError
from vsc.model import VariableStiffnessArm
from vsc.references.analytic import Constant
from vsc.scenario import bundled_scenarios, load_scenario
from vsc.simulation import simulate
from vsc.simulation.analysis import closed_loop_poles, fixed_states
from vsc.simulation.compiled import unsupported_reason
from vsc.stiffness import ConstantStiffness, PerJointStiffness, RigidJoint

T = 1e-3
BOUND = np.exp(-20.0 * T)
PANDA_EXPONENTIAL = ["direct"] * 4 + ["exponential"] * 3
PANDA_CONSTANT = ["direct"] * 4 + ["constant"] * 3
SAMPLED = {"mode": "sampled", "control_period": T, "dt": 2.5e-4, "sample_period": T}


def random_setpoint(plant, rng):
    """A pose in the joint limits and σ inside each variable joint's range (constants: k)."""
    low = np.maximum(plant.model.lowerPositionLimit, -np.pi)
    high = np.minimum(plant.model.upperPositionLimit, np.pi)
    q = low + (high - low) * rng.random(plant.n)
    k_low, k_high = plant.stiffness_bounds()
    k = k_low + (np.minimum(k_high, 3000.0) - k_low) * rng.uniform(0.2, 0.8, plant.n)
    return q, k


def check_bound(plant, q, k):
    """The coupled design's bound on the true plant; the stiffness loop's poles designed."""
    c = CoupledSampledDataController(plant, Constant(q), Constant(k), T)
    report = closed_loop_poles(plant, c, control_period=T)
    loops = int(np.count_nonzero(plant.stiffness.stiffness_inputs(plant.n)))
    assert report.designed_stiffness.size == 2 * loops
    assert report.fixed_states.size == 2 * (plant.n - loops)
    assert report.eigenvalues.size == 7 * plant.n - report.fixed_states.size
    assert np.all(np.abs(report.others) <= BOUND), (q, k, report.slowest_rate)
    assert report.stiffness_mismatch() <= 1e-2, (q, k, report.stiffness_mismatch())
    return report


def perturbed(plant, x0, rng, size=1e-3):
    """x_d(0) with the links moved by ±size [rad] (the constant joints' s stays k)."""
    x0 = np.array(x0, dtype=float)
    x0[:plant.n] += size * rng.choice([-1.0, 1.0], plant.n)
    return x0


def assert_backends_agree(plant, controller, x0, duration, **options):
    """The compiled and the Python loops: the same run to 1e-12 relative."""
    assert unsupported_reason(plant, controller) is None
    runs = {b: simulate(plant, controller, x0=x0, duration=duration, backend=b,
                        **{**SAMPLED, **options}) for b in ("compiled", "python")}
    fast, slow = runs["compiled"], runs["python"]
    assert fast.meta["backend"] == "compiled" and slow.meta["backend"] == "python"
    for name in ("q", "dq", "theta", "dtheta", "s", "ds", "tau", "u_k"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert np.max(np.abs(a - b)) <= 1e-12 * max(np.max(np.abs(b)), 1e-300), name
    return fast


# ------------------------------------------------------------------ poles on the true plant
def test_coupled_bound_on_a_mixed_panda():
    """Panda, joints 1–4 direct, 5–7 antagonistic exponential: a seeded random set-point."""
    plant = mixed_plant("panda", PANDA_EXPONENTIAL)
    check_bound(plant, *random_setpoint(plant, np.random.default_rng(19)))


def test_coupled_bound_on_a_panda_with_series_elastic_joints():
    """Panda, joints 1–4 direct, 5–7 constant: no stiffness loop there, s = k is no mode."""
    plant = mixed_plant("panda", PANDA_CONSTANT)
    report = check_bound(plant, *random_setpoint(plant, np.random.default_rng(23)))
    # the constant joints' (s, ṡ) rows are s⁺ = s + T ṡ, ṡ⁺ = ṡ: left out, z = 1 twice
    J = report.jacobian
    fixed = report.fixed_states
    n = plant.n
    assert np.array_equal(fixed, np.concatenate([4 * n + np.arange(4, 7),
                                                 5 * n + np.arange(4, 7)]))
    rows = J[fixed]
    rest = np.setdiff1d(np.arange(J.shape[0]), fixed)
    assert np.max(np.abs(rows[:, rest])) <= 1e-8
    np.testing.assert_allclose(rows[:, fixed], [[1, 0, 0, T, 0, 0], [0, 1, 0, 0, T, 0],
                                                [0, 0, 1, 0, 0, T], [0, 0, 0, 1, 0, 0],
                                                [0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 1]],
                               atol=1e-7)  # differences of s ≈ 60 over h = 1e-6


@pytest.mark.parametrize("kinds", [["exponential", "constant"], ["direct", "constant"],
                                   ["constant", "cubic"]])
def test_coupled_bound_on_two_link_mixed_arms(kinds):
    """Two-link arm, each pair of devices, three seeded random set-points."""
    plant = mixed_plant("two_link_planar", kinds)
    rng = np.random.default_rng(31)
    for _ in range(3):
        check_bound(plant, *random_setpoint(plant, rng))


def test_per_joint_design_on_a_mixed_arm_keeps_its_stiffness_poles():
    """The per-joint design: its stiffness loop only where u_k acts, at the designed poles."""
    plant = mixed_plant("two_link_planar", ["exponential", "constant"])
    q, k = random_setpoint(plant, np.random.default_rng(3))
    c = SampledDataController(plant, Constant(q), Constant(k), T)
    designed, stiff = c.designed_poles()
    assert designed.size == 5 * 2 + 2 and stiff.size == 2
    report = closed_loop_poles(plant, c, control_period=T)
    assert report.stiffness_mismatch() <= 1e-2
    assert report.spectral_radius < 1.0  # stable on this arm (not its designed poles)
    np.testing.assert_array_equal(report.fixed_states, fixed_states(plant))


# ------------------------------------------------------------------ closed-loop runs
def test_two_link_mixed_digital_tracks_as_the_single_model_digital_controller():
    """The bundled scenario (coupled law, fig2 references), 0.6 s: ≤ 1e-7 rad.

    fig2_digital (direct joints) reaches 1.1e-8 rad over 12 s and this arm 4.9e-8 rad
    (scripts/mixed_digital_numbers.py: the same 4.9e-8 rad and 0.074 N m/rad on joint 1
    as the all-antagonistic arm); joint 2's stiffness is its k throughout.
    """
    assert "two_link_mixed_digital" in bundled_scenarios()
    plant, controller, x0, options = load_scenario("two_link_mixed_digital").build()
    assert isinstance(controller, CoupledSampledDataController)
    res = simulate(plant, controller, x0=x0, **{**options, "duration": 0.6})
    assert res.meta["backend"] == "compiled"
    assert np.max(np.abs(res.q - res.q_des)) <= 1e-7
    assert np.max(np.abs(res.k[:, 0] - res.k_des[:, 0])) <= 0.1
    assert np.all(np.isnan(res.k_des[:, 1])) and np.all(res.u_k[:, 1] == 0.0)
    np.testing.assert_allclose(res.k[:, 1], 60.0, rtol=1e-12)


@pytest.mark.parametrize("kinds", [PANDA_EXPONENTIAL, PANDA_CONSTANT])
def test_mixed_panda_converges_from_a_perturbed_start(kinds):
    """Mixed Panda, moving references, links 1e-3 rad off: ≤ 1e-8 rad after 0.5 s."""
    plant = mixed_plant("panda", kinds)
    q_ref, k_ref = references(plant)
    c = CoupledSampledDataController(plant, q_ref, k_ref, T)
    x0 = perturbed(plant, initial_state(plant, q_ref, k_ref), np.random.default_rng(5))
    res = simulate(plant, c, x0=x0, duration=0.6, **SAMPLED)
    assert res.meta["backend"] == "compiled"
    err = np.max(np.abs(res.q - res.q_des), axis=1)
    assert err.max() <= 2e-3 and err[res.t >= 0.5].max() <= 1e-8


# ------------------------------------------------------------------ compiled = Python
def test_backends_agree_on_two_link_mixed_under_both_designs():
    """two_link_mixed_digital, perturbed start: the coupled and the per-joint laws."""
    plant, controller, x0, _ = load_scenario("two_link_mixed_digital").build()
    x0 = perturbed(plant, x0, np.random.default_rng(7))
    assert_backends_agree(plant, controller, x0, 0.1)
    per_joint = SampledDataController(plant, controller.q_ref, controller.k_ref, T)
    assert_backends_agree(plant, per_joint, x0, 0.1)


def test_backends_agree_on_a_mixed_panda_with_series_elastic_joints():
    """Panda, joints 5–7 constant, the coupled law from a perturbed start."""
    plant = mixed_plant("panda", PANDA_CONSTANT)
    q_ref, k_ref = references(plant)
    c = CoupledSampledDataController(plant, q_ref, k_ref, T)
    x0 = perturbed(plant, initial_state(plant, q_ref, k_ref), np.random.default_rng(9))
    assert_backends_agree(plant, c, x0, 0.03)


def test_backends_agree_with_the_observer_and_a_delay_on_a_mixed_arm():
    """two_link_mixed_digital with encoders only (observer) and a one-sample delay."""
    plant, controller, x0, _ = load_scenario("two_link_mixed_digital").build()
    x0 = perturbed(plant, x0, np.random.default_rng(13))
    res = assert_backends_agree(plant, controller, x0, 0.1,
                                sensing={"velocity": "none", "delay": 1})
    assert np.max(np.abs(res.q[-1] - res.q_des[-1])) <= 1e-3


# ------------------------------------------------------------------ refusals
def test_both_designs_refuse_rigid_joints_naming_them():
    """A joint without motor and spring has no chain to design on: refused, named."""
    base = mixed_plant("two_link_planar", ["exponential", "constant"])
    model = PerJointStiffness([(0, base.stiffness.joint_models[0]), (1, RigidJoint())])
    plant = VariableStiffnessArm(base.arm, model, base.params)
    q_ref, k_ref = references(plant)
    for law in (SampledDataController, CoupledSampledDataController):
        with pytest.raises(IncompatibleControllerError, match=r"rigid joints \['joint2'\]"):
            law(plant, q_ref, k_ref, T)


@pytest.mark.parametrize("form", ["single", "per joint"])
def test_an_arm_of_series_elastic_joints_is_the_position_chain_alone(form):
    """Every joint constant (single or per-joint form): no k_ref, no stiffness loop.

    The coupled design's bound on the true plant at a set-point (10 eigenvalues: the four
    fixed slots out), then both designs from a perturbed start, compiled = Python.
    """
    base = mixed_plant("two_link_planar", ["constant", "constant"])
    model = (ConstantStiffness([80.0, 60.0]) if form == "single" else
             PerJointStiffness([(0, ConstantStiffness(80.0)), (1, ConstantStiffness(60.0))]))
    plant = VariableStiffnessArm(base.arm, model, base.params)
    c = CoupledSampledDataController(plant, Constant([0.3, -0.2]), None, T)
    report = closed_loop_poles(plant, c, control_period=T)
    assert report.eigenvalues.size == 10 and report.designed_stiffness.size == 0
    assert np.all(np.abs(report.eigenvalues) <= BOUND), report.slowest_rate
    q_ref = references(plant)[0]
    x0 = perturbed(plant, initial_state(plant, q_ref, None), np.random.default_rng(17))
    for law in (CoupledSampledDataController, SampledDataController):
        res = assert_backends_agree(plant, law(plant, q_ref, None, T), x0, 0.05)
        assert np.all(res.u_k == 0.0)

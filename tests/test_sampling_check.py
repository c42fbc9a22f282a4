"""The pre-flight check of the sampling (vsc.control.sampling): modes, margin, refusal.

The elastic modes are checked against independent references: the roots of the one-joint
chain's characteristic polynomial (closed form) and the eigenvalues of the full
linearization of the chain (:func:`vsc.control.coupled_design.linearize_chain`) at
seeded random Panda poses. The refusal: a ZOH design at an aliasing period is refused
with one line naming the joint, the stiffness band and the periods that work, before the
controller is evaluated or anything is integrated or written; a period away from the
alias runs; a continuous law held there is warned about and runs.
"""

import importlib
import math
import warnings

import numpy as np
import pinocchio as pin
import pytest

from vsc.__main__ import main
from vsc.control import CoupledSampledDataController, MotorPDController, SampledDataController
from vsc.control.coupled_design import linearize_chain
from vsc.control.feedforward import initial_state
from vsc.control.sampling import (
    ALIAS_MARGIN,
    compute_elastic_modes,
    sampling_report,
)
from vsc.exceptions import SamplingAliasError, SamplingAliasWarning
from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.references.analytic import Constant
from vsc.simulation import simulate
from vsc.stiffness import DirectStiffness

simulate_module = importlib.import_module("vsc.simulation.simulate")

B_TWO_LINK = 6.6e-5  # Table I motor inertia [kg m²]


class _OneJoint:
    """An arm of one revolute joint: a point mass m_l at distance l (no gravity)."""

    joint_names = ("hinge",)

    def __init__(self, mass, length):
        model = pin.Model()
        joint = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "hinge")
        model.appendBodyToJoint(joint, pin.Inertia(mass, np.array([length, 0.0, 0.0]),
                                                   np.eye(3) * 1e-4), pin.SE3.Identity())
        model.gravity.setZero()
        self.model = model
        self.inertia = mass * length ** 2 + 1e-4


def one_joint_plant(mass=1.2, length=0.4, b=0.05, dm=0.05, dl=0.005):
    params = VsaParameters(motor_inertia=[b], motor_damping=[dm], link_damping=[dl],
                           stiffness_min=[10.0], stiffness_max=[2000.0])
    arm = _OneJoint(mass, length)
    return VariableStiffnessArm(arm, DirectStiffness(10.0, 2000.0), params), arm.inertia


def random_poses(plant, rng, count):
    low = np.maximum(plant.model.lowerPositionLimit, -np.pi)
    high = np.minimum(plant.model.upperPositionLimit, np.pi)
    return [low + (high - low) * rng.random(plant.n) for _ in range(count)]


def chain_modes(plant, q, sigma):
    """(ω, ζω) of the elastic pairs of linearize_chain at (q, θ = q, s = σ), ascending ω."""
    n = plant.n
    x = np.concatenate([q, np.zeros(n), q, np.zeros(n), sigma, np.zeros(n)])
    A, _ = linearize_chain(plant, x)
    lam = np.linalg.eigvals(A)
    pairs = lam[lam.imag > 1e-6 * np.abs(lam).max()]
    pairs = pairs[np.argsort(pairs.imag)]
    return pairs.imag, -pairs.real


# ------------------------------------------------------------------------------ the modes
@pytest.mark.parametrize("sigma", [15.0, 180.0, 1900.0])
def test_one_joint_mode_matches_closed_form(sigma):
    """ω² = σ (1/m + 1/B) exactly (undamped); ω and ζω against the quartic's roots."""
    plant, m = one_joint_plant()
    modes = compute_elastic_modes(plant, [0.3], [sigma])
    b, dm, dl = 0.05, 0.05, 0.005
    assert modes.frequencies[0, 0] == pytest.approx(math.sqrt(sigma * (1 / m + 1 / b)),
                                                    rel=1e-12)
    # det[(m s² + d_l s + σ)(b s² + d_m s + σ) − σ²] = s (m b s³ + ... ): its complex pair
    cubic = [m * b, m * dm + dl * b, sigma * (m + b) + dl * dm, sigma * (dl + dm)]
    roots = np.roots(cubic)
    pair = roots[np.argmax(roots.imag)]
    assert modes.frequencies[0, 0] == pytest.approx(abs(pair), rel=2e-3)
    assert modes.decay_rates[0, 0] == pytest.approx(-pair.real, rel=2e-2)
    assert modes.shares[0, 0] == pytest.approx(1.0)


def test_panda_modes_equal_the_undamped_chain_eigenvalues(panda):
    """Without damping and gravity, ω are the |Im λ| of the chain's linearization (random poses)."""
    params = panda.params
    bare = VariableStiffnessArm(
        panda.arm, DirectStiffness(params.stiffness_min, params.stiffness_max),
        VsaParameters(motor_inertia=params.motor_inertia, motor_damping=0.0 * params.motor_damping,
                      link_damping=0.0 * params.link_damping,
                      stiffness_min=params.stiffness_min, stiffness_max=params.stiffness_max))
    bare.model.gravity.setZero()
    rng = np.random.default_rng(16)
    for q in random_poses(bare, rng, 6):
        sigma = params.stiffness_min + (params.stiffness_max - params.stiffness_min) \
            * rng.random(bare.n)
        modes = compute_elastic_modes(bare, q, sigma)
        want, decay = chain_modes(bare, q, sigma)
        np.testing.assert_allclose(np.sort(modes.frequencies[0]), want, rtol=1e-8)
        np.testing.assert_allclose(decay, 0.0, atol=1e-6 * want.max())
        # one mode per joint: the assignment is a permutation of the eigenvalues
        assert np.all(modes.shares[0] > 1.0 / bare.n)


def test_panda_modes_near_the_full_chain_eigenvalues(panda):
    """With damping and gravity, ω to 5 % and ζω to 20 % of the chain's (random poses)."""
    params = panda.params
    rng = np.random.default_rng(61)
    for q in random_poses(panda, rng, 6):
        sigma = params.stiffness_min + (params.stiffness_max - params.stiffness_min) \
            * rng.random(panda.n)
        modes = compute_elastic_modes(panda, q, sigma)
        want, decay = chain_modes(panda, q, sigma)
        order = np.argsort(modes.frequencies[0])
        np.testing.assert_allclose(modes.frequencies[0, order], want, rtol=5e-2)
        np.testing.assert_allclose(modes.decay_rates[0, order], decay, rtol=0.2)


# ------------------------------------------------------------------------------ the margin
def alias_period(plant, q, sigma, j=1):
    """The period at which the first joint's mode sits exactly on ωT = 2πj."""
    w = compute_elastic_modes(plant, q, sigma).frequencies[0, 0]
    return 2.0 * math.pi * j / w


def test_report_band_and_periods(two_link):
    """The report's bands are the references' and its working periods keep ωT out of the margin."""
    q_ref, k_ref = Constant([0.3, 0.5]), Constant([60.0, 100.0])
    report = sampling_report(two_link, q_ref, k_ref, 0.0, 1.0, 5e-3)
    np.testing.assert_allclose(report.stiffness_band, [[60.0, 60.0], [100.0, 100.0]])
    w = report.frequency_band[:, 1]
    # light motors (B ≪ M_ii): the motor–spring mode √(σ/B), raised by the link's 1/M_ii
    ratio = w / (np.sqrt([60.0, 100.0]) / math.sqrt(B_TWO_LINK))
    assert np.all((ratio > 1.0) & (ratio < 1.01))
    assert report.aliased.tolist() == [False, True]  # 2π/(5 ms) = 1257 rad/s, σ = 100: 1231
    assert report.harmonic.tolist() == [0, 1]
    for lo, hi in [w_ for w_ in report.working_periods if w_[0] < 0.1]:
        for T in np.linspace(lo, min(hi, 0.1), 9)[1:]:
            phase = w * T
            j = np.maximum(np.rint(phase / (2 * math.pi)), 1)
            assert np.all(np.abs(phase - 2 * math.pi * j) >= ALIAS_MARGIN * (1 - 1e-9))
    assert report.working_periods[0][0] == 0.0
    assert report.describe_periods().startswith("T < ")


# ------------------------------------------------------------------------------ the refusal
def per_joint(plant, T, q=(0.3, 0.5), k=(100.0, 100.0)):
    return SampledDataController(plant, Constant(list(q)), Constant(list(k)), T)


def test_aliasing_period_refused_before_anything_runs(two_link, monkeypatch):
    """A ZOH design at ωT = 2π is refused naming the joint and band, before the law or the loop."""
    T = alias_period(two_link, [0.3, 0.5], [100.0, 100.0])
    c = per_joint(two_link, T)
    x0 = initial_state(two_link, c.q_ref, c.k_ref)

    def never(*args, **kwargs):
        raise AssertionError("evaluated before the pre-flight")

    monkeypatch.setattr(SampledDataController, "__call__", never)
    monkeypatch.setattr(simulate_module, "_run_sampled", never)
    monkeypatch.setattr(simulate_module, "_simulate_compiled", never)
    with pytest.raises(SamplingAliasError, match=r"joint 'joint1' at stiffness 100\.\.100 "
                       r"N m/rad .*periods that work for these references: T < ") as info:
        simulate(two_link, c, duration=0.1, x0=x0, mode="sampled", control_period=T)
    err = info.value
    assert err.joint == "joint1" and err.harmonic == 1
    assert err.stiffness == (100.0, 100.0)
    assert "\n" not in str(err)
    hi = err.working_periods[0][1]
    fastest = compute_elastic_modes(two_link, [0.3, 0.5], [100.0, 100.0]).frequencies.max()
    assert hi < T and hi == pytest.approx((2 * math.pi - ALIAS_MARGIN) / fastest)


def test_safe_period_accepted(two_link):
    """The same design at 1 ms (ωT ≈ 1.2) runs and tracks."""
    c = per_joint(two_link, 1e-3)
    x0 = initial_state(two_link, c.q_ref, c.k_ref)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SamplingAliasWarning)
        res = simulate(two_link, c, duration=0.05, x0=x0, mode="sampled", control_period=1e-3)
    assert res.max_error()["q"] < 1e-6


def test_lqr_design_tolerates_a_damped_alias(two_link):
    """The coupled LQR (α = 30 1/s) is not refused where the mode decays at ~35 1/s by itself."""
    T = alias_period(two_link, [0.3, 0.5], [100.0, 100.0])
    q_ref, k_ref = Constant([0.3, 0.5]), Constant([100.0, 100.0])
    c = CoupledSampledDataController(two_link, q_ref, k_ref, T)
    report = sampling_report(two_link, q_ref, k_ref, 0.0, 0.1, T)
    assert report.aliased.all() and report.decay_band.min() > c.decay_rate
    res = simulate(two_link, c, duration=0.1, x0=initial_state(two_link, q_ref, k_ref),
                   mode="sampled",
                   control_period=T)
    assert res.max_error()["q"] < 1e-6
    fast = CoupledSampledDataController(two_link, q_ref, k_ref, T, decay_rate=40.0)
    with pytest.raises(SamplingAliasError, match="joint 'joint1'"):
        simulate(two_link, fast, duration=0.1, x0=initial_state(two_link, q_ref, k_ref),
                 mode="sampled",
                 control_period=T)


def test_lqr_design_refused_on_the_lightly_damped_panda(panda):
    """On the Panda (ζω ≈ 0.1 1/s) the coupled design at an alias is refused.

    Measured there (docs/robustness.md): its gains grow ×45 and the loop is unstable.
    """
    q = [0.6, -0.3, 0.4, -1.8, 0.3, 1.9, 0.3]
    k = [1500.0] * 4 + [500.0] * 3
    T = alias_period(panda, q, k)
    c = CoupledSampledDataController(panda, Constant(q), Constant(k), T)
    with pytest.raises(SamplingAliasError, match=r"panda_joint1' at stiffness 1500\.\.1500"):
        simulate(panda, c, duration=5 * T, x0=initial_state(panda, c.q_ref, c.k_ref),
                 mode="sampled",
                 control_period=T)


def test_held_continuous_law_is_warned_and_runs(two_link):
    """motor_pd held at the alias gets a SamplingAliasWarning (one line) and still runs."""
    T = alias_period(two_link, [0.3, 0.5], [100.0, 100.0])
    q_ref, k_ref = Constant([0.3, 0.5]), Constant([100.0, 100.0])
    c = MotorPDController(two_link, q_ref, k_ref)
    with pytest.warns(SamplingAliasWarning, match="joint 'joint1'.*the held continuous law"):
        res = simulate(two_link, c, duration=0.05, x0=initial_state(two_link, q_ref, k_ref),
                       mode="sampled", control_period=T, dt=T / 20)
    assert res.t[-1] == pytest.approx(0.05)


def test_cli_refusal_writes_nothing(tmp_path, capsys):
    """`vsc simulate` at fig2 T = 5 ms (per-joint design): exit 1, one line, no output folder."""
    from vsc.scenario import bundled_scenario_path

    text = bundled_scenario_path("fig2_digital_per_joint").read_text()
    text = text.replace("control_period = 1e-3", "control_period = 5e-3") \
               .replace("sample_period = 1e-3", "sample_period = 5e-3")
    path = tmp_path / "fig2_5ms.toml"
    path.write_text(text)
    out = tmp_path / "out"
    code = main(["simulate", str(path), "--out", str(out), "--no-progress", "--no-html"])
    err = capsys.readouterr().err
    assert code != 0
    line = [s for s in err.splitlines() if "SamplingAlias" in s or "aliased" in s]
    assert len(line) == 1 and "N m/rad" in line[0] and "T < 4.4" in line[0], err
    assert not out.exists()


def test_stiffness_out_of_range_left_to_the_range_check(two_link):
    """σ_d beyond the device's range is reported by the range check, not as an alias."""
    from vsc.exceptions import StiffnessRangeError

    T = alias_period(two_link, [0.3, 0.5], [100.0, 100.0])
    c = per_joint(two_link, T, k=(100.0, 450.0))
    x0 = initial_state(two_link, c.q_ref, Constant([100.0, 100.0]))
    with pytest.raises(StiffnessRangeError):
        simulate(two_link, c, duration=0.1, x0=x0, mode="sampled", control_period=T)


def test_sweep_row_of_a_refused_run_is_failed_with_the_message():
    """A robustness-study run of the per-joint design moved to T = 5 ms is a failed row."""
    from vsc.sweep import load_study
    from vsc.sweep.runner import _tasks
    from vsc.sweep.worker import execute_run

    study = load_study("robustness")
    task = next(t for t in _tasks(study, iter(study.runs()))
                if t["scenario"]["controller"]["type"] == "sampled_data_per_joint")
    task["scenario"]["simulation"].update(control_period=5e-3, sample_period=5e-3)
    row = execute_run(task)
    assert row["status"] == "failed" and row["diverged"]
    assert row["error"].startswith("SamplingAliasError: sampled_data_per_joint at T = 5 ms")
    assert "periods that work for these references: T < " in row["error"]
    assert math.isnan(row["diverged_time"])

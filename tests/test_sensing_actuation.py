"""Actuator limits (saturation) and sensing of a closed-loop run, on both backends."""

from __future__ import annotations

import numpy as np
import pytest

from vsc.exceptions import ParameterError, ScenarioError, VsaFileError
from vsc.model import VsaParameters
from vsc.scenario import Scenario, load_scenario, read_toml_file
from vsc.simulation import simulate
from vsc.simulation.actuation import actuation_limits, saturate, saturation_summary

DURATION = 0.3
TORQUE_MAX = 0.5  # [N m]: below the fig2 feedforward's peak, so the motors saturate


def _built(name: str, duration: float = DURATION, **actuation):
    scenario = load_scenario(name).with_simulation(duration=duration)
    plant, controller, x0, options = scenario.build()
    options.update(actuation)
    return plant, controller, x0, options


def _check_recorded(results, limit: float) -> None:
    """Applied τ within the limit, equal to it where flagged, meta equal to the flags."""
    tau = results.tau
    flags = results.tau_saturated
    assert np.all(np.abs(tau) <= limit)
    assert flags.any()
    assert np.all(flags[np.abs(tau) == limit])  # every clipped sample is flagged
    if results.meta["control"]["mode"] == "sampled":  # the held input itself was clipped
        np.testing.assert_array_equal(np.abs(tau[flags]), limit)
    meta = results.meta["actuation"]
    dt = np.diff(results.t)
    seconds = (flags[:-1] * dt[:, None]).sum(axis=0)
    np.testing.assert_allclose(meta["tau_saturated_time"], seconds, rtol=0, atol=1e-12)
    np.testing.assert_allclose(meta["tau_saturated_percent"],
                               100.0 * seconds / results.duration, rtol=1e-12)
    some = (flags | results.u_k_saturated)[:-1].any(axis=1)
    assert results.meta["saturation_fraction"] == pytest.approx(
        float(some @ dt) / results.duration, abs=1e-12)
    assert meta["torque_max"] == [limit] * results.n
    assert meta["stiffness_input_max"] == [None] * results.n


@pytest.mark.parametrize("name", ["fig2_sampled", "fig2"])
def test_saturation_clips_exactly_and_backends_agree(name):
    """The applied τ is clip(τ_law, ±torque_max), flagged and timed; both backends agree."""
    plant, controller, x0, options = _built(name, torque_max=TORQUE_MAX)
    runs = {backend: simulate(plant, controller, x0=x0, backend=backend, **options)
            for backend in ("python", "compiled")}
    for results in runs.values():
        _check_recorded(results, TORQUE_MAX)
    a, b = runs["python"], runs["compiled"]
    assert np.mean(a.tau_saturated == b.tau_saturated) > 0.99
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-4)
    assert a.meta["actuation"]["tau_saturated_time"] == pytest.approx(
        b.meta["actuation"]["tau_saturated_time"], abs=3 * options.get("sample_period", 1e-3))


def test_sampled_saturation_is_the_held_input_clipped():
    """In sampled mode the held input is the law's output clipped once per period."""
    plant, controller, x0, options = _built("fig2_digital")
    free = simulate(plant, controller, x0=x0, backend="compiled", **options)
    limit = 0.9 * np.abs(free.tau).max(axis=0)
    limited = simulate(plant, controller, x0=x0, backend="compiled", torque_max=limit,
                       **options)
    # until the first saturated sample both runs are the same; there the law's output is
    # beyond the limit and the applied one is the clip of it
    first = int(np.argmax(limited.tau_saturated.any(axis=1)))
    assert limited.tau_saturated[first].any()
    np.testing.assert_allclose(limited.q[:first + 1], free.q[:first + 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(limited.tau[:first + 1],
                               np.clip(free.tau[:first + 1], -limit, limit), rtol=0, atol=1e-9)
    assert not free.tau_saturated.any()
    assert free.meta["actuation"]["torque_max"] == [None, None]


def test_unlimited_run_is_unchanged():
    """Limits of inf change nothing, bit for bit."""
    plant, controller, x0, options = _built("fig2_sampled", duration=0.05)
    a = simulate(plant, controller, x0=x0, backend="compiled", **options)
    b = simulate(plant, controller, x0=x0, backend="compiled", torque_max=np.inf,
                 stiffness_input_max=[np.inf, np.inf], **options)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert not b.tau_saturated.any() and not b.u_k_saturated.any()


def test_saturate_and_summary():
    """Saturation clips exactly; the summary weights each flag by its sample interval."""
    u = np.array([2.0, -3.0, 0.5, -0.1])
    u_max = np.array([1.0, 1.0, np.inf, 0.05])
    applied, flags = saturate(u, u_max)
    np.testing.assert_array_equal(applied, [1.0, -1.0, 0.5, -0.05])
    np.testing.assert_array_equal(flags, [True, True, False, True])
    t = np.array([0.0, 0.1, 0.3, 0.4])
    tau = np.array([[True, False], [True, True], [False, True], [True, True]])
    limits = actuation_limits(type("P", (), {"n": 2, "params": None})(), 1.0, None)
    out = saturation_summary(t, tau, np.zeros_like(tau), limits)
    np.testing.assert_allclose(out["tau_saturated_time"], [0.3, 0.3])
    np.testing.assert_allclose(out["tau_saturated_percent"], [75.0, 75.0])


def _vsa_with(tmp_path, **extra) -> str:
    from vsc.arm import load_vsa_file

    data = load_vsa_file("two_link_planar")
    data.update(extra)
    lines = [f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"'
             for k, v in data.items()]
    path = tmp_path / "limited.vsa.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_vsa_file_limits_are_the_defaults(tmp_path):
    """A VSA file's torque_max is the run's default limit; [actuation] overrides it."""
    path = _vsa_with(tmp_path, torque_max=0.7, stiffness_input_max=[1e6, 2e6])
    params = VsaParameters.from_file(path, 2)
    np.testing.assert_array_equal(params.torque_max, [0.7, 0.7])
    np.testing.assert_array_equal(params.stiffness_input_max, [1e6, 2e6])
    assert params.to_dict()["torque_max"] == [0.7, 0.7]
    _, data = read_toml_file(load_scenario("fig2_sampled").path)
    data["robot"]["vsa"] = path
    data["simulation"]["duration"] = 0.05
    plant, _, _, options = Scenario.from_dict(data).build()
    limits = actuation_limits(plant, options.get("torque_max"),
                              options.get("stiffness_input_max"))
    np.testing.assert_array_equal(limits.torque_max, [0.7, 0.7])
    data["actuation"] = {"torque_max": [0.4, float("inf")]}
    plant, _, _, options = Scenario.from_dict(data).build()
    limits = actuation_limits(plant, options.get("torque_max"))
    np.testing.assert_array_equal(limits.torque_max, [0.4, np.inf])
    np.testing.assert_array_equal(limits.stiffness_input_max, [1e6, 2e6])


def test_bad_limits_are_typed_errors(tmp_path):
    """Non-positive limits: VsaFileError in a file, ScenarioError in [actuation]."""
    with pytest.raises(VsaFileError, match="torque_max"):
        VsaParameters.from_file(_vsa_with(tmp_path, torque_max=-1.0), 2)
    _, data = read_toml_file(load_scenario("fig2").path)
    data["actuation"] = {"torque_max": 0.0}
    with pytest.raises(ScenarioError, match="actuation.torque_max"):
        Scenario.from_dict(data)
    data["actuation"] = {"torque_limit": 1.0}
    with pytest.raises(ScenarioError, match="torque_limit"):
        Scenario.from_dict(data)
    plant, controller, x0, options = _built("fig2", duration=0.01)
    with pytest.raises(ParameterError, match="torque_max"):
        simulate(plant, controller, x0=x0, torque_max=[1.0, -1.0], **options)


def test_saturation_flags_survive_save_and_load(tmp_path):
    """The flag arrays are written to the results file and read back as bool."""
    from vsc.simulation import Results

    plant, controller, x0, options = _built("fig2_sampled", duration=0.1,
                                            torque_max=TORQUE_MAX)
    results = simulate(plant, controller, x0=x0, backend="compiled", **options)
    path = results.save(tmp_path / "run.npz")
    back = Results.load(path)
    assert back.tau_saturated.dtype == bool
    np.testing.assert_array_equal(back.tau_saturated, results.tau_saturated)
    np.testing.assert_array_equal(back.u_k_saturated, results.u_k_saturated)


# --------------------------------------------------------------------------- sensing
SENSING = {"encoder_counts": 2 ** 14, "stiffness_noise": 0.5, "velocity": "difference",
           "velocity_filter": 2000.0, "delay": 1, "seed": 3}


class _Recording:
    """A controller that remembers the states it was evaluated at (delegates the law)."""

    def __init__(self, controller):
        self._controller = controller
        self.seen = []

    def __call__(self, t, x):
        self.seen.append(np.array(x, dtype=float))
        return self._controller(t, x)

    def __getattr__(self, name):
        return getattr(self._controller, name)


def test_controller_sees_quantised_noisy_state():
    """The law's q, θ are multiples of 2π/counts, its s is noisy; the log keeps the truth."""
    from vsc.simulation.sensing import SensingSettings

    plant, controller, x0, options = _built("fig2_digital", duration=0.05)
    recording = _Recording(controller)
    results = simulate(plant, recording, x0=x0, backend="python", sensing=SENSING, **options)
    seen = np.array(recording.seen[1:])  # the first call is simulate's check of u(t0, x0)
    n = plant.n
    quantum = 2 * np.pi / SENSING["encoder_counts"]
    for block in (seen[:, :n], seen[:, 2 * n:3 * n]):
        counts = block / quantum
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
    # the logged (true) positions are not on the grid
    assert np.abs(results.q / quantum - np.round(results.q / quantum)).max() > 0.1
    noise = seen[:, 4 * n:5 * n] - results.s[:seen.shape[0]]
    assert 0.3 < noise.std() < 0.7
    assert results.meta["sensing"] == to_meta(SensingSettings(**SENSING))


def to_meta(settings):
    from vsc.simulation.results import to_jsonable

    return to_jsonable(settings.describe())


def test_sensing_is_seeded_and_both_backends_agree():
    """Same seed: the same run, bit for bit; another seed differs; python == compiled."""
    # the per-joint law: with SENSING's delay the coupled one predicts in Python only
    plant, controller, x0, options = _built("fig2_digital_per_joint", duration=0.2)
    a = simulate(plant, controller, x0=x0, backend="compiled", sensing=SENSING, **options)
    b = simulate(plant, controller, x0=x0, backend="compiled", sensing=SENSING, **options)
    c = simulate(plant, controller, x0=x0, backend="compiled",
                 sensing={**SENSING, "seed": 4}, **options)
    p = simulate(plant, controller, x0=x0, backend="python", sensing=SENSING, **options)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert np.abs(a.tau - c.tau).max() > 1e-6
    np.testing.assert_allclose(p.q, a.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.tau, a.tau, rtol=0, atol=1e-9)


def _feedforward_sampled(duration: float):
    _, data = read_toml_file(load_scenario("fig2").path)
    data["controller"] = {"type": "feedforward"}
    data["simulation"] = {"duration": duration, "mode": "sampled", "control_period": 1e-3,
                          "sample_period": 1e-3, "dt": 2.5e-4}
    return Scenario.from_dict(data).build()


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_delay_of_one_sample_shifts_the_applied_input(backend):
    """Open loop: the input applied at t_j with delay 1 is the one computed at t_(j−1)."""
    plant, controller, x0, options = _feedforward_sampled(0.05)
    now = simulate(plant, controller, x0=x0, backend=backend, **options)
    late = simulate(plant, controller, x0=x0, backend=backend, sensing={"delay": 1},
                    **options)
    np.testing.assert_array_equal(late.tau[1:-1], now.tau[:-2])
    np.testing.assert_array_equal(late.u_k[1:-1], now.u_k[:-2])
    np.testing.assert_array_equal(late.tau[0], now.tau[0])
    assert np.abs(late.q - now.q).max() > 0.0


def test_velocity_estimate_is_the_filtered_difference():
    """The velocity estimate is the low-passed backward difference (scipy lfilter)."""
    from scipy.signal import lfilter

    from vsc.simulation.sensing import SensingSettings, measure, nb_measure, sensing_arrays

    n, dt, cutoff = 2, 1e-3, 300.0
    settings = SensingSettings(velocity="difference", velocity_filter=cutoff)
    t = np.arange(50) * dt
    positions = np.stack([np.sin(7 * t), np.cos(3 * t)], axis=1)
    for function in (measure, nb_measure):
        sense, _, estimate, *_ = sensing_arrays(settings, n, 0)
        out = []
        for j in range(t.size):
            x = np.zeros(6 * n)
            x[:n] = positions[j]
            x[n:2 * n] = [7 * np.cos(7 * t[j]), -3 * np.sin(3 * t[j])]
            xm = np.empty(6 * n)
            function(x, sense, np.zeros(n), estimate, dt, j == 0, xm)
            out.append(xm[n:2 * n].copy())
        out = np.array(out)
        a = np.exp(-cutoff * dt)
        raw = np.diff(positions, axis=0) / dt
        expected = lfilter([1 - a], [1, -a], raw, axis=0, zi=a * out[0][None, :])[0]
        np.testing.assert_allclose(out[1:], expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out[0], [7.0, 0.0])


def test_sensing_in_continuous_mode_is_refused():
    """Sensing needs sampled mode: SensingModeError / ScenarioError."""
    from vsc.exceptions import SensingModeError

    plant, controller, x0, options = _built("fig2", duration=0.01)
    with pytest.raises(SensingModeError, match="sampled"):
        simulate(plant, controller, x0=x0, sensing={"delay": 1}, **options)
    _, data = read_toml_file(load_scenario("fig2").path)
    data["sensing"] = {"encoder_counts": 4096}
    with pytest.raises(ScenarioError, match="sampled"):
        Scenario.from_dict(data)
    _, data = read_toml_file(load_scenario("fig2_digital").path)
    data["sensing"] = {"encoder_counts": 0}
    with pytest.raises(ScenarioError, match="sensing.encoder_counts"):
        Scenario.from_dict(data)
    data["sensing"] = {"velocity": "observer"}
    with pytest.raises(ScenarioError, match="velocity"):
        Scenario.from_dict(data)
    data["sensing"] = {"encoder_counts": 4096, "seed": 2}
    assert Scenario.from_dict(data).build()[3]["sensing"] == {"encoder_counts": 4096,
                                                              "seed": 2}


# ---------------------------------------------------------------------- time scaling
def test_time_scaled_derivatives_match_finite_differences():
    """TimeScaled: value q(t/λ), derivative k = λ^-k q^(k)(t/λ) (central differences)."""
    from vsc.references import TimeScaled, reference_from_dict
    from vsc.references._grid import evaluate_on_grid

    controller = _built("fig2", duration=0.01)[1]
    ref, factor, h = controller.q_ref, 1.7, 1e-5
    scaled = TimeScaled(ref, factor)
    assert scaled.smoothness == ref.smoothness
    for t in (0.3, 1.1, 4.9, 15.0):
        rows = scaled.evaluate(t, 4)
        np.testing.assert_allclose(rows[0], ref(t / factor), rtol=0, atol=1e-15)
        ahead, behind = scaled.evaluate(t + h, 4), scaled.evaluate(t - h, 4)
        for k in range(1, 5):
            difference = (ahead[k - 1] - behind[k - 1]) / (2 * h)
            np.testing.assert_allclose(rows[k], difference, rtol=1e-5,
                                       atol=1e-6 * max(1.0, np.abs(rows[k]).max()))
        np.testing.assert_allclose(evaluate_on_grid(scaled, np.array([t]), 4)[0], rows,
                                   rtol=1e-13, atol=1e-13)
    again = reference_from_dict(scaled.describe())
    np.testing.assert_array_equal(again.evaluate(2.0, 4), scaled.evaluate(2.0, 4))


TIME_SCALED_TORQUE = 2.7  # [N m]: above gravity's 2.49 N m, below fig2's peak 3.02 N m


def test_time_scale_is_the_smallest_that_fits():
    """λ keeps max |τ_d| <= torque_max on the slowed grid; λ (1 − ε) does not."""
    from vsc.control import compute_feedforward
    from vsc.references import TimeScaled
    from vsc.simulation.integrators import sample_grid
    from vsc.simulation.time_scaling import feedforward_peaks, find_time_scale

    controller = _built("fig2", duration=0.01)[1]
    model, q_ref, k_ref = controller.plant, controller.q_ref, controller.k_ref
    duration, period = 4.0, 1e-3
    scale = find_time_scale(model, q_ref, k_ref, duration, period, TIME_SCALED_TORQUE)
    assert 1.0 < scale.factor < 2.0
    assert scale.peak_tau.max() <= TIME_SCALED_TORQUE
    assert scale.peak_tau.max() == pytest.approx(TIME_SCALED_TORQUE, rel=1e-4)
    slower = scale.factor * (1 - 1e-3)
    grid = sample_grid(0.0, slower * duration, period)
    assert feedforward_peaks(model, q_ref, k_ref, grid, slower)[0].max() > TIME_SCALED_TORQUE
    # the compiled peaks are those of compute_feedforward on the TimeScaled references
    q_s, k_s = TimeScaled(q_ref, scale.factor), TimeScaled(k_ref, scale.factor)
    grid = sample_grid(0.0, scale.factor * duration, period)
    peak_tau, _ = feedforward_peaks(model, q_ref, k_ref, grid, scale.factor)
    row = int(np.argmax(np.abs([compute_feedforward(model, q_s.evaluate(t, 4),
                                                    k_s.evaluate(t, 2), t).tau[0]
                                for t in grid[::50]])))
    t = grid[::50][row]
    assert abs(compute_feedforward(model, q_s.evaluate(t, 4), k_s.evaluate(t, 2), t).tau[0]) \
        <= peak_tau[0] + 1e-12


def test_time_scaling_fails_when_gravity_alone_exceeds_the_limit():
    """A torque limit below the static gravity torque: TimeScalingError at the cap."""
    from vsc.exceptions import TimeScalingError
    from vsc.simulation.time_scaling import find_time_scale

    controller = _built("fig2", duration=0.01)[1]
    with pytest.raises(TimeScalingError, match="static load") as info:
        find_time_scale(controller.plant, controller.q_ref, controller.k_ref, 1.0, 1e-3, 2.0)
    assert info.value.cap == 100.0
    assert info.value.peak_tau[0] > 2.0


def test_scenario_time_scaling_slows_the_run_and_cli_reports_it(tmp_path, capsys):
    """[actuation] time_scaling: duration × λ, references slowed, meta and CLI say λ."""
    from vsc.__main__ import main
    from vsc.scenario import run_scenario

    _, data = read_toml_file(load_scenario("fig2").path)
    data["simulation"]["duration"] = 1.0
    data["actuation"] = {"torque_max": TIME_SCALED_TORQUE, "time_scaling": True}
    scenario = Scenario.from_dict(data)
    plant, controller, x0, options = scenario.build()
    factor = controller.q_ref.factor
    assert options["duration"] == pytest.approx(factor)
    assert "time_scaling" not in options
    results = run_scenario(scenario, built=(plant, controller, x0, options))
    assert results.meta["time_scaling"]["factor"] == factor
    assert results.duration == pytest.approx(factor)
    path = tmp_path / "scaled.toml"
    path.write_text(load_scenario("fig2").path.read_text()
                    + f"\n[actuation]\ntorque_max = {TIME_SCALED_TORQUE}\n"
                      "time_scaling = true\n")
    rc = main(["simulate", str(path), "--no-html", "--no-plot", "--no-progress",
               "--duration", "1.0", "--out", str(tmp_path / "out")])
    assert rc == 0
    assert f"λ = {factor:.6g}" in capsys.readouterr().err


def test_continuous_flags_count_the_integrator_stages():
    """Continuous fig2 at 2.7 N m: a stage clips at 3.12 s while no sample reaches the limit."""
    plant, controller, x0, options = _built("fig2", duration=3.2)
    runs = [simulate(plant, controller, x0=x0, backend=backend, torque_max=2.7, **options)
            for backend in ("compiled", "python")]
    for results in runs:
        assert np.abs(results.tau).max() < 2.7
        flagged = results.t[results.tau_saturated[:, 0]]
        assert flagged.size >= 1 and np.all(np.abs(flagged - 3.12) < 0.01)
        assert results.meta["actuation"]["tau_saturated_time"][0] == pytest.approx(
            (results.t[1] - results.t[0]) * flagged.size)
    np.testing.assert_array_equal(runs[0].tau_saturated, runs[1].tau_saturated)


def test_time_scaling_without_a_limit_is_a_scenario_error():
    """time_scaling = true with unlimited motors: ScenarioError at actuation.time_scaling."""
    _, data = read_toml_file(load_scenario("fig2").path)
    data["actuation"] = {"time_scaling": True}
    with pytest.raises(ScenarioError, match="actuation.time_scaling.*torque_max"):
        Scenario.from_dict(data).build()

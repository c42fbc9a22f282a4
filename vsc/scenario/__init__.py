"""Scenario files: one TOML file describes a whole closed-loop run.

A scenario names the robot, its stiffness model, the controller and its gains, the
references and the simulation settings. :func:`load_scenario` reads and checks a file
(or a bundled scenario by name, see :func:`bundled_scenarios`), :meth:`Scenario.build`
turns it into a plant, a controller, an initial state and the keyword arguments of
:func:`vsc.simulation.simulate`, and :func:`run_scenario` runs it.

Every unknown key is refused with the nearest valid key suggested, every wrong type or
value names the file and the dotted key (and its line where it can be found), and a TOML
syntax error reports the file and line. docs/scenarios.md holds the same reference with
examples.

Schema (every key, its type, default and units)
-----------------------------------------------

Top level:

- ``name`` (string, default: the file's stem): short name, used for the default output
  folder of ``vsc simulate``.
- ``description`` (string, default ``""``): one line shown by ``vsc scenarios``.

``[robot]``:

- ``source`` (string, required): a bundled robot name (``two_link_planar``), an
  example-robot-data arm (``panda``, ``ur5``, ... see ``vsc robots``) or a URDF path
  (relative paths are relative to the scenario file).
- ``lock`` (list of strings, default: the robot's default locks, e.g. Panda's fingers):
  joints to lock at their neutral position.
- ``vsa`` (string or table, default: the robot's own ``robots/<name>.vsa.toml``): the
  variable-stiffness parameters (motor inertia B [kg m²], motor damping D_m and link
  damping D_l [N m s/rad], stiffness range [N m/rad]); a bundled name, a path to a
  ``.vsa.toml`` file (relative to the scenario file), or an inline table with the keys of
  such a file.
- ``allow_external_meshes`` (bool, default false): read mesh files outside the URDF's
  folder tree and its package folders (see :func:`vsc.arm.load_arm`); meshes are
  embedded into the shareable ``animation.html``.

``[stiffness]`` (the stiffness model of every joint, see :mod:`vsc.stiffness`):

- ``model`` (string, default ``"direct"``): ``"constant"`` (SEA, eqs. (1)–(2)),
  ``"direct"`` (k = τ_k, eq. (6)), ``"second_order"`` or its synonym ``"preload"``
  (eq. (17) with the built-in :class:`~vsc.stiffness.PreloadMechanism`) or
  ``"antagonistic"`` (appendix, eqs. (36)–(41)).
- ``stiffness_min``, ``stiffness_max`` (number or per-joint list [N m/rad], default: the
  VSA file's range; for ``antagonistic`` the transmission's own range): the valid joint
  stiffness (not for ``constant``).
- ``constant``: ``k`` (number or list [N m/rad], default: the VSA file's
  ``stiffness_nominal``).
- ``second_order``/``preload``: ``inertia`` J_k (1e-6), ``damping`` c_k (2e-5),
  ``reaction`` ε (0.5), numbers or per-joint lists in the k coordinate's units (see
  :class:`~vsc.stiffness.PreloadMechanism`).
- ``antagonistic``: ``transmission`` (``"exponential"`` (default), ``"quadratic"``,
  ``"cubic"`` or ``"qbmove"``) and that transmission's constants (numbers or per-joint
  lists; defaults of :mod:`vsc.stiffness.antagonistic` and :mod:`vsc.stiffness.qbmove`):
  exponential ``a, b, c, d``; quadratic ``a1, a2, b1, b2``; cubic
  ``a1, a2, a3, b1, b2, b3``; qbmove ``k, a`` (the qbmove's sinh springs, use with
  ``[robot] vsa = "qbmove"``). The actuators' inertia and
  damping are the VSA file's ``motor_inertia`` and ``motor_damping``.
- ``joints`` (a mixed arm, :class:`~vsc.stiffness.PerJointStiffness`): one table per
  joint, ``[stiffness.joints.<URDF joint name>]`` (or the joint's index in q order,
  ``[stiffness.joints.0]``; a name wins), each with its own ``model`` and that model's
  keys above (numbers for its one joint; VSA defaults are that joint's entries). The
  other keys of ``[stiffness]``, if any, are the model of the joints not listed (its
  ``model`` is then required); without them every joint must be listed.
  ``references.k`` still has one entry per joint: those of constant-stiffness joints are
  not used (their stiffness is their ``k``; their ``k_des`` is logged as NaN). Rigid
  joints (no motor, no spring) are not supported yet.

``[controller]``:

- ``type`` (string, default ``"dynamic_fl"``): a key of :data:`vsc.control.CONTROLLERS`:
  ``"dynamic_fl"`` (Sec. IV-B, needs ``direct``), ``"static_fl"`` (Sec. IV-A: constant,
  second-order and antagonistic models), ``"motor_pd"`` (motor PD + feedforward
  baseline), ``"feedforward"`` (Sec. III, open loop), ``"sampled_data"`` (the digital
  controller of :class:`vsc.control.CoupledSampledDataController`, designed on the
  coupled arm; the ``fig2_digital`` and ``panda_digital`` scenarios) and
  ``"sampled_data_per_joint"`` (:class:`vsc.control.SampledDataController`, per joint;
  the ``*_digital_per_joint`` scenarios): every model with a stiffness
  input, ``mode = "sampled"`` only, designed for ``[simulation] control_period``.
- ``gains`` (feedback-linearizing controllers only; default ``"paper"``): ``"paper"``
  (the Sec. V gains, CARE with Table I's weights), or a table
  ``{method = "care", w_q = 1e6, w_k = 1e4, w_tau = 1.0, convention = "paper"}``
  (weights in [rad⁻¹], [rad N⁻¹ m⁻¹], [N⁻¹ m⁻¹]; ``convention`` ``"paper"`` or
  ``"standard"``, see :mod:`vsc.control.gains`), or
  ``{method = "poles", position = [4 poles], stiffness = [2 poles]}`` (poles in [rad/s]:
  numbers or strings such as ``"-3+1j"``; complex ones in conjugate pairs; a list of n
  such lists gives per-joint poles).
- Any other key is passed to the controller as a keyword argument; ``motor_pd`` takes
  ``kp`` [N m/rad], ``kd`` [N m s/rad] (numbers or per-joint lists),
  ``motor_bandwidth`` [rad/s] (300), ``motor_damping_ratio`` (1),
  ``stiffness_bandwidth`` [rad/s] (50), ``stiffness_damping_ratio`` (1), and ``adapt``
  (as ``sampled_data``'s below, sampled mode only: the feedforward's model carries the
  estimate);
  ``sampled_data`` takes ``decay_rate`` [1/s] (30), ``weights`` (five LQR weights,
  default [1, 0, 0, 0, 10]), ``schedule_step`` [s] (0.01), ``stiffness_gains`` and
  ``control_period``, and ``adapt`` (a list of names: ``["payload"]`` estimates a payload's
  mass and centre of mass on the last link online and the controller's model follows
  it, :mod:`vsc.control.adaptation`; with ``adapt_every`` [samples] (10),
  ``adapt_filter_bandwidth`` [1/s] (5), ``adapt_forgetting_time`` [s] (none) and
  ``adapt_mass_max`` [kg]; docs/adaptive.md); ``sampled_data_per_joint`` takes
  ``link_poles`` (two poles [1/s], default [-60, -90]),
  ``motor_poles`` ([-500, -700]), ``integrator_pole`` (-30), ``stiffness_gains``
  ([P_k0, P_k1] = [316.2, 25.1], the paper's) and ``control_period`` [s] (default: the
  ``[simulation]`` one; another value is refused when the run starts).

``[references]`` (tables of :func:`vsc.references.reference_from_dict`, e.g.
``{type = "filtered_steps", initial = 0.0, steps = [[1.0, 0.5]], bandwidth = 10.0,
order = 5}``; see :mod:`vsc.references.factory` for every type):

- ``q`` (required): desired link positions q_d(t) [rad], C⁴ (4 derivatives); either a
  list of per-joint tables (``[[references.q]]`` blocks, stacked in joint order; a table
  may also cover several joints) or one table for all joints (a one-component table is
  repeated for every joint).
- ``k`` (required unless the model is ``constant``, where it must be absent): desired
  joint stiffness σ_d(t) [N m/rad], C² (2 derivatives); same forms.

``[simulation]`` (the arguments of :func:`vsc.simulation.simulate`):

- ``duration`` (number [s], required, > 0).
- ``mode`` (``"continuous"`` (default) or ``"sampled"``: zero-order hold).
- ``control_period`` (number [s], default 1e-3): hold interval of sampled mode.
- ``integrator`` (``"rk4"`` (default) or a scipy method ``"RK45"``, ``"DOP853"``,
  ``"Radau"``, ``"LSODA"``).
- ``dt`` (number [s], default: chosen from the plant's fastest mode): RK4 step.
- ``rtol``, ``atol`` (numbers, default 1e-10): tolerances of the scipy methods.
- ``sample_period`` (number [s], default 1e-3 s, or ``control_period`` when sampled):
  logging interval.

``[initial]``:

- ``from_reference`` (bool, default true): start at x_d(0), the state from which the
  feedforward reproduces the references exactly (:func:`vsc.control.initial_state`).
  With false, start at rest in the static equilibrium of ``q`` and ``k``.
- ``q`` (number or list [rad]; required when ``from_reference = false``): initial link
  positions.
- ``k`` (number or list [N m/rad], default: the VSA file's ``stiffness_nominal``; only
  with ``from_reference = false``): initial joint stiffness.
- ``perturbation`` (number or list [rad], default 0): added to the initial link
  positions q (θ, s and all rates unchanged), to show the error decay of eqs. (33)–(34).

``[plant]`` (optional: model error; the simulated arm differs from the controller's model,
see :func:`vsc.model.perturbed_plant`). The controller is designed on the nominal arm
(``[robot]``, ``[stiffness]``); the simulation integrates a copy with these scale factors
(numbers for every joint/link, or per-joint lists), and the initial state is computed on
that simulated arm (x_d(0) of its own feedforward, or its own static equilibrium):

- ``link_mass`` (default 1, > 0): scales each link's mass and its whole inertia.
- ``link_inertia`` (default 1, > 0): scales each link's rotational inertia about its
  centre of mass once more.
- ``motor_inertia``, ``motor_damping``, ``link_damping`` (default 1; > 0, >= 0, >= 0):
  scale B, D_m, D_l of the VSA parameters.
- ``payload`` (number [kg], default 0): a point mass on the last link, at
  ``payload_position`` (3 numbers [m] in the last joint's frame; default: the last link's
  centre of mass).
- ``com_shift`` (3 numbers [m], or a list of n such lists; default 0): displacement of
  each link's centre of mass in its joint's frame.
- ``stiffness`` (default 1, > 0): scales the device's stiffness map f(s) (springs whose
  stiffness constant differs from the data sheet, the mechanism as modelled): the true
  elastic torque is c φ and the true joint stiffness c σ; its valid range scales too.

``[actuation]`` (optional: what the motors can do, see :mod:`vsc.simulation.actuation`;
both modes). The applied input is saturated; the results log where (``tau_saturated``,
``u_k_saturated``) and ``meta["actuation"]`` how long:

- ``torque_max`` (number or list [N m], > 0, ``inf`` unlimited; default: the VSA file's
  ``torque_max``, else unlimited): |τ| limit of each motor.
- ``stiffness_input_max`` (number or list in the units of u_k, > 0; default: the VSA
  file's, else unlimited): |u_k| limit.
- ``time_scaling`` (boolean, default false): slow the references uniformly,
  q_d(t/λ) and σ_d(t/λ) (:class:`vsc.references.TimeScaled`), by the smallest λ >= 1
  that keeps the Sec. III feedforward within the limits on the run's sample grid
  (:func:`vsc.control.time_scaling.find_time_scale`); the duration becomes λ times
  ``[simulation] duration``. ``meta["time_scaling"]`` records λ;
  :class:`~vsc.exceptions.TimeScalingError` if λ = 100 does not suffice.

``[sensing]`` (optional, ``mode = "sampled"`` only: what the controller sees at its
control instants, see :mod:`vsc.simulation.sensing`; the plant integrates the true state):

- ``encoder_counts`` (integer >= 256, default: exact): counts per revolution of the q and
  θ encoders (positions quantised to 2π/counts [rad]; fewer counts are refused: the
  quantum would exceed the tracking errors, see
  :data:`vsc.simulation.sensing.MIN_ENCODER_COUNTS`).
- ``stiffness_noise`` (number >= 0, default 0): standard deviation of Gaussian noise on
  the measured stiffness slot s [N m/rad for linear springs].
- ``velocity`` (``"true"`` (default), ``"difference"`` or ``"none"``): velocities as
  they are, a backward difference of the measured positions through a first-order
  low-pass, or none at all (positions only: the ``sampled_data`` controller's observer
  estimates the rest, :mod:`vsc.control.observer`; other controllers refuse it).
- ``velocity_filter`` (number [rad/s] > 0, default inf: no filter): that low-pass's
  cut-off.
- ``delay`` (integer >= 0, default 0): computation delay in control periods; it must be
  shorter than the run (fewer periods than ``duration / control_period``). The
  ``sampled_data`` controller compensates it (it predicts its state over the inputs
  already sent); the others only endure it.
- ``seed`` (integer >= 0, default 0): seed of the noise.
"""

from __future__ import annotations

from vsc.scenario.catalogue import bundled_scenario_path, bundled_scenarios
from vsc.scenario.checker import _is_path  # noqa: F401 - used by vsc.sweep.study
from vsc.scenario.loading import load_scenario, read_toml_file  # noqa: F401 - vsc.sweep.study
from vsc.scenario.run import run_scenario, time_scaling_of  # noqa: F401 - vsc.__main__
from vsc.scenario.scenario import Scenario
from vsc.scenario.schema import CONTROLLER_GAIN_METHODS, STIFFNESS_MODELS

__all__ = [
    "CONTROLLER_GAIN_METHODS",
    "STIFFNESS_MODELS",
    "Scenario",
    "bundled_scenario_path",
    "bundled_scenarios",
    "load_scenario",
    "run_scenario",
]

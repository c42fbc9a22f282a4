"""Tests of vsc._validation: the public API refuses wrong arguments with typed errors."""

from __future__ import annotations

import numpy as np
import pytest

import vsc
from vsc._validation import as_float_array, as_int, as_real, as_vector
from vsc.control import CONTROLLERS, care_gains, initial_state, paper_gains
from vsc.exceptions import (
    ArgumentTypeError,
    ModelTypeError,
    ParameterError,
    ShapeError,
)
from vsc.model import VariableStiffnessArm, VsaParameters
from vsc.scenario import load_scenario
from vsc.stiffness import DirectStiffness


@pytest.fixture(scope="module")
def fig2():
    """(plant, controller, x0, options) of the bundled fig2 scenario."""
    return load_scenario("fig2").build()


def test_vsc_error_is_importable_from_the_package():
    """``vsc.VscError`` is the base of every typed error and part of ``__all__``."""
    assert "VscError" in vsc.__all__
    assert issubclass(ArgumentTypeError, vsc.VscError) and issubclass(ArgumentTypeError,
                                                                      TypeError)


@pytest.mark.parametrize("value", ["1.0", True, None, {"a": 1}, [1.0, "x"], [1.0, False],
                                   np.array(["1"]), 1 + 2j])
def test_as_float_array_refuses_non_numbers(value):
    """Strings, booleans, None, tables and complex numbers are refused, not converted."""
    with pytest.raises(ParameterError, match="must be a number or an array of numbers"):
        as_float_array("x", value)


def test_as_float_array_keeps_numbers():
    """Numbers, nested lists of numbers and real arrays pass unchanged in value."""
    np.testing.assert_array_equal(as_float_array("x", [[1, 2.5], [3, 4]]), [[1, 2.5], [3, 4]])
    assert as_float_array("x", np.int64(3)) == 3.0
    np.testing.assert_array_equal(as_vector("x", [1, 2], 2), [1.0, 2.0])


@pytest.mark.parametrize("fn, value", [(as_real, "1"), (as_real, True), (as_real, None),
                                       (as_real, float("nan")), (as_int, "2"), (as_int, 2.5),
                                       (as_int, True)])
def test_scalar_checks_refuse(fn, value):
    """as_real and as_int refuse strings, booleans, None and non-finite or fractional values."""
    with pytest.raises(ParameterError):
        fn("v", value, 1) if fn is as_int else fn("v", value)


def _arm():
    return vsc.load_arm("two_link_planar")


@pytest.mark.parametrize("call, error, match", [
    (lambda p, c, x: VariableStiffnessArm("two_link_planar", DirectStiffness(10, 100),
                                          VsaParameters.from_file("two_link_planar")),
     ModelTypeError, r"got a str.*vsc.load_arm\('two_link_planar'\)"),
    (lambda p, c, x: VariableStiffnessArm(None, DirectStiffness(10, 100),
                                          VsaParameters.from_file("two_link_planar")),
     ModelTypeError, "got a NoneType"),
    (lambda p, c, x: vsc.simulate(None, c, duration=0.01, x0=x), ArgumentTypeError,
     "plant: got NoneType"),
    (lambda p, c, x: vsc.simulate("two_link_planar", c, duration=0.01, x0=x), ArgumentTypeError,
     r"plant: got str.*vsc.load_arm\('two_link_planar'\)"),
    (lambda p, c, x: vsc.simulate(_arm(), c, duration=0.01, x0=x), ArgumentTypeError,
     "an Arm: wrap it as VariableStiffnessArm"),
    (lambda p, c, x: vsc.simulate(p, None, duration=0.01, x0=x), ArgumentTypeError,
     "controller: got None"),
    (lambda p, c, x: vsc.simulate(p, c, duration=0.01, x0=None), ArgumentTypeError,
     r"x0: got NoneType.*shape \(12,\)"),
    (lambda p, c, x: vsc.simulate(p, c, duration=0.01, x0=list(x)[:5]), ShapeError,
     r"x0 has shape \(5,\): expected \(12,\)"),
    (lambda p, c, x: vsc.simulate(p, c, duration=0.01, x0=np.array([x])), ShapeError, r"\(1, 12\)"),
    (lambda p, c, x: vsc.simulate(p, c, duration=0.01, x0="zeros"), ParameterError, "x0 = 'zeros'"),
    (lambda p, c, x: vsc.simulate(p, c, duration="1", x0=x), ParameterError, "duration = '1'"),
    (lambda p, c, x: vsc.simulate(p, c, duration=0.01, x0=x, dt="1e-3"), ParameterError,
     "dt = '1e-3'"),
    (lambda p, c, x: vsc.simulate(p, c, duration=0.01, x0=x, mode=["sampled"]), ParameterError,
     "mode = \\['sampled'\\]: must be one of"),
    (lambda p, c, x: vsc.simulate(p, c, duration=0.01, x0=x, backend=None), ParameterError,
     "backend = None"),
    (lambda p, c, x: vsc.simulate(p, c, duration=0.01, x0=x, substeps="4"), ParameterError,
     "substeps"),
    (lambda p, c, x: CONTROLLERS["dynamic_fl"](None, c.q_ref, c.k_ref), ArgumentTypeError,
     "plant: got NoneType"),
    (lambda p, c, x: CONTROLLERS["dynamic_fl"]("two_link_planar", c.q_ref, c.k_ref),
     ArgumentTypeError, "plant: got str"),
    (lambda p, c, x: CONTROLLERS["dynamic_fl"](p, None, c.k_ref), ArgumentTypeError,
     "q_ref: got NoneType"),
    (lambda p, c, x: CONTROLLERS["dynamic_fl"](p, c.q_ref, None), ArgumentTypeError,
     "k_ref: got NoneType.*DirectStiffness has variable stiffness"),
    (lambda p, c, x: CONTROLLERS["dynamic_fl"](p, c.q_ref, c.k_ref, gains=[1, 2, 3]),
     ArgumentTypeError, "gains: got list.*OuterLoopGains"),
    (lambda p, c, x: CONTROLLERS["static_fl"](None, c.q_ref, c.k_ref), ArgumentTypeError,
     "plant"),
    (lambda p, c, x: CONTROLLERS["motor_pd"](None, c.q_ref, c.k_ref), ArgumentTypeError, "plant"),
    (lambda p, c, x: CONTROLLERS["motor_pd"](p, c.q_ref, c.k_ref, kp="a"), ParameterError,
     "kp = 'a'"),
    (lambda p, c, x: CONTROLLERS["feedforward"](p, [0.0, 0.0], c.k_ref), ArgumentTypeError,
     "q_ref: got list"),
    (lambda p, c, x: initial_state(None, c.q_ref, c.k_ref), ArgumentTypeError, "plant"),
    (lambda p, c, x: initial_state(p, None, c.k_ref), ArgumentTypeError, "q_ref"),
    (lambda p, c, x: p.split(None), ParameterError, "x = None"),
    (lambda p, c, x: p.split([1.0, 2.0]), ShapeError, r"x has shape \(2,\)"),
    (lambda p, c, x: p.check_state("abc"), ParameterError, "x = 'abc'"),
    (lambda p, c, x: p.equilibrium_state("a", 50.0), ParameterError, "q = 'a'"),
    (lambda p, c, x: paper_gains("2"), ParameterError, "n = '2'"),
    (lambda p, c, x: care_gains(2, w_q="1e6"), ParameterError, "w_q = '1e6'"),
    (lambda p, c, x: vsc.load_arm(None), ParameterError, "source = None"),
    (lambda p, c, x: vsc.load_arm("two_link_planar", lock=3), ParameterError, "lock = 3"),
    (lambda p, c, x: vsc.load_arm("two_link_planar", allow_external_meshes="yes"),
     ParameterError, "allow_external_meshes = 'yes'"),
    (lambda p, c, x: vsc.load_vsa_file(None), ParameterError, "source_or_path = None"),
    (lambda p, c, x: vsc.load_scenario(None), vsc.VscError, "not a scenario"),
    (lambda p, c, x: VsaParameters.from_dict({"motor_inertia": "0.1", "motor_damping": 0,
                                              "link_damping": 0, "stiffness_min": 1,
                                              "stiffness_max": 2}, 2),
     ParameterError, "motor_inertia = '0.1'"),
])
def test_wrong_arguments_raise_typed_errors(fig2, call, error, match):
    """Wrong kinds of arguments end in a typed vsc error saying what is valid."""
    plant, controller, x0, _ = fig2
    with pytest.raises(error, match=match) as err:
        call(plant, controller, x0)
    assert isinstance(err.value, vsc.VscError)


def test_python_lists_are_accepted_as_states(fig2):
    """A state given as a Python list works like the array (simulate, split)."""
    plant, controller, x0, _ = fig2
    a = vsc.simulate(plant, controller, duration=0.004, x0=list(x0), backend="python")
    b = vsc.simulate(plant, controller, duration=0.004, x0=np.asarray(x0), backend="python")
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(plant.split(list(x0)).q, plant.split(x0).q)

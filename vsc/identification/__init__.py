"""Identification of a variable-stiffness arm's parameters from a logged run.

:func:`identify` estimates, by batch least squares, the link-mass factors (one per link:
its mass and whole inertia scaled together), the link damping, and the motor inertia
and damping of every joint (and, if asked, the mass of a point payload on the last
link), with standard errors and the regressor's condition number;
:meth:`Identification.write_plant_table` writes the factors as a scenario's ``[plant]``
table and :meth:`Identification.write_vsa_file` a ``.vsa.toml`` file.

Modules, one concept each: :mod:`vsc.dynamics.regressor` (Pinocchio's regressors
in momentum form), :mod:`~vsc.identification.quadrature` (Hermite rules on the sample
intervals), :mod:`~vsc.identification.spring` (the spring torque's time derivatives),
:mod:`~vsc.identification.signals` (what is read from a run: states or encoders),
:mod:`~vsc.identification.estimate` (the least squares and its report).
"""

from vsc.dynamics.regressor import (
    inertial_parameters,
    link_factor_columns,
    momentum_regressors,
    point_mass_parameters,
    torque_regressor,
)
from vsc.identification.estimate import (
    DEFAULT_GROUPS,
    PARAMETER_GROUPS,
    Identification,
    ParameterEstimate,
    identify,
    nominal_plant_of,
)
from vsc.identification.signals import SIGNAL_SOURCES, Signals, run_signals

__all__ = ["DEFAULT_GROUPS", "PARAMETER_GROUPS", "SIGNAL_SOURCES", "Identification",
           "ParameterEstimate", "Signals", "identify", "inertial_parameters",
           "link_factor_columns", "momentum_regressors", "nominal_plant_of",
           "point_mass_parameters", "run_signals", "torque_regressor"]

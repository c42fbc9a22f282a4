"""Generic njit entry points to the per-joint stiffness kernels, dispatched by parameter type.

Every compiled stiffness model (see :mod:`vsc.stiffness.registry`) is a numba parameter
NamedTuple plus three per-joint njit kernels in the model's own file. The functions here
are what compiled code calls; numba picks the model's kernel at compile time from the
NamedTuple's class (``numba.extending.overload`` on ``p.instance_class``), so a loop is
compiled, cached and inlined for the one model it runs, with no kind codes:

- :func:`joint_fg` ``(p, i, s, delta) -> (f, f′, f″, g, g′, g″, g‴)`` (f parts times the
  map scale c);
- :func:`joint_beta_gamma` ``(p, i, delta, s, ds) -> (β, γ)`` of s̈ = β + γ u_k;
- :func:`joint_solve_slots` ``(p, i, phi, sigma) -> (status, delta, s, low)``;
- compile-time capability queries: :func:`has_stiffness_input` (False for constant
  stiffness: u_k does not act), :func:`is_linear_spring` (f(s) = c s, g(δ) = δ: the slot
  s is the stiffness σ/c).

Called from plain Python these raise :class:`NotImplementedError`; Python code uses the
vectorised helpers :func:`evaluate_fg`, :func:`evaluate_beta_gamma` and
:func:`evaluate_slots` (one njit call over all joints and rows), which the built-in models'
Python methods wrap.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit, types
from numba.extending import overload

from vsc.stiffness import registry

__all__ = [
    "StiffnessTable",
    "MixedStiffnessTable",
    "stiffness_table",
    "mixed_stiffness_table",
    "table_kinds",
    "joint_fg",
    "joint_fg_into",
    "rigid_flags",
    "joint_beta_gamma",
    "joint_solve_slots",
    "has_stiffness_input",
    "is_linear_spring",
    "joint_flag",
    "any_flag",
    "joint_rigid",
    "any_rigid",
    "joint_partition",
    "stiffness_values_into",
    "column",
    "broadcast_copies",
    "evaluate_fg",
    "evaluate_beta_gamma",
    "evaluate_slots",
]

_JIT = {"cache": True, "error_model": "numpy"}


def column(value: Any, n: int) -> np.ndarray:
    """A fresh writable C-contiguous float64 ``(n,)`` array of a scalar or per-joint value.

    The field type of every parameter NamedTuple (one numba specialization per model).
    """
    return np.array(np.broadcast_to(np.asarray(value, dtype=float), (n,)), order="C",
                    copy=True)


def _kind(p: Any) -> registry.StiffnessKind | None:
    if isinstance(p, types.BaseNamedTuple):
        return registry.kind_for_params(p.instance_class)
    return None


def _python_only(name: str) -> NotImplementedError:
    return NotImplementedError(f"vsc.stiffness.kernels.{name} runs inside numba-compiled code "
                               "only; from Python call the model's methods")


# ------------------------------------------------------------------ the generic kernels
def joint_fg(p: Any, i: int, s: float,
             delta: float) -> tuple[float, float, float, float, float, float, float]:
    """``(f, f′, f″, g, g′, g″, g‴)`` of joint i at slot s and deflection δ [rad] (njit only).

    f, f′, f″ include the map scale c.
    """
    raise _python_only("joint_fg")


def joint_beta_gamma(p: Any, i: int, delta: float, s: float,
                     ds: float) -> tuple[float, float]:
    """Drift β and gain γ of joint i's stiffness side, s̈ = β + γ u_k (njit only)."""
    raise _python_only("joint_beta_gamma")


def joint_solve_slots(p: Any, i: int, phi: float,
                      sigma: float) -> tuple[int, float, float, float]:
    """``(status, delta, s, low)`` with c f(s) g(δ) = φ [N m], c f(s) g′(δ) = σ (njit only).

    θ = q − δ; status :data:`~vsc.stiffness.registry.SLOTS_OK` or
    :data:`~vsc.stiffness.registry.SLOTS_UNREACHABLE` (``low``: the bound to report).
    """
    raise _python_only("joint_solve_slots")


def has_stiffness_input(p: Any) -> Any:
    """Whether the model's stiffness input u_k acts (False for constant stiffness; njit only).

    A compile-time bool for one model; for a :class:`MixedStiffnessTable` the per-joint
    0/1 ``(n,)`` array (read it with :func:`joint_flag` and :func:`any_flag`).
    """
    raise _python_only("has_stiffness_input")


def is_linear_spring(p: Any) -> bool:
    """Whether f(s) = c s and g(δ) = δ, so the slot is s = σ/c (njit only).

    False for a :class:`MixedStiffnessTable` (the callers then take the exact path).
    """
    raise _python_only("is_linear_spring")


def joint_flag(flag: Any, i: int) -> bool:
    """Joint i's entry of a capability flag: one bool for every joint, or one per joint.

    The laws' kernels take a flag such as "u_k acts" either as a bool (one model for the
    arm: the compiled loops pass :func:`has_stiffness_input`'s compile-time constant) or as
    an ``(n,)`` array of 0/1 (a mixed arm, :class:`~vsc.stiffness.PerJointStiffness`); this
    reads either, in numba (inlined: a bool costs nothing) and in Python.

    Args:
        flag: A bool, or an ``(n,)`` integer/bool array.
        i: The joint's index.

    Returns:
        The flag of joint i.
    """
    if np.ndim(flag) == 0:
        return bool(flag)
    return bool(flag[i])


def joint_rigid(p: Any, i: int) -> bool:
    """Whether joint i is rigid: a :class:`MixedStiffnessTable`'s ``rigid[i]`` (njit only).

    A compile-time False for every other parameter type (the loops' rigid branches vanish).
    """
    raise _python_only("joint_rigid")


def rigid_flags(p: Any) -> Any:
    """Which joints are rigid, as a capability flag for :func:`joint_flag` (njit only).

    A :class:`MixedStiffnessTable`'s per-joint 0/1 row ``codes[2]`` ``(n,)``; a
    compile-time False for every other parameter type.
    """
    raise _python_only("rigid_flags")


def any_rigid(p: Any) -> bool:
    """Whether some joint is rigid (njit only; compile-time False but for a mixed table)."""
    raise _python_only("any_rigid")


@overload(joint_rigid, jit_options=_JIT)
def _joint_rigid(p, i):
    if _is_mixed(p):
        def impl(p, i):
            return p.codes[2, i] != 0
        return impl

    def never(p, i):
        return False
    return never


@overload(rigid_flags, jit_options=_JIT)
def _rigid_flags(p):
    if _is_mixed(p):
        def impl(p):
            return p.codes[2]
        return impl

    def never(p):
        return False
    return never


@overload(any_rigid, jit_options=_JIT)
def _any_rigid(p):
    if _is_mixed(p):
        def impl(p):
            for v in p.codes[2]:
                if v != 0:
                    return True
            return False
        return impl

    def never(p):
        return False
    return never


def stiffness_values_into(p: Any, x: np.ndarray, out: np.ndarray) -> None:
    """Every joint's f, f′, f″, g, g′, g″, g‴, β, γ at state x into ``out`` (njit only).

    The rows of :data:`vsc.control.linearization.STIFFNESS_VALUES`: joint i's
    :func:`joint_fg` at its slot s_i and deflection δ_i = q_i − θ_i, then its
    :func:`joint_beta_gamma`; a rigid joint's column is 0. On a
    :class:`MixedStiffnessTable` the joints are taken family by family, so each family's
    parameter views are made once per call, not once per joint (the values are the same).

    Args:
        p: The stiffness parameters (``ModelArrays.stiffness``).
        x: State ``(6n,)`` [rad, rad/s, rad, rad/s, slot, slot/s].
        out: ``(9, n)``, written.
    """
    raise _python_only("stiffness_values_into")


def joint_partition(p: Any) -> tuple[np.ndarray, int]:
    """``(order, ne)``: the joints with a spring, then the rigid ones, and ne (njit only).

    ``order`` ``(n,)`` int64 is a :class:`MixedStiffnessTable`'s row ``codes[3]`` and ne
    the number of joints with a spring (the ``order, ne`` of
    :func:`vsc.control.linearization.nb_fl_terms_rigid`). Other parameter types have no
    rigid joint (:func:`any_rigid` is False): an empty order and ne = 0, never read.
    """
    raise _python_only("joint_partition")


@overload(joint_partition, jit_options=_JIT)
def _joint_partition(p):
    if _is_mixed(p):
        def impl(p):
            ne = 0
            for v in p.codes[2]:
                if v == 0:
                    ne += 1
            return p.codes[3], ne
        return impl

    def never(p):
        return np.empty(0, dtype=np.int64), 0
    return never


@overload(stiffness_values_into, jit_options=_JIT)
def _stiffness_values_into(p, x, out):
    if _is_mixed(p):
        return _mixed_values_impl()

    def impl(p, x, out):
        n = out.shape[1]
        for i in range(n):
            th = x[2 * n + i]
            s = x[4 * n + i]
            ds = x[5 * n + i]
            delta = x[i] - th
            joint_fg_into(p, i, s, delta, out)
            b, gm = joint_beta_gamma(p, i, delta, s, ds)
            out[7, i] = b
            out[8, i] = gm
    return impl


def any_flag(flag: Any) -> bool:
    """Whether a capability flag (a bool, or one 0/1 per joint) holds on some joint.

    Args:
        flag: A bool, or an ``(n,)`` integer/bool array (:func:`joint_flag`).

    Returns:
        The bool itself, or whether some entry is nonzero.
    """
    if np.ndim(flag) == 0:
        return bool(flag)
    return bool(np.any(np.asarray(flag) != 0))


@overload(any_flag, jit_options=_JIT)
def _any_flag(flag):
    if isinstance(flag, types.Boolean):
        def impl(flag):
            return flag
        return impl
    if isinstance(flag, types.Array):
        def impl(flag):
            for v in flag:
                if v != 0:
                    return True
            return False
        return impl
    return None


@overload(joint_flag, jit_options=_JIT)
def _joint_flag(flag, i):
    if isinstance(flag, types.Boolean):
        def impl(flag, i):
            return flag
        return impl
    if isinstance(flag, types.Array):
        def impl(flag, i):
            return flag[i] != 0
        return impl
    return None


@overload(joint_fg, jit_options=_JIT)
def _joint_fg(p, i, s, delta):
    if _is_table(p):
        return _table_impl("fg", _is_mixed(p))
    kind = _kind(p)
    if kind is None:
        return None
    fg = kind.fg

    def impl(p, i, s, delta):
        return fg(p, i, s, delta)
    return impl


@overload(joint_beta_gamma, jit_options=_JIT)
def _joint_beta_gamma(p, i, delta, s, ds):
    if _is_table(p):
        return _table_impl("beta_gamma", _is_mixed(p))
    kind = _kind(p)
    if kind is None:
        return None
    beta_gamma = kind.beta_gamma

    def impl(p, i, delta, s, ds):
        return beta_gamma(p, i, delta, s, ds)
    return impl


@overload(joint_solve_slots, jit_options=_JIT)
def _joint_solve_slots(p, i, phi, sigma):
    if _is_table(p):
        return _table_impl("solve_slots", _is_mixed(p))
    kind = _kind(p)
    if kind is None:
        return None
    solve_slots = kind.solve_slots

    def impl(p, i, phi, sigma):
        return solve_slots(p, i, phi, sigma)
    return impl


@overload(has_stiffness_input, jit_options=_JIT)
def _has_stiffness_input(p):
    if _is_mixed(p):
        def inputs(p):
            return p.codes[1]
        return inputs
    if _is_table(p):
        return _table_flag("has_stiffness_input")
    kind = _kind(p)
    if kind is None:
        return None
    value = bool(kind.model.has_stiffness_input)

    def impl(p):
        return value
    return impl


@overload(is_linear_spring, jit_options=_JIT)
def _is_linear_spring(p):
    if _is_mixed(p):
        def linear(p):
            return False
        return linear
    if _is_table(p):
        return _table_flag("linear_spring")
    kind = _kind(p)
    if kind is None:
        return None
    value = bool(kind.model.linear_spring)

    def impl(p):
        return value
    return impl


@njit(**_JIT)
def joint_fg_into(p, i, s, delta, out):  # pragma: no cover - compiled
    """Joint i's f, f′, f″, g, g′, g″, g‴ (:func:`joint_fg`) into ``out[0:7, i]``.

    The laws' layout of a joint's stiffness values (rows 0–2 f and its derivatives in s,
    rows 3–6 g and its derivatives in δ), shared by :func:`stiffness_values_into` and the
    feedforward (:func:`vsc.control.feedforward.nb_feedforward`).
    """
    f0, f1, f2, g0, g1, g2, g3 = joint_fg(p, i, s, delta)
    out[0, i] = f0
    out[1, i] = f1
    out[2, i] = f2
    out[3, i] = g0
    out[4, i] = g1
    out[5, i] = g2
    out[6, i] = g3


# ------------------------------------------------------------------ vectorised (Python side)
@njit(**_JIT)
def _fg_rows(p, s, delta, out):  # pragma: no cover - compiled
    for r in range(s.shape[0]):
        for j in range(s.shape[1]):
            v = joint_fg(p, j, s[r, j], delta[r, j])
            for c in range(7):
                out[c, r, j] = v[c]


@njit(**_JIT)
def _beta_gamma_rows(p, delta, s, ds, out):  # pragma: no cover - compiled
    for r in range(s.shape[0]):
        for j in range(s.shape[1]):
            out[0, r, j], out[1, r, j] = joint_beta_gamma(p, j, delta[r, j], s[r, j], ds[r, j])


@njit(**_JIT)
def _slots_rows(p, phi, sigma, status, out):  # pragma: no cover - compiled
    for r in range(phi.shape[0]):
        for j in range(phi.shape[1]):
            st, d, si, low = joint_solve_slots(p, j, phi[r, j], sigma[r, j])
            status[r, j] = st
            out[0, r, j] = d
            out[1, r, j] = si
            out[2, r, j] = low


@njit(**_JIT)
def _fg_joints(p, s, delta, out):  # pragma: no cover - compiled
    for j in range(s.shape[0]):
        v = joint_fg(p, j, s[j], delta[j])
        for c in range(7):
            out[c, j] = v[c]


@njit(**_JIT)
def _beta_gamma_joints(p, delta, s, ds, out):  # pragma: no cover - compiled
    for j in range(s.shape[0]):
        out[0, j], out[1, j] = joint_beta_gamma(p, j, delta[j], s[j], ds[j])


def _joint_vectors(arrays: tuple[np.ndarray, ...]) -> int:
    """The n of one ``(n,)`` joint vector that every array is (the fast path), or 0."""
    shape = arrays[0].shape
    if len(shape) != 1 or shape[0] < 1:
        return 0
    for a in arrays[1:]:
        if a.shape != shape:
            return 0
    return shape[0]


def _rows(*arrays: Any) -> tuple[tuple[int, ...], int, list[np.ndarray]]:
    """Broadcast to one shape and view as C-contiguous ``(rows, n)`` (n = last axis)."""
    shape, out = broadcast_copies(*arrays)
    n = shape[-1] if shape else 1
    return shape, n, [a.reshape(-1, n) for a in out]


def broadcast_copies(*arrays: Any) -> tuple[tuple[int, ...], list[np.ndarray]]:
    """The arrays broadcast to one shape, as fresh writable C-contiguous float64 copies."""
    arrays = tuple(np.asarray(a, dtype=float) for a in arrays)
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    return shape, [np.array(np.broadcast_to(a, shape), order="C") for a in arrays]


def evaluate_fg(params_for: Any, s: Any, delta: Any) -> np.ndarray:
    """``(f, f′, f″, g, g′, g″, g‴)`` elementwise, stacked on a new first axis.

    Args:
        params_for: ``n -> parameter NamedTuple`` for n joints (the last axis is the
            joint; a 0-d input is one joint).
        s: Stiffness-side coordinates.
        delta: Deflections [rad] (broadcast against s).

    Returns:
        Array of shape ``(7, *shape)``.
    """
    s = np.asarray(s, dtype=float)
    delta = np.asarray(delta, dtype=float)
    n = _joint_vectors((s, delta))
    if n:
        out = np.empty((7, n))
        _fg_joints(params_for(n), s, delta, out)
        return out
    shape, n, (s2, d2) = _rows(s, delta)
    out = np.empty((7, *s2.shape))
    _fg_rows(params_for(n), s2, d2, out)
    return out.reshape((7, *shape))


def evaluate_beta_gamma(params_for: Any, delta: Any, s: Any, ds: Any) -> np.ndarray:
    """``(β, γ)`` elementwise, stacked on a new first axis, shape ``(2, *shape)``."""
    delta = np.asarray(delta, dtype=float)
    s = np.asarray(s, dtype=float)
    ds = np.asarray(ds, dtype=float)
    n = _joint_vectors((delta, s, ds))
    if n:
        out = np.empty((2, n))
        _beta_gamma_joints(params_for(n), delta, s, ds, out)
        return out
    shape, n, (d2, s2, ds2) = _rows(delta, s, ds)
    out = np.empty((2, *s2.shape))
    _beta_gamma_rows(params_for(n), d2, s2, ds2, out)
    return out.reshape((2, *shape))


def evaluate_slots(params_for: Any, phi: Any, sigma: Any) -> tuple[np.ndarray, np.ndarray]:
    """Statuses and ``(delta, s, low)`` of the slot solve elementwise.

    Returns:
        ``(status, values)``: int64 statuses of shape ``shape`` and the three results
        stacked, shape ``(3, *shape)``.
    """
    shape, n, (p2, s2) = _rows(phi, sigma)
    status = np.empty(s2.shape, dtype=np.int64)
    out = np.empty((3, *s2.shape))
    _slots_rows(params_for(n), p2, s2, status, out)
    return status.reshape(shape), out.reshape((3, *shape))


# ------------------------------------------------------------------ one type for all built-ins
class StiffnessTable(NamedTuple):
    """The parameters of any built-in model in one numba type (the compiled loop's form).

    A loop compiled for a parameter NamedTuple is specialised for that one model; a test
    suite or a study that runs many models would compile the whole loop once per model.
    The loops therefore take this table for vsc's own models (every family of
    :func:`table_kinds`): one compiled loop serves all of them, and the generic kernels
    branch on ``kind`` at run time to the family's own kernel (the branches are generated
    from the registry, so a new built-in model adds itself). Families registered from
    outside vsc keep their own parameter type (their loop is compiled for them).

    Attributes:
        kind: The family's index in :func:`table_kinds` (int64).
        rows: ``(P, n)`` float64, C-contiguous: row j is field j of the family's parameter
            NamedTuple (unused rows zero).
    """

    kind: Any
    rows: np.ndarray


class MixedStiffnessTable(NamedTuple):
    """A mixed arm's built-in models in one numba type: a :class:`StiffnessTable` per joint.

    The compiled loop's form of a :class:`~vsc.stiffness.PerJointStiffness` whose every
    group is a family of :func:`table_kinds`: the generic kernels branch on joint i's own
    code ``codes[0, i]``, and :func:`has_stiffness_input` answers per joint. A separate type
    (not a per-joint ``kind`` in :class:`StiffnessTable`) keeps the single-model loop's
    code, its compile-time capability constants and its speed as they are; mixed arms
    compile the loop once more, for this type.

    The per-joint integer rows travel in one array (numba unboxes every array of a
    NamedTuple on each call from Python: one array, not four, on the single-step path).

    Attributes:
        codes: ``(4, n)`` int64, C-contiguous: row 0 joint i's family index in
            :func:`table_kinds`; row 1 1 where the joint's stiffness input u_k acts; row 2
            1 on a rigid joint (:class:`~vsc.stiffness.RigidJoint`; its column of ``rows``
            holds a unit constant spring, whose values the loops never use:
            :func:`joint_rigid`); row 3 the joints with a spring, then the rigid ones,
            ascending each (:func:`joint_partition`: the index sets are constant for an
            arm, so the laws never search for them).
        rows: ``(P, n)`` float64, C-contiguous: column i holds joint i's parameters (row
            j: field j of its family's parameter NamedTuple; unused rows zero).
    """

    codes: np.ndarray
    rows: np.ndarray


def mixed_stiffness_table(groups: Any, n: int) -> MixedStiffnessTable | None:
    """The :class:`MixedStiffnessTable` of a mixed arm's groups, or None.

    Args:
        groups: ``(joints, model)`` pairs covering joints 0..n−1 once
            (:attr:`vsc.stiffness.PerJointStiffness.groups`).
        n: The number of joints.

    Returns:
        The table (each joint's column from its own model's compiled parameters), or None
        if some group's model has no built-in compiled family (its loop runs in Python).
    """
    families = table_kinds()
    width = max(len(k.params._fields) for k in families)
    codes = np.zeros((4, n), dtype=np.int64)
    kinds, inputs, rigid, order = codes
    rows = np.zeros((width, n))
    for joints, model in groups:
        joints = np.asarray(joints, dtype=np.int64)
        if np.all(model.rigid_joints(joints.size)):  # a placeholder unit spring (unused)
            constant = next(k.model for k in families if k.model.kind == "constant")
            params = constant(1.0).compiled_params(joints.size)
            rigid[joints] = 1
        else:
            params = model.compiled_params(joints.size)
        table = stiffness_table(params)
        if not isinstance(table, StiffnessTable):
            return None
        kinds[joints] = table.kind
        rows[:, joints] = table.rows
        inputs[joints] = np.asarray(model.stiffness_inputs(joints.size), dtype=bool)
    order[:] = np.concatenate([np.flatnonzero(rigid == 0), np.flatnonzero(rigid)])
    return MixedStiffnessTable(codes, rows)


def table_kinds() -> tuple[registry.StiffnessKind, ...]:
    """The families a :class:`StiffnessTable` can hold: those whose model class is vsc's own.

    Their order (registration order, fixed by vsc's sources) gives the ``kind`` codes; the
    compiled branches are keyed on vsc's source content (:mod:`vsc._numba_cache`), so a
    cached loop always agrees with these codes.
    """
    return tuple(k for k in registry.kinds()
                 if (getattr(k.model, "__module__", None) or "").split(".")[0] == "vsc")


def stiffness_table(params: Any) -> StiffnessTable | Any:
    """The compiled loop's form of a parameter NamedTuple (a table for a built-in family).

    A :class:`StiffnessTable` for a family of :func:`table_kinds`, the NamedTuple itself
    for any other.

    Args:
        params: A model's ``compiled_params(n)``.

    Returns:
        The table (``rows`` a fresh ``(P, n)`` array) or ``params`` unchanged.
    """
    families = table_kinds()
    kind = registry.kind_for_params(type(params))
    if params is None or kind not in families:
        return params
    width = max(len(k.params._fields) for k in families)
    n = len(params[0])
    rows = np.zeros((width, n))
    for j, field in enumerate(params):
        rows[j] = field
    return StiffnessTable(np.int64(families.index(kind)), rows)


_NAN = float("nan")
#: Per generic kernel: its argument names and what an unknown code returns (never reached:
#: the codes come from :func:`stiffness_table` in a process with the same sources).
_TABLE_METHODS = {
    "fg": ("i, s, delta", "(NAN, NAN, NAN, NAN, NAN, NAN, NAN)"),
    "beta_gamma": ("i, delta, s, ds", "(NAN, NAN)"),
    "solve_slots": ("i, phi, sigma", "(UNREACHABLE, NAN, NAN, NAN)"),
}


def _table_impl(method: str, mixed: bool = False) -> Any:
    """The generated ``impl(p, ...)`` of a generic kernel for a table.

    For a :class:`StiffnessTable` it branches on ``p.kind``; for a
    :class:`MixedStiffnessTable` on joint i's ``p.codes[0, i]`` (the family kernel reads the
    same column i of ``p.rows`` either way).
    """
    args, fallback = _TABLE_METHODS[method]
    name = f"_mixed_table_{method}" if mixed else f"_table_{method}"
    lines = [f"def {name}(p, {args}):", "    k = p.codes[0, i]" if mixed else "    k = p.kind",
             "    r = p.rows"]
    for code, kind in enumerate(table_kinds()):
        kernel, params = f"_TABLE_{method.upper()}_{code}", f"_TABLE_PARAMS_{code}"
        _GENERATED[kernel] = getattr(kind, method)
        _GENERATED[params] = kind.params
        fields = ", ".join(f"r[{j}]" for j in range(len(kind.params._fields)))
        lines += [f"    if k == {code}:", f"        return {kernel}({params}({fields}), {args})"]
    lines.append(f"    return {fallback}")
    return _define("\n".join(lines), name)


def _mixed_values_impl() -> Any:
    """The generated :func:`stiffness_values_into` of a :class:`MixedStiffnessTable`.

    At the first joint of each family present it makes that family's parameter NamedTuple
    (views of ``p.rows``) once and runs the family's kernels over all its joints.
    """
    lines = ["def _mixed_stiffness_values(p, x, out):", "    codes = p.codes",
             "    r = p.rows", "    n = out.shape[1]", "    seen = 0",
             "    for i in range(n):", "        if codes[2, i] != 0:",
             "            for row in range(9):", "                out[row, i] = 0.0",
             "            continue", "        k = codes[0, i]",
             "        if (seen >> k) & 1:", "            continue", "        seen |= 1 << k"]
    for code, kind in enumerate(table_kinds()):
        fg, bg, params = (f"_TABLE_FG_{code}", f"_TABLE_BETA_GAMMA_{code}",
                          f"_TABLE_PARAMS_{code}")
        _GENERATED[fg] = kind.fg
        _GENERATED[bg] = kind.beta_gamma
        _GENERATED[params] = kind.params
        fields = ", ".join(f"r[{j}]" for j in range(len(kind.params._fields)))
        lines += [f"        if k == {code}:", f"            P = {params}({fields})",
                  "            for j in range(i, n):",
                  f"                if codes[0, j] != {code} or codes[2, j] != 0:",
                  "                    continue",
                  "                s = x[4 * n + j]",
                  "                ds = x[5 * n + j]",
                  "                delta = x[j] - x[2 * n + j]",
                  f"                f0, f1, f2, g0, g1, g2, g3 = {fg}(P, j, s, delta)",
                  "                out[0, j] = f0", "                out[1, j] = f1",
                  "                out[2, j] = f2", "                out[3, j] = g0",
                  "                out[4, j] = g1", "                out[5, j] = g2",
                  "                out[6, j] = g3",
                  f"                b, gm = {bg}(P, j, delta, s, ds)",
                  "                out[7, j] = b", "                out[8, j] = gm"]
    return _define("\n".join(lines), "_mixed_stiffness_values")


#: This module's namespace: the generated functions live in it (numba rebuilds a cached
#: function's environment from its module, so they must be this module's own globals).
_GENERATED = globals()
_GENERATED.update(NAN=_NAN, UNREACHABLE=registry.SLOTS_UNREACHABLE)


def _define(source: str, name: str) -> Any:
    """Define the generated function ``name`` from ``source`` in this module."""
    exec(compile(source + "\n", __file__, "exec"), _GENERATED)  # noqa: S102 - our own text
    return _GENERATED[name]


def _table_flag(attribute: str) -> Any:
    """The generated ``impl(p)`` of a capability query for a :class:`StiffnessTable`."""
    lines = [f"def _table_{attribute}(p):", "    k = p.kind"]
    for code, kind in enumerate(table_kinds()):
        lines += [f"    if k == {code}:", f"        return {bool(getattr(kind.model, attribute))}"]
    lines.append("    return False")
    return _define("\n".join(lines), f"_table_{attribute}")


def _is_table(p: Any) -> bool:
    return isinstance(p, types.BaseNamedTuple) and p.instance_class in (StiffnessTable,
                                                                         MixedStiffnessTable)


def _is_mixed(p: Any) -> bool:
    return isinstance(p, types.BaseNamedTuple) and p.instance_class is MixedStiffnessTable

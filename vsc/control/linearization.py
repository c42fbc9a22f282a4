"""The terms of the input–output linearization, eqs. (18)–(21) and (26)–(29).

For every stiffness model vsc writes the transmission of joint i as
φ_i = f(s_i) g(δ_i), δ = q − θ (see :mod:`vsc.stiffness`), its joint stiffness
as σ = f(s) g′(δ), and the stiffness side as s̈ = β + γ u_k. Differentiating
the link equation M q̈ + N + D_l q̇ + φ = 0 twice and σ twice gives

    [q⁽⁴⁾; σ̈] = [α_q; α_σ] + Q(x) [τ; u_k]

with the decoupling matrix

    Q = [[ M⁻¹ A,  −M⁻¹ C ],
         [   −E,       F  ]],
    A = φ_δ /(cB),  C = φ_s γ,  E = σ_δ /(cB),  F = σ_s γ      (all diagonal)

(c is the model's inertia factor, B the motor inertia). For a linear spring
φ = k(q − θ): A = K B⁻¹, C = Φγ, E = 0, F = γ, which is eq. (21) (static, with
γ from eq. (17)) and eq. (28) (dynamic extension, γ = 1). Note the sign: the
paper's eq. (21) prints +M⁻¹Φγ in the upper right block; differentiating (1)
as in eq. (18) gives −M⁻¹Φγ, the sign eq. (28) has. Per joint the 2×2 block
[[A, −C], [−E, F]] has determinant γ/(cB) · (φ_δ σ_s − φ_s σ_δ)
= γ/(cB) · f f′ (g′² − g g″), so Q is singular exactly where γ = 0, f = 0,
f′ = 0 or g′² = g g″ (condition (22) for linear springs: k > 0, γ ≠ 0).

On the valid set of every built-in model f > 0, f′ > 0 (the branch the models use) and
g′² − g g″ > 0, so the determinant has the sign of γ. The laws therefore count a block as
singular where det·sign(γ) is not positive (relative to ``SINGULAR_TOLERANCE``): at the
singular set and beyond it, so a trajectory that steps across the set between two
evaluations (the cubic transmission's s = −a2/(2 a1), or k through 0 for a linear spring)
ends in :class:`~vsc.exceptions.SingularDecouplingError` rather than in an exploding input.

Nothing here divides by M: the law is solved in torque space,
A τ − C u = M v_q + r₀, with r₀ = −M α_q.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from vsc.dynamics.compiled import compiled_model, nb_fl_rigid_terms, nb_fl_rigid_terms_mixed
from vsc.exceptions import ParameterError, SingularDecouplingError
from vsc.stiffness.kernels import joint_flag

#: Relative size below which a joint's 2×2 decoupling block counts as singular.
SINGULAR_TOLERANCE = 1e-12

#: Status of :func:`nb_fl_solve`: a 2×2 block is singular (the joints in ``bad``).
SINGULAR_DECOUPLING = 1
#: Status of :func:`nb_fl_solve` without stiffness output: σ = 0 (the joints in ``bad``).
SINGULAR_STIFFNESS = 2

#: Rows of the per-joint stiffness values :func:`nb_fl_terms` reads: f, f′, f″ of the
#: stiffness side, g, g′, g″, g‴ of the deflection, β and γ of s̈ = β + γ u_k.
STIFFNESS_VALUES = ("f", "df", "ddf", "g", "dg", "ddg", "dddg", "beta", "gamma")
#: Rows of the terms :func:`nb_fl_terms` writes (its ``out``).
TERM_ROWS = ("ddq", "d3q", "sigma", "dsigma", "r0", "alpha_sigma", "A", "C", "E", "F")

#: Why a block is singular (the message of SingularDecouplingError, both backends).
SINGULAR_REASON = (
    "det of [[φ_δ/(cB), −φ_s γ], [−σ_δ/(cB), σ_s γ]] is zero or has the wrong sign: the "
    "state reached or crossed the singular set (condition (22): k > 0 and γ ≠ 0 for "
    "linear springs; f f′ ≠ 0 for antagonistic joints)")

#: Why a joint without stiffness output is singular (both backends).
SINGULAR_STIFFNESS_REASON = "joint stiffness σ = 0"


#: Rows of the per-joint spring products :func:`_spring_terms` writes: φ, φ̇, φ_δ, φ_s,
#: σ_δ, σ_s, and the quadratic parts of φ̈ and σ̈.
SPRING_ROWS = 8


@njit(cache=True, error_model="numpy")
def _spring_terms(x, sv, n, i, terms, out):  # pragma: no cover - compiled
    """Joint i's spring products at x: ``terms[:8, i]`` and σ, σ̇ into ``out[2:4, i]``.

    With δ = q − θ and the stiffness values f, f′, f″, g, g′, g″, g‴ of ``sv``:
    φ = f g, φ_δ = f g′, φ_s = f′ g, σ_δ = f g″, σ_s = f′ g′, φ̇ = φ_δ δ̇ + φ_s ṡ,
    σ̇ = σ_δ δ̇ + σ_s ṡ, and the quadratic parts of φ̈, σ̈ in (δ̇, ṡ). Written once for
    :func:`nb_fl_terms` and :func:`nb_fl_terms_rigid`.
    """
    dd = x[n + i] - x[3 * n + i]
    ds = x[5 * n + i]
    f0, f1, f2 = sv[0, i], sv[1, i], sv[2, i]
    g0, g1, g2, g3 = sv[3, i], sv[4, i], sv[5, i], sv[6, i]
    pdd, pds, pss = f0 * g2, f1 * g1, f2 * g0
    sdd, sds, sss = f0 * g3, f1 * g2, f2 * g1
    terms[0, i] = f0 * g0
    terms[2, i] = f0 * g1
    terms[3, i] = f1 * g0
    terms[4, i] = f0 * g2
    terms[5, i] = f1 * g1
    terms[1, i] = terms[2, i] * dd + terms[3, i] * ds
    out[2, i] = f0 * g1
    out[3, i] = terms[4, i] * dd + terms[5, i] * ds
    terms[6, i] = pdd * dd * dd + 2.0 * pds * dd * ds + pss * ds * ds
    terms[7, i] = sdd * dd * dd + 2.0 * sds * dd * ds + sss * ds * ds


@njit(cache=True, error_model="numpy")
def _term_row(x, n, j, ddq, d3q, ddtau, terms, sv, cB, cDm, Dl, out):  # pragma: no cover
    """Joint j's rows 4–9 of ``out`` (:data:`TERM_ROWS`): the drifts and the 2×2 block.

    θ̈ = (τ − cD_m θ̇ + φ)/(cB) enters through its τ-free part; ``ddtau`` is the rigid
    body's τ̈ without the unknown θ̈ (eqs. (18)–(21), (26)–(29)).
    """
    beta = sv[7]
    gamma = sv[8]
    thdd0 = (terms[0, j] - cDm[j] * x[3 * n + j]) / cB[j]
    out[4, j] = (ddtau[j] + Dl[j] * d3q[j] + terms[2, j] * (ddq[j] - thdd0)
                 + terms[3, j] * beta[j] + terms[6, j])
    out[5, j] = terms[4, j] * (ddq[j] - thdd0) + terms[5, j] * beta[j] + terms[7, j]
    out[6, j] = terms[2, j] / cB[j]
    out[7, j] = terms[3, j] * gamma[j]
    out[8, j] = terms[4, j] / cB[j]
    out[9, j] = terms[5, j] * gamma[j]


@njit(cache=True, error_model="numpy")
def nb_fl_terms(cm, x, sv, cB, cDm, Dl, out):  # pragma: no cover - compiled
    """The linearization terms at state x from the per-joint stiffness values.

    The algebra of eqs. (18)–(21) and (26)–(29) (module docstring), written once: the
    compiled laws call it with the values of the compiled stiffness kernels, and
    :meth:`Linearizer.terms` with those of any stiffness model (user callables too).

    Args:
        cm: The arm's :class:`vsc.dynamics.compiled.CompiledModel`.
        x: State ``(6n,)``.
        sv: Stiffness values ``(9, n)``, rows :data:`STIFFNESS_VALUES` at x.
        cB: c·B ``(n,)`` [kg m²].
        cDm: c·D_m ``(n,)`` [N m s/rad].
        Dl: D_l ``(n,)`` [N m s/rad].
        out: ``(10, n)``, written: rows :data:`TERM_ROWS`.

    Returns:
        M ``(n, n)`` [kg m²] at q.
    """
    n = cB.shape[0]
    q = x[0:n]
    dq = x[n:2 * n]
    terms = np.empty((SPRING_ROWS + 1, n))  # the spring rows, then the link equation's rhs
    rhs = terms[SPRING_ROWS]
    for i in range(n):
        _spring_terms(x, sv, n, i, terms, out)
        rhs[i] = -terms[0, i] - Dl[i] * dq[i]
    M, ddq, d3q, ddtau0 = nb_fl_rigid_terms(cm, q, dq, rhs, Dl, terms[1])
    for j in range(n):
        out[0, j] = ddq[j]
        out[1, j] = d3q[j]
        _term_row(x, n, j, ddq, d3q, ddtau0, terms, sv, cB, cDm, Dl, out)
    return M


@njit(cache=True, error_model="numpy")
def nb_fl_terms_rigid(cm, x, sv, cB, cDm, Dl, order, ne, vr, out, tau_r):  # pragma: no cover
    """:func:`nb_fl_terms` on an arm with rigid joints (mixed relative degrees).

    Partition the joints into e (a spring: elastic or variable) and r (rigid). The link
    equation M q̈ + N + D q̇ = [−φ_e; τ_r] with the rigid outputs' law q̈_r = v_r gives
    q̈_e = M_ee⁻¹(−φ_e − D_e q̇_e − N_e − M_er v_r) and τ_r = rows r of
    rnea(q, q̇, [q̈_e; v_r]) + D_r q̇_r. The outer loop's v_r is an explicit function of
    the state and the references, so its rates v̇_r, v̈_r are known (``vr``), and along
    the closed loop q⁽³⁾_r = v̇_r, q⁽⁴⁾_r = v̈_r. The e rows of the rnea Taylor series,
    differentiated once with q⁽³⁾ = [q⁽³⁾_e; v̇_r], give q⁽³⁾_e; twice, with
    q⁽⁴⁾ = [0_e; v̈_r], the drift of φ̈_e whose τ- and u_k-parts are the usual 2×2 block
    per joint: the e rows of ``out`` are :func:`nb_fl_terms`' rows with the rigid
    joints' motion inside (r0 holds M_er v̈_r). The r rows of ``out`` are ddq = v_r,
    d3q = v̇_r, σ = σ̇ = NaN, r0 = α_σ = C = E = F = 0, A = 1. Only the e joints' spring
    products are computed (:func:`~vsc.dynamics.compiled.nb_fl_rigid_terms_mixed`).

    Args:
        cm: The arm's compiled model (a rigid joint's rotor in its armature).
        x: State ``(6n,)`` (a rigid joint's θ, θ̇, s, ṡ slots are 0).
        sv: Stiffness values ``(9, n)`` (rows :data:`STIFFNESS_VALUES`; r columns unused).
        cB: c·B ``(n,)`` [kg m²] (r entries unused).
        cDm: c·D_m ``(n,)`` [N m s/rad] (r entries unused).
        Dl: The links' friction D ``(n,)`` [N m s/rad] (D_l, plus c·D_m on rigid joints).
        order: ``(n,)`` int: the spring joints' indices, then the rigid joints'
            (:func:`joint_order`; constant for an arm).
        ne: The number of spring joints.
        vr: v_r, v̇_r, v̈_r ``(3, n)`` (r columns read) [rad/s², rad/s³, rad/s⁴].
        out: ``(10, n)``, written: rows :data:`TERM_ROWS`.
        tau_r: ``(n,)``, written: τ_r on the rigid joints, 0 elsewhere [N m].

    Returns:
        M ``(n, n)`` [kg m²] at q.
    """
    n = cB.shape[0]
    q = x[0:n]
    dq = x[n:2 * n]
    # the spring rows, the link equation's rhs, then the rigid body's four result rows
    terms = np.empty((SPRING_ROWS + 5, n))
    rhs = terms[SPRING_ROWS]
    for a in range(ne):
        i = order[a]
        _spring_terms(x, sv, n, i, terms, out)
        rhs[i] = -terms[0, i] - Dl[i] * dq[i]
    res = terms[SPRING_ROWS + 1:]
    M = nb_fl_rigid_terms_mixed(cm, q, dq, rhs, Dl, terms[1], order, ne, vr, res)
    ddq = res[0]
    d3q = res[1]
    for j in range(n):
        tau_r[j] = res[3, j]
        out[0, j] = ddq[j]
        out[1, j] = d3q[j]
    for a in range(ne):
        _term_row(x, n, order[a], ddq, d3q, res[2], terms, sv, cB, cDm, Dl, out)
    for c in range(ne, n):
        j = order[c]
        out[2, j] = np.nan
        out[3, j] = np.nan
        out[4, j] = 0.0
        out[5, j] = 0.0
        out[6, j] = 1.0
        out[7, j] = 0.0
        out[8, j] = 0.0
        out[9, j] = 0.0
    return M


def joint_order(rigid: np.ndarray) -> tuple[np.ndarray, int]:
    """The spring joints' indices, then the rigid joints' (ascending each), and their count.

    Args:
        rigid: ``(n,)``: nonzero on the rigid joints.

    Returns:
        ``(order, ne)``: ``(n,)`` int64 (the ``order`` of :func:`nb_fl_terms_rigid`) and the
        number of spring joints.
    """
    rigid = np.asarray(rigid) != 0
    order = np.concatenate([np.flatnonzero(~rigid), np.flatnonzero(rigid)]).astype(np.int64)
    return np.ascontiguousarray(order), int(np.count_nonzero(~rigid))


@njit(cache=True, error_model="numpy")
def nb_fl_solve(M, r0, alpha_sigma, A, C, E, F, gamma, cB, v_q, v_k, stiffness_output, u,
                bad, joints=None):  # pragma: no cover - compiled
    """The input [τ; u_k] that gives q⁽⁴⁾ = v_q and σ̈ = v_k, eq. (23)/(30), per joint.

    Solves A τ − C u_k = M v_q + r₀, −E τ + F u_k = v_k − α_σ joint by joint (torque
    space, nothing divides by M); without stiffness output only the first, with u_k = 0.

    Args:
        M: Link inertia ``(n, n)`` [kg m²].
        r0: Torque-space drift −M α_q ``(n,)`` [N m/s²].
        alpha_sigma: Stiffness drift α_σ ``(n,)``.
        A: The decoupling blocks' diagonals ``(n,)`` (module docstring).
        C: Likewise.
        E: Likewise.
        F: Likewise.
        gamma: γ ``(n,)`` (a block counts as singular where det·sign(γ) is not positive,
            relative to :data:`SINGULAR_TOLERANCE`).
        cB: c·B ``(n,)`` [kg m²].
        v_q: Desired q⁽⁴⁾ ``(n,)`` [rad/s⁴].
        v_k: Desired σ̈ ``(n,)`` [N m/(rad s²)] (unused without stiffness output).
        stiffness_output: False for models without a stiffness input; a bool, or one 0/1
            per joint ``(n,)`` for a mixed arm (:func:`~vsc.stiffness.kernels.joint_flag`).
        u: Output ``(2n,)``.
        bad: ``(≥ n,)`` int, written: 1 for the joints with a singular block.
        joints: The rows to solve ``(m,)`` int, ascending; v_q is read on them only (taken
            as 0 elsewhere) and the other rows of u and bad are not written. None: all
            (a mixed arm's law passes its spring joints: r0 holds the rigid motion).

    Returns:
        0, :data:`SINGULAR_DECOUPLING` or :data:`SINGULAR_STIFFNESS`.
    """
    n = cB.shape[0]
    m = n
    if joints is not None:
        m = joints.shape[0]
    status = 0
    for c in range(m):
        j = c
        if joints is not None:
            j = joints[c]
        acc = 0.0
        for d in range(m):
            i = d
            if joints is not None:
                i = joints[d]
            acc += M[j, i] * v_q[i]
        rhs_q = acc + r0[j]
        bad[j] = 0
        if not joint_flag(stiffness_output, j):
            if np.abs(A[j]) <= SINGULAR_TOLERANCE * np.abs(cB[j]) ** -1:
                bad[j] = 1
                status = SINGULAR_STIFFNESS
            u[j] = rhs_q / A[j]
            u[n + j] = 0.0
        else:
            rhs_k = v_k[j] - alpha_sigma[j]
            det = A[j] * F[j] - C[j] * E[j]
            scale = np.abs(A[j] * F[j]) + np.abs(C[j] * E[j])
            # det has the sign of γ on the valid set (module docstring)
            signed = det if gamma[j] > 0.0 else (-det if gamma[j] < 0.0 else 0.0)
            if not signed > SINGULAR_TOLERANCE * max(scale, 1e-300):
                bad[j] = 1
                status = SINGULAR_DECOUPLING
            u[j] = (F[j] * rhs_q + C[j] * rhs_k) / det
            u[n + j] = (E[j] * rhs_q + A[j] * rhs_k) / det
    return status


class LinearizationTerms(NamedTuple):
    """Everything the linearizing laws need at one state x_e.

    Attributes:
        q, dq, ddq, d3q: Link position [rad] and its derivatives up to the third,
            from the state (the map Ψ of Sec. IV-C); shapes ``(n,)``.
        sigma, dsigma: Joint stiffness σ [N m/rad] and its rate [N m/(rad s)].
        M: Link inertia matrix [kg m²], ``(n, n)``.
        r0: Torque-space drift −M α_q [N m/s²], ``(n,)``.
        alpha_sigma: Stiffness drift α_σ [N m/(rad s²)], ``(n,)``.
        A, C, E, F: Diagonals of the decoupling blocks (module docstring).
        det: Per-joint determinant A F − C E of the 2×2 blocks.
        gamma: γ of the stiffness side s̈ = β + γ u_k, ``(n,)`` (its sign is det's on the
            valid set).
        tau_rigid: On an arm with rigid joints, their link torque τ_r [N m] that gives
            q̈_r = v_r (0 on the other joints); None otherwise (:func:`nb_fl_terms_rigid`).
    """

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    d3q: np.ndarray
    sigma: np.ndarray
    dsigma: np.ndarray
    M: np.ndarray
    r0: np.ndarray
    alpha_sigma: np.ndarray
    A: np.ndarray
    C: np.ndarray
    E: np.ndarray
    F: np.ndarray
    det: np.ndarray
    gamma: np.ndarray | None = None
    tau_rigid: np.ndarray | None = None

    def decoupling_matrix(self) -> np.ndarray:
        """The decoupling matrix Q(x_e), eq. (21)/(28), shape ``(2n, 2n)``."""
        Minv = np.linalg.inv(self.M)
        return np.block([
            [Minv * self.A[None, :], -Minv * self.C[None, :]],
            [np.diag(-self.E), np.diag(self.F)],
        ])

    def alpha(self) -> np.ndarray:
        """The drift [α_q; α_σ] of eq. (19)/(27), shape ``(2n,)``."""
        return np.concatenate([-np.linalg.solve(self.M, self.r0), self.alpha_sigma])


class Linearizer:
    """Computes the linearization terms of a :class:`vsc.model.VariableStiffnessArm`.

    Args:
        plant: The arm; its stiffness model supplies f, g, β, γ.
    """

    def __init__(self, plant):
        self.plant = plant
        self.n = plant.n
        self.model = getattr(plant, "model", None) or plant.arm.model  # rigid: armature
        self.stiffness = plant.stiffness
        c = plant.stiffness.inertia_factors(self.n)  # per joint (a mixed arm)
        self._cB = _row(c * np.asarray(plant.params.motor_inertia, dtype=float), self.n)
        self._cDm = _row(c * np.asarray(plant.params.motor_damping, dtype=float), self.n)
        self._Dl = _row(getattr(plant, "link_friction", plant.params.link_damping), self.n)
        self._zeros = np.zeros(self.n)
        rigid = np.asarray(getattr(plant, "rigid", np.zeros(self.n, dtype=bool)), dtype=bool)
        #: Which joints are rigid ``(n,)`` bool (their output has relative degree 2).
        self.rigid = rigid
        self._rigid = rigid.astype(np.int64) if rigid.any() else None
        self._order, self._ne = joint_order(rigid)

    def terms(self, x: np.ndarray, rigid_motion: np.ndarray | None = None) -> LinearizationTerms:
        """Linearization terms at state ``x`` = [q, q̇, θ, θ̇, s, ṡ].

        The stiffness model gives f, g, β, γ (compiled for the built-in models, Python for
        user callables); the terms are :func:`nb_fl_terms`, the compiled laws' own kernel
        (:func:`nb_fl_terms_rigid` on an arm with rigid joints).

        Args:
            x: The state, shape ``(6n,)``.
            rigid_motion: On an arm with rigid joints, their commanded v_r = q̈_r and its
                rates v̇_r, v̈_r, shape ``(3, n)`` (other columns unused; default zeros).

        Returns:
            The terms; σ and the derivatives of q are those of the state (Ψ(x_e)); on an
            arm with rigid joints those of the closed loop with q̈_r = v_r.
        """
        n = self.n
        x = np.ascontiguousarray(x, dtype=float)
        q, dq, th, dth, s, ds = (x[i * n:(i + 1) * n] for i in range(6))
        sv = np.empty((len(STIFFNESS_VALUES), n))
        values = (*self.stiffness.f(s), *self.stiffness.g(q - th),
                  *self.stiffness.dynamics(q, th, s, ds))
        for row, value in enumerate(values):
            sv[row] = value
        out = np.empty((len(TERM_ROWS), n))
        # compiled_model follows changes of the model's gravity and armature
        if self._rigid is None:
            M = nb_fl_terms(compiled_model(self.model), x, sv, self._cB, self._cDm, self._Dl,
                            out)
            tau_rigid = None
        else:
            motion = (np.zeros((3, n)) if rigid_motion is None
                      else np.array(rigid_motion, dtype=float, order="C"))
            tau_rigid = np.empty(n)
            M = nb_fl_terms_rigid(compiled_model(self.model), x, sv, self._cB, self._cDm,
                                  self._Dl, self._order, self._ne, motion, out, tau_rigid)
        ddq, d3q, sigma, dsigma, r0, alpha_sigma, A, C, E, F = out
        return LinearizationTerms(q, dq, ddq, d3q, sigma, dsigma, M, r0, alpha_sigma,
                                  A, C, E, F, A * F - C * E, sv[8].copy(), tau_rigid)

    def solve(self, terms: LinearizationTerms, v_q: np.ndarray, v_k: np.ndarray,
              x: np.ndarray, time: float | None = None,
              stiffness_output: bool = True) -> np.ndarray:
        """The input [τ; u_k] that gives q⁽⁴⁾ = v_q and σ̈ = v_k, eq. (23)/(30).

        Args:
            terms: From :meth:`terms` at ``x``.
            v_q: Desired q⁽⁴⁾ [rad/s⁴], ``(n,)``.
            v_k: Desired σ̈ [N m/(rad s²)], ``(n,)``.
            x: The state (only for the error report).
            time: The time [s] (only for the error report).
            stiffness_output: False for models without a stiffness input (constant
                stiffness): then only q is linearized and u_k = 0. One bool per joint
                ``(n,)`` for a mixed arm (False on its constant-stiffness joints).

        Returns:
            The input, shape ``(2n,)``.

        Raises:
            SingularDecouplingError: If a joint's block of Q is singular at ``x``.
        """
        n = self.n
        gamma = terms.gamma if terms.gamma is not None else np.sign(terms.det)
        u = np.empty(2 * n)
        bad = np.zeros(n, dtype=np.int64)
        v_k = self._zeros if v_k is None else v_k
        M = np.asarray(terms.M, dtype=float)
        if not (M.flags.c_contiguous and M.flags.writeable):
            M = np.array(M, order="C")
        if np.ndim(stiffness_output) == 0:
            flag = bool(stiffness_output)
        else:  # per joint (a mixed arm)
            flag = np.ascontiguousarray(stiffness_output, dtype=np.int64)
        rigid = self.rigid
        if self._rigid is not None:  # the e rows only (r0 holds the rigid joints' motion)
            v_q = np.where(rigid, 0.0, v_q)
            if np.ndim(flag) == 0:
                flag = np.full(n, int(flag), dtype=np.int64)
            flag = np.where(rigid, 0, flag).astype(np.int64)
        status = nb_fl_solve(M, *(_row(a, n) for a in (terms.r0, terms.alpha_sigma, terms.A,
                                                        terms.C, terms.E, terms.F, gamma)),
                             self._cB, _row(v_q, n), _row(v_k, n), flag, u, bad)
        if self._rigid is not None:
            if terms.tau_rigid is None:
                raise ParameterError("terms", "terms without the rigid joints' torque",
                                     "the terms of Linearizer.terms(x, rigid_motion) of this "
                                     "arm (it has rigid joints)")
            u[:n][rigid] = terms.tau_rigid[rigid]
            u[n:][rigid] = 0.0
        if status == SINGULAR_STIFFNESS:
            raise SingularDecouplingError(x, np.flatnonzero(bad), SINGULAR_STIFFNESS_REASON,
                                          time)
        if status == SINGULAR_DECOUPLING:
            raise SingularDecouplingError(x, np.flatnonzero(bad), SINGULAR_REASON, time)
        return u


def _row(value, n: int) -> np.ndarray:
    """A writable C-contiguous float64 ``(n,)`` array (the kernels' one specialization)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not (arr.flags.c_contiguous and arr.flags.writeable):
        arr = np.array(np.broadcast_to(arr, (n,)), order="C")
    return arr

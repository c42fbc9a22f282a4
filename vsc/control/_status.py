"""The status codes of vsc's compiled kernels: how a law or a loop step reports a failure.

A kernel returns ``OK`` or one of these codes, with the details in its failure arrays
(``err_x``, ``info``, ``bad``); :func:`vsc.control._status_errors.kernel_error` turns a code
into the exception the Python classes raise. Codes 1 and 2 are
:data:`vsc.control.linearization.SINGULAR_DECOUPLING` and ``SINGULAR_STIFFNESS``.
"""

# Status codes.
OK = 0
# SINGULAR_DECOUPLING = 1: nb_fl_solve, 2×2 blocks (bad joints)
# SINGULAR_STIFFNESS = 2: nb_fl_solve without stiffness output: σ = 0 (bad joints)
STIFFNESS_RANGE = 3  # check_stiffness in compute_feedforward: info = [joint, σ, low, high]
UNREACHABLE = 4  # solve_slots: info = [joint, σ, low, φ]
FEEDFORWARD_SINGULAR = 5  # ∂(φ, σ)/∂(δ, s) singular (bad joints, err_x nominal state)
FEEDFORWARD_GAMMA = 6  # γ = 0 in the feedforward (bad joints, err_x nominal state)
DIVERGED = 7  # non-finite state after an RK4 step
BOUND = 8  # max |x| beyond the bound after an RK4 step (info[0] = max |x|)
NONFINITE_STAGE = 9  # an RK4 stage state is non-finite
NONFINITE_INPUT = 10  # the controller output is non-finite at a finite state (bad entries)
SCHEDULE_RANGE = 11  # a gain-scheduled law read outside its schedule: info = [t, start, end]

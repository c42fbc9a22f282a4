"""Helpers for tests that start real ``python -m vsc`` processes."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """``preexec_fn`` of a child that must see Ctrl-C as a user would.

    A shell starts background jobs with SIGINT ignored, and an ignored SIGINT is inherited
    across exec: Python then installs no KeyboardInterrupt handler at all. Tests that send
    SIGINT restore its default disposition in the child, so they pass however the test
    run itself was started (a terminal, CI, a background job).
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)

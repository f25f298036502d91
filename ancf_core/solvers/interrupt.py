"""Ctrl-C during a run: ``DeferredInterrupt`` turns SIGINT into a flag.

This module owns the SIGINT handling of long computations. While a run is in the main
thread, SIGINT only sets a flag, which the time driver (``ancf_core.solvers.simulate``)
checks between steps, so an interrupt never lands inside a CasADi call (where it used to
surface as ``SystemError`` or a garbled argument error and lose the run). A second
Ctrl-C raises KeyboardInterrupt at once, for a step that never returns. It does not own
what a driver does at the flag (stop, save, report the status).
"""

from __future__ import annotations

import logging
import signal
import threading
from typing import Any

__all__ = ["DeferredInterrupt"]

logger = logging.getLogger(__name__)


class DeferredInterrupt:
    """Context manager: Ctrl-C (SIGINT) sets ``requested`` instead of raising.

    The first SIGINT only sets the flag, which the driver checks between steps; a
    second one during a run raises KeyboardInterrupt at once (for a step that never
    returns).  Installed only from the main thread and only over Python's default
    handler (a caller with its own SIGINT handling keeps it).  Nested inside another
    ``DeferredInterrupt``, it shares the outer flag and marks a run in progress.

    Parameters
    ----------
    shield : bool -- outside nested runs (setting up, building and writing the
        result), repeated Ctrl-C only set the flag, so that saving the points computed
        so far is never cut short (the CLI's context; SIGQUIT, Ctrl-\\, still aborts)
    stop_runs : bool -- nested runs stop at the flag (default); False lets them finish
        (a sweep stops between points, so that no point is stored cut short)

    Examples
    --------
    >>> with DeferredInterrupt() as sigint:
    ...     sigint.requested
    False
    """

    def __init__(self, *, shield: bool = False, stop_runs: bool = True) -> None:
        self.shield = bool(shield)
        self.stop_runs = bool(stop_runs)
        self._requested = False
        self._previous: Any = None
        self._outer: DeferredInterrupt | None = None
        self._runs = 0  # nested contexts (driver runs) active inside this one

    @property
    def requested(self) -> bool:
        """Whether Ctrl-C was pressed since entering (here or in the outer one)."""
        return self._requested or (self._outer is not None and self._outer.requested)

    def _handle(self, signum: int, frame: Any) -> None:
        if self._requested and (self._runs > 0 or not self.shield):
            raise KeyboardInterrupt
        if self._requested:
            logger.warning("interrupt: saving the points computed so far")
            return
        self._requested = True
        logger.warning(
            "interrupt: stopping at the next consistent point (Ctrl-C again to abort "
            "at once)"
        )

    def __enter__(self) -> DeferredInterrupt:
        if threading.current_thread() is not threading.main_thread():
            return self
        current = signal.getsignal(signal.SIGINT)
        owner = getattr(current, "__self__", None)
        if isinstance(owner, DeferredInterrupt):
            if owner.stop_runs:
                self._outer = owner
                owner._runs += 1
        elif current is signal.default_int_handler:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._outer is not None:
            self._outer._runs -= 1
            self._outer = None
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

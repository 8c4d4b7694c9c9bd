"""Start the gmsh API without changing how the process handles signals.

``gmsh.initialize()`` (gmsh 4.x) resets two signal dispositions of the whole
process: the C library puts SIGPIPE back to its default action, and the Python
wrapper (``interruptible=True``) puts SIGINT back to its default. Python
itself ignores SIGPIPE, so that writing to a pipe whose reader has gone (a
worker process that died, a closed ``| head``) raises ``BrokenPipeError``;
after a plain ``gmsh.initialize()`` the same write kills the interpreter
silently with signal 13 (exit status 141). A sweep whose worker dies, run in
a process that had meshed something before, ended that way. Likewise Ctrl-C
no longer raised ``KeyboardInterrupt``.

:func:`initialize` starts gmsh with ``interruptible=False`` and puts the
SIGPIPE disposition back to what Python had set. Every gmsh start in this
project goes through it.
"""

from __future__ import annotations

import ctypes
import signal
import threading

__all__ = ["initialize"]


def _restore_sigpipe(previous) -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGPIPE, previous)  # sigaction, process-wide
        return
    # signal.signal is refused outside the main thread; the disposition is
    # process-wide, so set it through libc (only SIG_IGN / SIG_DFL can be)
    if previous in (signal.SIG_IGN, signal.SIG_DFL):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.signal.restype = ctypes.c_void_p
        libc.signal.argtypes = (ctypes.c_int, ctypes.c_void_p)
        libc.signal(int(signal.SIGPIPE), int(previous))


def initialize(read_config_files: bool = False) -> bool:
    """Initialise gmsh if it is not yet; return True if this call did it.

    The caller that got True owns the session and calls ``gmsh.finalize()``.
    """
    import gmsh  # imported lazily: gmsh loads a large shared library

    if gmsh.isInitialized():
        return False
    previous = signal.getsignal(signal.SIGPIPE) if hasattr(signal, "SIGPIPE") else None
    gmsh.initialize(readConfigFiles=read_config_files, interruptible=False)
    if previous is not None:
        _restore_sigpipe(previous)
    return True

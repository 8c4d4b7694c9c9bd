"""Starting gmsh leaves the process's signal handling as Python set it.

gmsh's C library resets SIGPIPE to its default action at initialisation; a
process that meshed something and later wrote to a pipe whose reader had died
(a sweep whose worker was killed) then died itself with signal 13 instead of
getting ``BrokenPipeError``. Each check runs in a fresh interpreter, because
the disposition is process-wide and this one may have started gmsh already.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGPIPE"), reason="no SIGPIPE here")

WRITE_TO_DEAD_PIPE = """
import os, signal
r, w = os.pipe()
os.close(r)
try:
    os.write(w, b"x")
except BrokenPipeError:
    print("broken pipe raised")
# Ctrl-C still does what it did before gmsh started (raise, or nothing in a background job)
assert signal.getsignal(signal.SIGINT) == SIGINT_BEFORE, "gmsh changed the SIGINT handler"
print("ok")
"""


def _run(start: str) -> subprocess.CompletedProcess:
    code = (
        "import signal\nSIGINT_BEFORE = signal.getsignal(signal.SIGINT)\n"
        + textwrap.dedent(start)
        + WRITE_TO_DEAD_PIPE
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(
    "start",
    [
        # the mesh generators' context manager
        """
        from fsi_core.mesh.gmsh_cases import gmsh_session
        with gmsh_session() as gmsh:
            gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        """,
        # started from a worker thread (a Dask worker's thread), where signal.signal is refused
        """
        import threading
        from fsi_core.mesh.gmsh_api import initialize
        t = threading.Thread(target=initialize)
        t.start(); t.join()
        import gmsh
        assert gmsh.isInitialized()
        """,
    ],
    ids=["gmsh_session", "worker_thread"],
)
def test_pipe_to_a_dead_reader_raises_after_gmsh_started(start):
    out = _run(start)
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])
    assert out.stdout.split() == ["broken", "pipe", "raised", "ok"]


def test_initialize_reports_ownership_once():
    out = subprocess.run(
        [sys.executable, "-c",
         "from fsi_core.mesh.gmsh_api import initialize\n"
         "import gmsh\n"
         "a = initialize(); b = initialize(); gmsh.finalize()\n"
         "print(a, b)"],
        capture_output=True, text=True, timeout=120,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True", "False"]

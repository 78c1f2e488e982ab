"""The suite's shared set-up, and how its tests run side by side.

``make test`` runs the suite in pytest-xdist workers (``-n auto --dist loadfile``), one per
core: each test file runs whole on one worker, its tests one after another, while another
worker runs another file. So a new test must hold beside files it has never seen, in
another process:

- **Ports and multicast groups**: never a fixed number. Take ``udp_channel`` (a free
  ``udp_multicast`` channel) or ``tcp_port`` (a free TCP port) below, or call
  :mod:`tests.ports` directly; a server that accepts port 0 is given 0.
- **Set-up shared by several tests of a file** (a study run once, a scene rendered once): a
  module-scoped fixture; it runs once, since the file stays on one worker.
- **Set-up shared across files**: a session-scoped fixture here (the Kinova SDK stand-in
  is compiled once per worker).
- **Timing**: another file's tests (a PPO update, a study's two workers) share the cores,
  so a test bounds no wall-clock figure. A file whose tests hold real-time deadlines (the
  emulated arm's 10 ms CAN cycles against CanMico's 50 ms feedback timeout) is marked
  ``pytestmark = pytest.mark.realtime``: ``make test`` runs those after the rest, in one
  process, with no other test beside them.

(``--dist loadgroup`` with ``xdist_group`` would do that inside one run, but pytest-xdist 3.8
groups tests by renaming them through ``item._nodeid``, which pytest 9 no longer reads: with
the locked versions its groups are ignored.)
"""
import os
import signal
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

# A shell that starts the suite as a background job makes it ignore SIGINT, and every command
# a test starts inherits that: the Ctrl-C tests' commands would never see their Ctrl-C. A
# handler (unlike "ignored") is reset to the default in a child at exec.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

sys.path.insert(0, str(Path(__file__).parent))
import kinova_stub  # noqa: E402
from ports import free_tcp_port, free_udp_channel  # noqa: E402


@pytest.fixture
def udp_channel() -> str:
    """A ``udp_multicast`` channel (``GROUP:PORT``) no bus on this machine has open."""
    return free_udp_channel()


@pytest.fixture
def tcp_port() -> int:
    """A TCP port on 127.0.0.1 the OS reports free."""
    return free_tcp_port()


@pytest.fixture(scope="session")
def stub_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The C stand-in of Kinova's SDK (tests/kinova_stub), compiled once per worker."""
    if kinova_stub.compiler() is None:
        pytest.skip("no C compiler (cc) on PATH to build the Kinova SDK stand-in tests/kinova_stub/kinovastub.c")
    return kinova_stub.build(tmp_path_factory.mktemp("kinovastub"))

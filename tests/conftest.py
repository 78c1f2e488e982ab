"""The suite's shared set-up, and how its tests run side by side.

``make test`` runs the suite in pytest-xdist workers (``-n auto --dist loadgroup``), one per
core, so a new test must hold beside tests it has never seen, in another process:

- **Ports and multicast groups**: never a fixed number. Take ``udp_channel`` (a free
  ``udp_multicast`` channel) or ``tcp_port`` (a free TCP port) below, or call
  :mod:`tests.ports` directly; a server that accepts port 0 is given 0.
- **Set-up shared by several tests** (a study run once, a scene rendered once): a
  module-scoped fixture. The tests that use one are kept on one worker (their module's
  group, below), so the set-up runs once, not once per worker.
- **Real-time timing** (a 10 ms CAN cycle against a 50 ms feedback timeout): mark the
  module ``pytestmark = pytest.mark.xdist_group("realtime")``; its tests then run one after
  another on one worker, never beside another such test.
- **Repeated slow set-up across files**: a session-scoped fixture here (the Kinova SDK
  stand-in is compiled once per worker).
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

# Fixture scopes whose value outlives one test: its tests share one worker.
_SHARED_SCOPES = ("module", "package", "class")


@pytest.hookimpl(tryfirst=True)  # before xdist reads the groups
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Groups each test that uses a module-scoped fixture with its module (xdist's
    ``loadgroup``), unless it names a group of its own."""
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        info = getattr(item, "_fixtureinfo", None)
        definitions = info.name2fixturedefs.values() if info is not None else ()
        if any(d[-1].scope in _SHARED_SCOPES for d in definitions if d):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))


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

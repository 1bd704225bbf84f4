"""Fixtures shared by several test modules."""

from __future__ import annotations

import signal

import pytest

# A test session started as a background job of a non-interactive shell (`make test &`, nohup, some CI
# runners) inherits SIGINT ignored, and so would every program a test starts. The programs rightly keep
# an ignored SIGINT ignored (ttutil.shutdown), so the tests that interrupt them would wait in vain: give
# the session the default disposition back (handled signals reset to SIG_DFL across exec, so the
# subprocesses get it too).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def one_torch_thread():
    """Run the test with torch on one thread (small nets: thread start-up costs more than it saves)."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


def _netns_possible() -> bool:
    import shutil
    import subprocess

    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    return subprocess.run(["unshare", "-n", "true"], capture_output=True).returncode == 0


def require_loopback_only() -> list[str]:
    """Before any DDS participant starts: the interfaces this process can reach are loopback only
    (tests/loopback_netns.sh, which make test runs the suite in). Fails where a namespace could have
    been made but was not; where none can be made (no root) the loopback-only DDS configurations
    are all there is, and the test goes on. Returns the interface names."""
    import os
    import socket

    names = [name for _, name in socket.if_nameindex()]
    if names == ["lo"]:
        return names
    if os.environ.get("TRAILER_TWIN_NETNS") != "0" and _netns_possible():
        pytest.fail(
            f"DDS tests run in a network namespace with only lo (here: {', '.join(names)}): "
            "tests/loopback_netns.sh python -m pytest ... (make test does this)"
        )
    return names


@pytest.fixture
def loopback_only():
    return require_loopback_only()


@pytest.fixture
def dds_env(monkeypatch):
    """For a test that speaks DDS: the loopback-only namespace checked; Cyclone on the shipped
    loopback configuration (CYCLONEDDS_URI unset: our code picks the file), a DDS domain of this
    test's own, this checkout on the path of every subprocess. Returns the environment."""
    import os
    import random
    from pathlib import Path

    require_loopback_only()
    monkeypatch.delenv("CYCLONEDDS_URI", raising=False)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 230)))
    monkeypatch.setenv("PYTHONPATH", str(Path(__file__).resolve().parents[1]))
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    return dict(os.environ)

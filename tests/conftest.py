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

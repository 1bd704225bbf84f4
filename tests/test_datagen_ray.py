"""datagen on Ray: the same bits as the local pool, SIGINT-safe, loopback only.

One local Ray instance (2 CPUs, 127.0.0.1, no dashboard) serves both tests: Ray takes seconds to
start. The instance is started by the function the CLI uses (``datagen.ray_backend.init_local_ray``).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from datagen.config import DatagenConfig
from datagen.generate import Interrupted, generate_dataset
from datagen.io import FIELDS, read_dataset
from datagen.ray_backend import WORKER_NICENESS_ENV, init_local_ray

SMALL = dict(trajectories=4, steps=80, seed=5)


@pytest.fixture(scope="module")
def ray_instance():
    ray = init_local_ray(num_cpus=2)
    yield ray
    ray.shutdown()


# ---------------------------------------------------------------------------- sockets, from /proc


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        for c in children.get(p, []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def _socket_inodes(pids: set[int]) -> dict[str, int]:
    inodes = {}
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                try:
                    link = os.readlink(fd)
                except OSError:
                    continue
                if link.startswith("socket:["):
                    inodes[link[8:-1]] = pid
        except OSError:
            continue
    return inodes


def _ip(hex_addr: str) -> str:
    h = hex_addr.split(":")[0]
    if len(h) == 8:  # IPv4, little-endian
        return ".".join(str(int(h[i : i + 2], 16)) for i in (6, 4, 2, 0))
    words = [h[i : i + 8] for i in range(0, 32, 8)]  # IPv6: four little-endian 32-bit words
    b = b"".join(bytes.fromhex(w)[::-1] for w in words)
    if b[:12] == b"\0" * 10 + b"\xff\xff":
        return ".".join(str(x) for x in b[12:])
    return ":".join(b[i : i + 2].hex() for i in range(0, 16, 2))


def _inet_sockets(pids: set[int]) -> list[tuple[int, str, str, str]]:
    """(pid, proto, local ip, remote ip) of every TCP/UDP socket the processes hold."""
    inodes = _socket_inodes(pids)
    out = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        try:
            lines = Path(f"/proc/net/{proto}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[9] in inodes:
                out.append((inodes[f[9]], proto, _ip(f[1]), _ip(f[2])))
    return out


def _unspecified(ip: str) -> bool:
    return ip in ("0.0.0.0", "0000:0000:0000:0000:0000:0000:0000:0000")


# ---------------------------------------------------------------------------- tests


def test_private_instance_runs_its_workers_at_normal_priority(ray_instance) -> None:
    """Ray's default starts workers at nice 15 (every other process first); the private instance does not."""
    from ray import cloudpickle

    def niceness() -> int:
        return os.nice(0)

    module = sys.modules[__name__]
    cloudpickle.register_pickle_by_value(module)  # the workers cannot import this test module
    try:
        got = ray_instance.get(ray_instance.remote(num_cpus=1)(niceness).remote())
    finally:
        cloudpickle.unregister_pickle_by_value(module)
    assert got == int(os.environ.get(WORKER_NICENESS_ENV, "0"))


@pytest.mark.slow
def test_ray_and_local_backends_write_identical_datasets(ray_instance, tmp_path: Path) -> None:
    cfg = DatagenConfig(**SMALL)
    local = read_dataset(generate_dataset(cfg, tmp_path / "local.h5", workers=2, progress=False))
    sockets = []
    probe = threading.Event()

    def watch() -> None:  # the instance's sockets while a Ray run is going on
        while not probe.is_set():
            sockets.extend(_inet_sockets(_descendants(os.getpid()) | {os.getpid()}))
            probe.wait(0.5)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    try:
        ray_ds = read_dataset(generate_dataset(cfg, tmp_path / "ray.h5", workers=2, progress=False, backend="ray"))
    finally:
        probe.set()
        t.join()
    assert ray_ds.ids() == local.ids() and len(local) == SMALL["trajectories"]
    assert ray_ds.config == local.config and ray_ds.dt_s == local.dt_s
    assert ray_ds.attrs == local.attrs and ray_ds.generator == local.generator  # events, coverage, ...
    for a, b in zip(local, ray_ds, strict=True):
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{a.id} {name}")
        assert a.attrs == b.attrs
    # network discipline: every socket of the Ray processes is on loopback, bound and connected
    assert sockets, "no Ray sockets seen"
    bad = {s for s in sockets if not s[2].startswith("127.") or not (s[3].startswith("127.") or _unspecified(s[3]))}
    assert not bad, f"non-loopback sockets: {sorted(bad)[:5]}"
    assert ray_instance.is_initialized()  # a shared instance is left running for the next test


def _task_processes() -> list[int]:
    """Processes running a datagen task (Ray titles a busy worker 'ray::datagen_trajectory')."""
    out = []
    for pid in _descendants(os.getpid()):
        try:
            if b"datagen_trajectory" in Path(f"/proc/{pid}/cmdline").read_bytes():
                out.append(pid)
        except OSError:
            continue
    return out


@pytest.mark.slow
def test_sigint_during_a_ray_run_leaves_no_file_and_no_running_task(ray_instance, tmp_path: Path) -> None:
    out = tmp_path / "big.h5"
    cfg = DatagenConfig(trajectories=60, steps=400, seed=1)
    busy: list[int] = []
    done = threading.Event()

    def interrupt_mid_run() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not done.is_set():
            tmps = list(tmp_path.glob(".big.h5.*.tmp"))
            if tmps and tmps[0].stat().st_size > 50_000:  # trajectories are being written
                busy.extend(_task_processes())
                os.kill(os.getpid(), signal.SIGINT)
                return
            time.sleep(0.05)

    t = threading.Thread(target=interrupt_mid_run, daemon=True)
    t.start()
    try:
        with pytest.raises(Interrupted):
            generate_dataset(cfg, out, workers=2, progress=False, backend="ray")
    finally:
        done.set()
        t.join()
    assert busy, "no datagen task was running when the signal came"
    assert list(tmp_path.iterdir()) == []  # neither the dataset nor its temp file
    ray = ray_instance
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        free = ray.available_resources().get("CPU", 0.0)
        if free == ray.cluster_resources()["CPU"] and not _task_processes():
            break
        time.sleep(0.2)
    assert ray.available_resources().get("CPU", 0.0) == ray.cluster_resources()["CPU"], "a task still holds a CPU"
    assert _task_processes() == [], "a datagen task is still running"
    # the instance is healthy afterwards: a new run on it works
    small = generate_dataset(
        DatagenConfig(trajectories=1, steps=20, seed=2), tmp_path / "after.h5", workers=2, progress=False, backend="ray"
    )
    assert len(read_dataset(small)) == 1

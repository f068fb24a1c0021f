"""The DDS environment of the project's processes (no ROS imports, so it can run first).

Tests, benchmarks, demos and CI keep DDS on this machine (loopback discovery) and give each
run a ROS_DOMAIN_ID of its own, leased through a lock file so that parallel runs on one
machine never see each other.
"""

from __future__ import annotations

import fcntl
import os
import random
import signal
import subprocess
from pathlib import Path

FASTDDS_PROFILE = Path(__file__).with_name('dds') / 'fastdds.xml'
LEASE_DIR = Path(os.environ.get('SLED_ROS_LEASE_DIR', '/tmp/sled_ros-domains'))
DOMAINS = range(1, 101)  # valid for any participant count on Linux


def use_project_dds_profile(environ=os.environ) -> None:
    """Fast DDS writer defaults of the project (a short heartbeat), unless the user has a file.
    Must run before the first rclpy.init of the process."""
    environ.setdefault('FASTDDS_DEFAULT_PROFILES_FILE', str(FASTDDS_PROFILE))


def end_processes(*procs: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """End processes this one started, by their PIDs: SIGINT (the nodes close cleanly, a
    recorder its bag), then SIGKILL for any that has not ended within timeout_s."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def keep_dds_local(environ=os.environ) -> None:
    """Discovery on the loopback interface only, unless the caller chose a range."""
    environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


class DomainLease:
    """A ROS domain id no other process of this machine holds while the lease is open.

        with DomainLease() as domain_id: ...
    """

    def __init__(self, prefer: int | None = None):
        self.prefer = prefer
        self.domain_id: int | None = None
        self._file = None

    def acquire(self) -> int:
        LEASE_DIR.mkdir(parents=True, exist_ok=True)
        order = list(DOMAINS)
        random.shuffle(order)
        if self.prefer in DOMAINS:
            order.insert(0, self.prefer)
        for domain in order:
            handle = open(LEASE_DIR / f'{domain}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            self._file, self.domain_id = handle, domain
            return domain
        raise RuntimeError(f'no free ROS domain id in {DOMAINS.start}..{DOMAINS.stop - 1} ({LEASE_DIR})')

    def release(self) -> None:
        if self._file is not None:
            fcntl.flock(self._file, fcntl.LOCK_UN)
            self._file.close()
            self._file = None

    def __enter__(self) -> int:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def share_dir() -> Path | None:
    """share/sled_ros of this installation: from the ament index (AMENT_PREFIX_PATH), else
    under the running Python's prefix (a pip install), else the source tree's root."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        return Path(get_package_share_directory('sled_ros'))
    except (ImportError, PackageNotFoundError, LookupError, OSError):  # OSError: no AMENT_PREFIX_PATH
        pass
    import sys
    for candidate in (Path(sys.prefix) / 'share' / 'sled_ros', Path(__file__).resolve().parents[1]):
        if (candidate / 'config' / 'holloman_1961.yaml').exists():
            return candidate
    return None


def config_file(name: str = 'holloman_1961.yaml') -> Path | None:
    """An installed parameter file of the package (None if it cannot be found)."""
    root = share_dir()
    return root / 'config' / name if root else None

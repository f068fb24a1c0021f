"""The DDS environment of the project's processes (no ROS imports, so it can run first; what
only some of its functions need is imported in them, for every `sled` command runs its
clean_stale_shared_memory).

Tests, benchmarks, demos and CI keep DDS on this machine (loopback discovery) and give each
run a ROS_DOMAIN_ID of its own, leased through a lock file so that parallel runs on one
machine never see each other.
"""

from __future__ import annotations

import fcntl
import os
import re
import signal
from pathlib import Path

FASTDDS_PROFILE = Path(__file__).with_name('dds') / 'fastdds.xml'
LOOPBACK_MARKER = '<!-- sled_ros: loopback transports -->'
LOOPBACK_TRANSPORTS = ('<userTransports><transport_id>sled_ros_loopback</transport_id></userTransports>'
                       '<useBuiltinTransports>false</useBuiltinTransports>')
SHM_DIR = Path('/dev/shm')
SHM_LOCK_FILE = re.compile(r'fastdds_(?:[0-9a-f]{16}|port\d{1,5})_el')  # a segment's or a port's lock
LEASE_DIR = Path(os.environ.get('SLED_ROS_LEASE_DIR', '/tmp/sled_ros-domains'))
DOMAINS = range(1, 101)  # valid for any participant count on Linux


def use_project_dds_profile(environ=os.environ) -> None:
    """The project's Fast DDS settings (docs/flow-control.md), unless the user has a file of
    their own; with LOCALHOST discovery, also a UDP transport on the loopback interface only.
    Removes the shared-memory files of Fast DDS processes that died (clean_stale_shared_memory).
    Must run before the first rclpy.init of the process."""
    clean_stale_shared_memory()
    if 'FASTDDS_DEFAULT_PROFILES_FILE' not in environ:
        local = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
        environ['FASTDDS_DEFAULT_PROFILES_FILE'] = str(loopback_profile() if local else FASTDDS_PROFILE)


def loopback_profile() -> Path:
    """The project's profile with its participant on the loopback transport alone, written
    once per version of the profile to this user's temporary folder."""
    import hashlib
    import tempfile
    text = FASTDDS_PROFILE.read_text().replace(LOOPBACK_MARKER, LOOPBACK_TRANSPORTS)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    folder = Path(tempfile.gettempdir()) / f'sled_ros-{os.getuid()}'
    path = folder / f'fastdds-loopback-{digest}.xml'
    if not path.exists():
        folder.mkdir(mode=0o700, exist_ok=True)
        partial = path.with_suffix(f'.{os.getpid()}.part')
        partial.write_text(text)
        os.replace(partial, path)  # whole or absent, for a process starting beside this one
    return path


def clean_stale_shared_memory(directory: Path = SHM_DIR) -> int:
    """Remove the shared-memory files (Fast DDS segments and ports in /dev/shm) of processes
    that are gone, whatever their age, as `fastdds shm clean` does: a segment's or port's owner
    holds a lock on its `_el` file while it lives, so a lock that can be taken marks a dead
    owner (a killed process), unless a live process has the files open or mapped (one that is
    just making its own and has not locked it yet). Only this user's files. Returns the number
    of files removed."""
    try:
        names = os.listdir(directory)
    except OSError:
        return 0
    removed, in_use = 0, None
    for name in names:
        if not SHM_LOCK_FILE.fullmatch(name):
            continue
        lock = directory / name
        base = name[:-len('_el')]
        try:
            if lock.stat().st_uid != os.getuid():
                continue
            with open(lock, 'rb') as handle:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises while the owner lives
                in_use = open_shared_memory(directory) if in_use is None else in_use
                victims = (base, f'sem.{base}_mutex', name)
                if any(str(directory / victim) in in_use for victim in victims):
                    continue
                for victim in victims:
                    try:
                        (directory / victim).unlink()
                        removed += 1
                    except FileNotFoundError:
                        pass
        except OSError:  # held (BlockingIOError), gone meanwhile, or not ours to remove
            continue
    return removed


def open_shared_memory(directory: Path = SHM_DIR) -> set[str]:
    """The paths under `directory` that a live process other than this one has open or mapped
    (those this user may see: its own processes, every process for root)."""
    prefix, found, me = f'{directory}/', set(), str(os.getpid())
    for pid in os.listdir('/proc'):
        if not pid.isdigit() or pid == me:
            continue
        try:
            for fd in os.listdir(f'/proc/{pid}/fd'):
                try:
                    target = os.readlink(f'/proc/{pid}/fd/{fd}')
                except OSError:
                    continue
                if target.startswith(prefix):
                    found.add(target.removesuffix(' (deleted)'))
            with open(f'/proc/{pid}/maps') as maps:
                found.update(line.split(None, 5)[5].strip() for line in maps if prefix in line)
        except (OSError, IndexError):
            continue
    return found


def end_processes(*procs: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """End processes this one started, by their PIDs: SIGINT (the nodes close cleanly, a
    recorder its bag), then SIGKILL for any that has not ended within timeout_s."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    import subprocess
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
        import random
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

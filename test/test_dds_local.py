"""DDS stays on this machine when discovery is LOCALHOST: every socket Fast DDS reads from is
on the loopback interface, and the shared memory of a killed process is cleaned up
(docs/flow-control.md, DDS on one machine)."""

import fcntl
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import REFERENCE, start_sled
from sled_ros import ros_env

SHM = ros_env.SHM_DIR


def sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of each UDP socket of process pid, from /proc."""
    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            link = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if link.startswith('socket:['):
            inodes.add(link[len('socket:['):-1])
    found = []
    for line in Path(f'/proc/{pid}/net/udp').read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            address, port = fields[1].split(':')
            found.append((socket.inet_ntoa(struct.pack('<I', int(address, 16))), int(port, 16)))
    return found


def unread_bytes(pid: int, port: int) -> int:
    for line in Path(f'/proc/{pid}/net/udp').read_text().splitlines()[1:]:
        fields = line.split()
        if int(fields[1].split(':')[1], 16) == port:
            return int(fields[4].split(':')[1], 16)
    raise LookupError(port)


def node_env(**extra) -> dict:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', **extra)
    env.pop('FASTDDS_DEFAULT_PROFILES_FILE', None)  # the process chooses its profile itself
    return env


@pytest.fixture
def params_node():
    with ros_env.DomainLease() as domain_id:
        proc = subprocess.Popen([sys.executable, '-P', '-m', 'sled_ros.nodes.params'], env=node_env(ROS_DOMAIN_ID=str(domain_id)),
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            unicast = 7400 + 250 * domain_id + 10  # the RTPS port of its first participant
            deadline = time.monotonic() + 60
            while unicast not in [port for _, port in sockets(proc.pid)]:
                assert proc.poll() is None and time.monotonic() < deadline
                time.sleep(0.1)
            yield proc
        finally:
            ros_env.end_processes(proc)


def test_every_socket_the_node_reads_is_on_the_loopback_interface(params_node):
    """The sockets off the loopback interface are the send sockets of rmw_fastrtps's own UDP
    transport, which it opens in LOCALHOST mode whatever the profile says: a datagram sent
    to one stays unread."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    outside = [(address, port) for address, port in sockets(params_node.pid) if address != '127.0.0.1']
    for address, port in outside:
        probe.sendto(b'x' * 100, ('127.0.0.1' if address == '0.0.0.0' else address, port))
    time.sleep(1.0)  # a reader would have taken it by now
    assert all(unread_bytes(params_node.pid, port) > 0 for _, port in outside)


def test_the_ports_of_the_domain_are_on_the_loopback_interface(params_node):
    listening = [(address, port) for address, port in sockets(params_node.pid) if port < 32768]
    assert listening
    assert {address for address, _ in listening} == {'127.0.0.1'}


def lock_files() -> set[str]:
    return {name for name in os.listdir(SHM) if ros_env.SHM_LOCK_FILE.fullmatch(name)}


def fast_dds_files() -> set[str]:
    return {name for name in os.listdir(SHM) if 'fastdds_' in name}


def shared_memory_of(pid: int) -> set[str]:
    """The Fast DDS files in /dev/shm a process has open or mapped (read from /proc here, not by
    the code under test)."""
    names = {os.path.basename(os.readlink(f'/proc/{pid}/fd/{fd}')) for fd in os.listdir(f'/proc/{pid}/fd')
             if os.readlink(f'/proc/{pid}/fd/{fd}').startswith(f'{SHM}/')}
    with open(f'/proc/{pid}/maps') as maps:
        names |= {os.path.basename(line.split()[-1]) for line in maps if f'{SHM}/' in line}
    return {name.removesuffix(' (deleted)') for name in names if 'fastdds_' in name}


def test_the_shared_memory_of_a_killed_demo_is_gone_after_one_more_start(tmp_path, params_node):
    """The files the demo had open or mapped, but the live params node's, are gone after one
    more command; the params node's are kept."""
    before = fast_dds_files()
    demo = start_sled('demo', '--config', REFERENCE, cwd=tmp_path, env=node_env())  # it leases a domain
    try:
        deadline = time.monotonic() + 60
        while not lock_files() - before:
            assert demo.poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        time.sleep(0.5)
        kept = shared_memory_of(params_node.pid)
        own = shared_memory_of(demo.pid) - kept
        demo.send_signal(signal.SIGKILL)
        demo.wait()
    finally:
        ros_env.end_processes(demo)
    assert own & fast_dds_files()  # what the kill left
    started = start_sled('modes', '--config', REFERENCE, cwd=tmp_path, env=node_env())  # at once, young files or not
    try:
        started.communicate(timeout=60)
    finally:
        ros_env.end_processes(started)
    assert started.returncode == 0
    assert not own & fast_dds_files()
    assert kept and kept <= fast_dds_files()


def live_locks() -> set[str]:
    """Lock files some live process holds."""
    held = set()
    for name in lock_files():
        try:
            with open(SHM / name, 'rb') as handle:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            held.add(name)
        except OSError:
            pass
    return held

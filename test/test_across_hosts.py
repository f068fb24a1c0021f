"""Two hosts: the simulator (with sled_params) on one, the recorder and the analyzer on the
other, in two network namespaces joined by a veth pair that the test makes. The namespaces
have no interface but their loopback and the veth, so nothing leaves this machine; DDS
discovers across the veth (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) on a leased domain id, over
UDP only (no shared memory, which would bypass the "network")."""

import os
import subprocess
import sys
import time

import pytest

from sled_ros.telemetry import cdr, topics
from sled_ros import ros_env
from sled_ros.bag import Bag
from sled_ros.model import resolve
from sled_ros.model.parameter_files import to_parameter_yaml

UDP_ONLY = '''<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor><transport_id>udp</transport_id><type>UDPv4</type></transport_descriptor>
    </transport_descriptors>
    <participant profile_name="udp_only" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="sled_ros_writer" is_default_profile="true">
      <times><heartbeat_period><sec>0</sec><nanosec>5000000</nanosec></heartbeat_period></times>
    </data_writer>
  </profiles>
</dds>
'''


def sh(*args, check=True):
    return subprocess.run(list(args), capture_output=True, text=True, check=check)


@pytest.fixture
def two_hosts():
    """(host A, host B): namespaces with one veth between them, 10.201.N.1 and .2."""
    lease = ros_env.DomainLease()
    domain = lease.acquire()
    tag = f'{os.getpid() % 10000}{domain}'
    a, b, va, vb = f'sleda{tag}', f'sledb{tag}', f'va{tag}', f'vb{tag}'
    try:
        sh('ip', 'netns', 'add', a)
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        lease.release()
        pytest.skip(f'network namespaces cannot be made here ({getattr(exc, "stderr", exc)!s}'.strip() + ')')
    try:
        sh('ip', 'netns', 'add', b)
        sh('ip', 'link', 'add', va, 'type', 'veth', 'peer', 'name', vb)
        for ns, dev, ip in ((a, va, 1), (b, vb, 2)):
            sh('ip', 'link', 'set', dev, 'netns', ns)
            sh('ip', 'netns', 'exec', ns, 'ip', 'addr', 'add', f'10.201.{domain}.{ip}/24', 'dev', dev)
            sh('ip', 'netns', 'exec', ns, 'ip', 'link', 'set', dev, 'up')
            sh('ip', 'netns', 'exec', ns, 'ip', 'link', 'set', 'lo', 'up')
            sh('ip', 'netns', 'exec', ns, 'ip', 'route', 'add', '224.0.0.0/4', 'dev', dev)
        yield domain, (a, f'10.201.{domain}.1', va), (b, f'10.201.{domain}.2', vb)
    finally:
        sh('ip', 'netns', 'del', a, check=False)
        sh('ip', 'netns', 'del', b, check=False)
        lease.release()


def test_simulator_on_one_host_recorder_and_analyzer_on_another(two_hosts, tmp_path):
    domain, (host_a, ip_a, veth_a), (host_b, ip_b, _) = two_hosts
    profile = tmp_path / 'udp_only.xml'
    profile.write_text(UDP_ONLY)
    config = tmp_path / 'run.yaml'
    config.write_text(to_parameter_yaml(resolve({'profile.u0': 300.0, 'profile.u_max': 300.0, 'profile.hold_s': 2.0})))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
               FASTDDS_DEFAULT_PROFILES_FILE=str(profile))
    root = tmp_path / 'bags'

    def node(host, peer, module, *args):
        return subprocess.Popen(['ip', 'netns', 'exec', host, sys.executable, '-P', '-m', f'sled_ros.nodes.{module}',
                                 '--ros-args', *args], env=dict(env, ROS_STATIC_PEERS=peer), cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    procs = [node(host_b, ip_a, 'recorder', '-p', f'root:={root}'),
             node(host_b, ip_a, 'analyzer', '-p', 'window_s:=0.5', '-p', 'hop_s:=0.25'),
             node(host_a, ip_b, 'params', '-p', f'config_file:={config}'),
             node(host_a, ip_b, 'simulator', '-p', 'time_scale:=0.0', '-p', 'min_subscribers:=2',
                  '-p', 'config_wait_s:=30.0')]
    try:
        deadline = time.monotonic() + 90
        while not (root.is_dir() and any((p / 'metadata.yaml').exists() for p in root.iterdir())):
            assert time.monotonic() < deadline, 'no complete bag on host B'
            assert all(p.poll() is None for p in procs), 'a node ended early'
            time.sleep(0.2)
    finally:
        ros_env.end_processes(*procs, timeout_s=15.0)  # ip netns exec execs the node: these are the nodes' PIDs
    sent = int(sh('ip', 'netns', 'exec', host_a, 'cat', f'/sys/class/net/{veth_a}/statistics/tx_bytes').stdout)
    (bag_dir,) = [p for p in root.iterdir() if p.is_dir()]
    bag = Bag(bag_dir)
    raws = [raw for _, _, raw in bag.messages([topics.SLIPPERS])]
    stamps = cdr.TelemetryDecoder().decode(topics.SLIPPERS, raws)['stamp']
    assert list(stamps) == [k * 1_000_000 for k in range(2001)]  # every sample crossed the veth
    assert sent > sum(len(r) for r in raws)  # through the veth, not shared memory
    assert bag.topics[topics.ANALYSIS].count > 0  # the analyzer on B analysed the stream from A
    assert bag.topics[topics.CONFIG].count >= 1

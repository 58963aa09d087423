"""The network island (omnifleet_ros/network_island.py): the switch's impairments on their own, then
real DDS between processes in separate network namespaces, over the island's interfaces (not
loopback), under blackout, delay and blocked multicast."""
from __future__ import annotations

import random
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omnifleet_ros.network_island import (PROFILES, Island, LinkProfile, LossChannel, Switch,
                                          available)
from omnifleet_ros.testing import ros_env, unique_domain_id

CHATTER = str(Path(__file__).with_name('island_chatter.py'))
BROADCAST = b'\xff' * 6
MULTICAST = b'\x01\x00\x5e\x7f\x00\x01'


# The switch's logic, over socket pairs standing in for TAP devices -----------------------------------

def _frame(dst: bytes, src_id: int, payload: bytes = b'x' * 50) -> bytes:
    return dst + bytes([2, 0, 0, 0, 0, src_id]) + b'\x08\x00' + payload


class _Bench:
    def __init__(self, hosts, clock):
        self.switch = Switch(seed=3, clock=clock)
        self.peer = {}
        for host in hosts:
            a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
            a.setblocking(False)
            b.setblocking(False)
            self.switch.add_port(host, a.fileno())
            self.peer[host] = (a, b)

    def send(self, host, frame, now):
        self.switch.receive(self.switch.ports[host], frame, now)

    def received(self, host):
        out = []
        while True:
            try:
                out.append(self.peer[host][1].recv(65536))
            except BlockingIOError:
                return out


def test_the_switch_floods_learns_and_impairs_each_link():
    now = [0.0]
    bench = _Bench(['fleet', 'robot1', 'robot2'], clock=lambda: now[0])
    bench.send('robot1', _frame(BROADCAST, 1), 0.0)
    assert len(bench.received('fleet')) == 1 and len(bench.received('robot2')) == 1
    assert bench.received('robot1') == []                        # never back to the sender
    unicast = _frame(bytes([2, 0, 0, 0, 0, 1]), 0)               # to robot1's MAC, learned above
    bench.send('fleet', unicast, 0.0)
    assert bench.received('robot1') == [unicast] and bench.received('robot2') == []

    bench.switch.set_profile('robot2', PROFILES['blackout'])
    bench.send('robot1', _frame(BROADCAST, 1), 0.0)
    bench.send('robot2', _frame(BROADCAST, 2), 0.0)
    assert bench.received('robot2') == [] and len(bench.received('fleet')) == 1
    assert bench.switch.stats()['robot2']['blacked_out'] == 2

    bench.switch.set_profile('robot2', PROFILES['no_multicast'])
    bench.send('robot1', _frame(MULTICAST, 1), 0.0)
    assert bench.received('robot2') == [] and len(bench.received('fleet')) == 1
    bench.send('robot1', _frame(BROADCAST, 1), 0.0)              # other traffic still passes
    assert len(bench.received('robot2')) == 1

    bench.switch.set_profile('robot2', LinkProfile(delay_s=0.05, jitter_s=0.02))
    for k in range(200):
        bench.send('robot1', _frame(BROADCAST, 1, payload=k.to_bytes(2, 'big') * 25), k * 0.001)
    early = bench.received('robot2')      # a draw of N(50 ms, 20 ms) below 0 passes at once
    assert len(early) < 20, f'{len(early)} of 200 frames were not held'
    now[0] = 1.0
    bench.switch.deliver_due(now[0])
    got = [int.from_bytes(f[14:16], 'big') for f in early + bench.received('robot2')]
    assert sorted(got) == list(range(200))
    assert got != sorted(got), 'a 20 ms jitter on 1 ms spacing must reorder frames'


@pytest.mark.parametrize('loss, burst', [(0.05, 1.0), (0.20, 8.0)])
def test_the_loss_channel_has_the_asked_mean_and_burst_length(loss, burst):
    channel = LossChannel(random.Random(7), loss, burst)
    drops = [channel.drops() for _ in range(200_000)]
    bursts, run = [], 0
    for d in drops:
        if d:
            run += 1
        elif run:
            bursts.append(run)
            run = 0
    assert sum(drops) / len(drops) == pytest.approx(loss, rel=0.08)
    assert sum(bursts) / len(bursts) == pytest.approx(burst, rel=0.08)


def test_a_bad_profile_is_refused_by_name():
    for bad, field in (({'loss': 1.0}, 'loss'), ({'delay_s': 1e308}, 'delay_s'),
                       ({'burst': 0.5}, 'burst'), ({'lag': 1}, 'unknown')):
        with pytest.raises(ValueError, match=field):
            LinkProfile.from_dict(bad)


# Real DDS across namespaces ----------------------------------------------------------------------

pytestmark_island = pytest.mark.skipif(available() is not None, reason=f'no island: {available()}')


def _heard(proc) -> int:
    counts = [int(m.group(1)) for m in map(re.compile(r'^heard (\d+)').match, proc.lines) if m]
    return counts[-1] if counts else 0


def _wait_heard(proc, at_least: int, timeout_s: float) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if _heard(proc) >= at_least:
            return _heard(proc)
        time.sleep(0.1)
    raise AssertionError(f'heard {_heard(proc)} < {at_least} within {timeout_s} s:\n{proc.output_tail()}')


def _chatter(island, env, seconds, talk_env=None, listen_env=None):
    talk = island.run('fleet', [sys.executable, CHATTER, 'talk', str(seconds)], env={**env, **(talk_env or {})})
    listen = island.run('robot1', [sys.executable, CHATTER, 'listen', str(seconds)],
                        env={**env, **(listen_env or {})})
    listen.wait_for_line('^listening', 20.0)
    return talk, listen


@pytestmark_island
def test_dds_crosses_the_island_which_has_no_way_out():
    env = ros_env(unique_domain_id(), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    with Island(['fleet', 'robot1']) as island:
        for host in island.hosts:
            routes = subprocess.run(['ip', '-n', island.namespace(host), 'route', 'show'],
                                    capture_output=True, text=True).stdout
            assert 'default' not in routes, routes
        _, listen = _chatter(island, env, 30)
        _wait_heard(listen, 10, 15.0)
        stats = island.stats()
        assert stats['robot1']['frames_down'] > 10 and stats['fleet']['frames_up'] > 10
    assert not [ns for ns in subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True)
                .stdout.split() if ns.startswith(island.prefix)], 'namespaces left behind'


@pytestmark_island
def test_a_blackout_silences_the_link_and_traffic_resumes_after_it():
    env = ros_env(unique_domain_id(), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    with Island(['fleet', 'robot1']) as island:
        _, listen = _chatter(island, env, 40)
        _wait_heard(listen, 10, 15.0)
        island.set_profile('robot1', PROFILES['blackout'])
        time.sleep(1.5)                     # the 1 Hz count line and frames in flight settle
        during = _heard(listen)
        time.sleep(2.0)
        assert _heard(listen) == during, 'messages crossed a blacked-out link'
        island.set_profile('robot1', PROFILES['clean'])
        _wait_heard(listen, during + 10, 15.0)


@pytestmark_island
def test_with_multicast_blocked_only_static_peers_discover_each_other():
    env = ros_env(unique_domain_id(), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    with Island(['fleet', 'robot1']) as island:
        island.set_profile('fleet', PROFILES['no_multicast'])
        island.set_profile('robot1', PROFILES['no_multicast'])
        _, listen = _chatter(island, env, 6)
        listen.wait(30)
        assert _heard(listen) == 0, 'discovered each other although multicast was blocked'
        assert island.stats()['robot1']['multicast_blocked'] > 0
        _, listen = _chatter(island, env, 30,
                             talk_env={'ROS_STATIC_PEERS': island.address('robot1')},
                             listen_env={'ROS_STATIC_PEERS': island.address('fleet')})
        _wait_heard(listen, 10, 20.0)


@pytestmark_island
def test_a_delayed_link_delays_each_message_by_its_profile():
    env = ros_env(unique_domain_id(), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    with Island(['fleet', 'robot1']) as island:
        island.set_profile('robot1', PROFILES['delay50'])       # 50 +- 20 ms on robot1's link
        _, listen = _chatter(island, env, 8)
        listen.wait(40)
        match = listen.wait_for_line(r'^latency (\S+) (\S+)', 5.0)
    p50 = float(match.group(1))
    assert _heard(listen) > 20
    assert 0.035 <= p50 <= 0.25, f'median one-way delay {p50 * 1e3:.0f} ms, profile 50 +- 20 ms'

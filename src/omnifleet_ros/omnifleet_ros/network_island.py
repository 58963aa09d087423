"""A network island for tests and benchmarks: hosts in Linux network namespaces, joined by a userspace
switch that loses, delays, reorders and blacks out frames per host link (no rclpy).

Layout: one namespace per host (``<prefix>-<host>``), each with loopback and one interface ``eth0``
on ``10.213.<net>.0/24`` and a route for multicast (DDS discovery) on it, and nothing else: no default
route, so no packet can leave the island. Each ``eth0`` is a TAP device whose other end is held by the
switch process (``python -m omnifleet_ros.network_island switch``), which forwards Ethernet frames
between the hosts (a learning switch that floods broadcast, multicast and unknown destinations).

Why a userspace switch: this kernel has no ``netem`` qdisc and no nftables ``queue``, so delay and
reordering cannot be had from the kernel; the switch applies every impairment itself, per host link
and per direction, from a seeded generator:
- ``loss``: the mean fraction of frames lost; ``burst``: the mean length of a loss burst in frames
  (1 = independent losses; more = a Gilbert-Elliott two-state channel with that mean burst length);
- ``delay_s`` and ``jitter_s``: each frame is held ``delay + N(0, jitter)`` (at least 0) seconds, so
  frames overtake each other (reordering) when the jitter is large beside their spacing;
- ``blackout``: every frame dropped (a robot behind a rack);
- ``multicast``: False drops IPv4 multicast frames (discovery must then use static peers).
A frame between hosts A and B passes A's uplink and B's downlink: the losses of both apply and the
delays add.

Control: the test process writes one JSON object per line to the switch's stdin
(``{"set": "robot1", "profile": {"loss": 0.05}}``, ``{"stats": true}``) and reads its stdout
(``ready``, ``stats {...}``). Needs root (``ip netns``) and ``/dev/net/tun``; :func:`available` says why
not where either is missing.
"""
from __future__ import annotations

import argparse
import dataclasses
import fcntl
import heapq
import json
import os
import random
import re
import select
import shutil
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

TUNSETIFF = 0x400454CA
IFF_TAP = 0x0002
IFF_NO_PI = 0x1000
MAX_HOSTS = 250
# The switch stands for network hardware, which does not wait for busy hosts: it runs at a higher
# priority than the deployment's processes, and each host's TAP queue holds a discovery burst (the
# kernel drops what the queue cannot hold before the switch reads it: Island.stats' queue_dropped).
TAP_QUEUE_FRAMES = 10000
SWITCH_NICE = -10
#: Every process of a deployment in the island takes this Fast DDS profile (fastdds_fleet.xml: no
#: type propagation; docs/network.md says why).
FASTDDS_PROFILE = Path(__file__).with_name('fastdds_fleet.xml')
DDS_ENV = {'FASTDDS_DEFAULT_PROFILES_FILE': str(FASTDDS_PROFILE)}
HOST_NAME = re.compile(r'^[a-z][a-z0-9_]{0,15}$')


@dataclass
class LinkProfile:
    """The impairments of one host's link, applied each way (see the module docstring)."""

    loss: float = 0.0
    burst: float = 1.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    blackout: bool = False
    multicast: bool = True

    def __post_init__(self) -> None:
        if not 0.0 <= self.loss < 1.0:
            raise ValueError(f'loss: {self.loss} is not a fraction in [0, 1)')
        if not 1.0 <= self.burst <= 1e4:
            raise ValueError(f'burst: {self.burst} frames is outside 1..10000')
        for name in ('delay_s', 'jitter_s'):
            value = getattr(self, name)
            if not 0.0 <= value <= 10.0:
                raise ValueError(f'{name}: {value} s is outside 0..10 s')

    @classmethod
    def from_dict(cls, values: dict) -> 'LinkProfile':
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f'unknown link profile field(s) {sorted(unknown)}; known: {sorted(known)}')
        return cls(**values)


#: The profiles of the deployment issue, by name.
PROFILES: dict[str, LinkProfile] = {
    'clean': LinkProfile(),
    'loss5': LinkProfile(loss=0.05),
    'burst20': LinkProfile(loss=0.20, burst=8.0),
    'delay50': LinkProfile(delay_s=0.050, jitter_s=0.020),
    'blackout': LinkProfile(blackout=True),
    'no_multicast': LinkProfile(multicast=False),
}


class LossChannel:
    """Gilbert-Elliott loss: a good state that passes every frame and a bad state that drops every
    frame, with the transition probabilities that give mean loss ``loss`` and mean burst ``burst``."""

    def __init__(self, rng: random.Random, loss: float = 0.0, burst: float = 1.0):
        self.rng = rng
        self.bad = False
        self.configure(loss, burst)

    def configure(self, loss: float, burst: float) -> None:
        self.loss = loss
        self.p_recover = 1.0 / burst                      # bad -> good
        # Stationary bad fraction p_fail / (p_fail + p_recover) = loss.
        self.p_fail = loss * self.p_recover / (1.0 - loss) if loss > 0 else 0.0
        self.p_fail = min(self.p_fail, 1.0)

    def drops(self) -> bool:
        if self.loss <= 0.0:
            self.bad = False
            return False
        if self.bad:
            self.bad = self.rng.random() >= self.p_recover
        else:
            self.bad = self.rng.random() < self.p_fail
        return self.bad


def is_ipv4_multicast(frame: bytes) -> bool:
    """An Ethernet frame to an IPv4 multicast MAC (01:00:5e:...)."""
    return frame[0:3] == b'\x01\x00\x5e'


def is_flooded(frame: bytes) -> bool:
    """Broadcast or multicast destination (the group bit of the first octet)."""
    return bool(frame[0] & 1)


@dataclass
class LinkCounters:
    frames_up: int = 0          # frames the host sent
    frames_down: int = 0        # frames delivered to the host
    lost_up: int = 0
    lost_down: int = 0
    blacked_out: int = 0
    multicast_blocked: int = 0


@dataclass
class _Port:
    host: str
    fd: int
    profile: LinkProfile
    up: LossChannel
    down: LossChannel
    counters: LinkCounters = field(default_factory=LinkCounters)


class Switch:
    """The forwarding and impairment logic over a set of ports (file descriptors of TAP devices, or any
    datagram-like fds in tests). ``poll(timeout_s)`` moves frames; ``deliver_due(now)`` writes held ones."""

    def __init__(self, seed: int = 0, clock=time.monotonic):
        self.seed = seed
        self.clock = clock
        self.ports: dict[str, _Port] = {}
        self.by_fd: dict[int, _Port] = {}
        self.macs: dict[bytes, _Port] = {}
        self._held: list[tuple[float, int, int, bytes]] = []
        self._count = 0

    def add_port(self, host: str, fd: int, profile: LinkProfile | None = None) -> None:
        profile = profile or LinkProfile()
        rng_up = random.Random(f'{self.seed}/{host}/up')
        rng_down = random.Random(f'{self.seed}/{host}/down')
        port = _Port(host, fd, profile, LossChannel(rng_up, profile.loss, profile.burst),
                     LossChannel(rng_down, profile.loss, profile.burst))
        self.ports[host] = port
        self.by_fd[fd] = port

    def set_profile(self, host: str, profile: LinkProfile) -> None:
        port = self.ports[host]
        port.profile = profile
        port.up.configure(profile.loss, profile.burst)
        port.down.configure(profile.loss, profile.burst)

    def _delay(self, port: _Port, rng: random.Random) -> float:
        p = port.profile
        if p.delay_s <= 0.0 and p.jitter_s <= 0.0:
            return 0.0
        return max(0.0, rng.gauss(p.delay_s, p.jitter_s) if p.jitter_s > 0 else p.delay_s)

    @staticmethod
    def _cut_off(port: _Port, multicast: bool) -> bool:
        """The port's link passes nothing (blackout) or no multicast: counted, and True."""
        if port.profile.blackout:
            port.counters.blacked_out += 1
            return True
        if multicast and not port.profile.multicast:
            port.counters.multicast_blocked += 1
            return True
        return False

    def receive(self, src: _Port, frame: bytes, now: float) -> None:
        """A frame from ``src``'s host: impair its uplink, forward, impair each downlink, hold or write."""
        if len(frame) < 14:
            return
        src.counters.frames_up += 1
        multicast = is_ipv4_multicast(frame)
        if self._cut_off(src, multicast):
            return
        if src.up.drops():
            src.counters.lost_up += 1
            return
        self.macs[frame[6:12]] = src
        if is_flooded(frame):
            targets = [p for p in self.ports.values() if p is not src]
        else:
            dst = self.macs.get(frame[0:6])
            targets = [dst] if dst is not None and dst is not src else \
                [p for p in self.ports.values() if p is not src]
        up_delay = self._delay(src, src.up.rng)
        for dst in targets:
            if self._cut_off(dst, multicast):
                continue
            if dst.down.drops():
                dst.counters.lost_down += 1
                continue
            due = now + up_delay + self._delay(dst, dst.down.rng)
            if due <= now:
                self._write(dst, frame)
            else:
                self._count += 1
                heapq.heappush(self._held, (due, self._count, dst.fd, frame))

    def _write(self, dst: _Port, frame: bytes) -> None:
        try:
            os.write(dst.fd, frame)
            dst.counters.frames_down += 1
        except OSError:
            pass        # the interface is down or gone: the frame is lost, as on a wire

    def deliver_due(self, now: float) -> None:
        while self._held and self._held[0][0] <= now:
            _, _, fd, frame = heapq.heappop(self._held)
            port = self.by_fd.get(fd)
            if port is not None and not port.profile.blackout:
                self._write(port, frame)

    def next_due_s(self) -> float | None:
        return self._held[0][0] if self._held else None

    def poll(self, timeout_s: float, extra_fds: tuple[int, ...] = ()) -> list[int]:
        """Wait up to ``timeout_s`` (less when a held frame falls due), move frames; return which of
        ``extra_fds`` are readable."""
        now = self.clock()
        due = self.next_due_s()
        if due is not None:
            timeout_s = max(0.0, min(timeout_s, due - now))
        readable, _, _ = select.select(list(self.by_fd) + list(extra_fds), [], [], timeout_s)
        now = self.clock()
        for fd in readable:
            port = self.by_fd.get(fd)
            if port is None:
                continue
            for _ in range(64):         # drain a burst without starving the others
                try:
                    frame = os.read(fd, 65536)
                except BlockingIOError:
                    break
                except OSError:
                    break
                self.receive(port, frame, now)
        self.deliver_due(self.clock())
        return [fd for fd in readable if fd in extra_fds]

    def stats(self) -> dict:
        return {host: dataclasses.asdict(p.counters) for host, p in self.ports.items()}


# The island: namespaces, TAP devices and the switch process ----------------------------------------

def available() -> str | None:
    """None when an island can be made here, else why not (for a test's skip reason)."""
    if os.geteuid() != 0:
        return 'network namespaces need root (ip netns)'
    if shutil.which('ip') is None:
        return 'iproute2 (the ip command) is not installed'
    if not os.path.exists('/dev/net/tun'):
        return '/dev/net/tun is missing (TAP devices for the island switch)'
    return None


def _ip(*args: str) -> None:
    result = subprocess.run(['ip', *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f'ip {" ".join(args)} failed: {result.stderr.strip()}')


def _open_tap(name: str) -> int:
    fd = os.open('/dev/net/tun', os.O_RDWR | os.O_NONBLOCK)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack('16sH', name.encode(), IFF_TAP | IFF_NO_PI))
    return fd


def namespace_name(prefix: str, host: str) -> str:
    return f'{prefix}-{host}'


def host_address(net: int, index: int) -> str:
    return f'10.213.{net}.{index + 1}'


def _serve(prefix: str, net: int, hosts: list[str], seed: int) -> int:
    """The switch process: make a TAP per host, move it into the host's namespace as eth0 with its
    address, then forward until stdin closes."""
    switch = Switch(seed=seed)
    try:
        os.setpriority(os.PRIO_PROCESS, 0, SWITCH_NICE)
    except OSError:
        pass
    for i, host in enumerate(hosts):
        tap = f'oft{os.getpid() % 100000}x{i}'
        fd = _open_tap(tap)
        ns = namespace_name(prefix, host)
        _ip('link', 'set', tap, 'netns', ns)
        _ip('-n', ns, 'link', 'set', tap, 'name', 'eth0')
        _ip('-n', ns, 'addr', 'add', f'{host_address(net, i)}/24', 'dev', 'eth0')
        _ip('-n', ns, 'link', 'set', 'eth0', 'txqueuelen', str(TAP_QUEUE_FRAMES))
        _ip('-n', ns, 'link', 'set', 'eth0', 'up')
        _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', 'eth0')
        switch.add_port(host, fd)
    print('ready', flush=True)
    stdin = sys.stdin.fileno()
    os.set_blocking(stdin, False)
    pending = b''
    while True:
        if switch.poll(0.2, extra_fds=(stdin,)):
            try:
                chunk = os.read(stdin, 65536)
            except BlockingIOError:
                continue
            if not chunk:
                return 0
            pending += chunk
            while b'\n' in pending:
                line, pending = pending.split(b'\n', 1)
                _command(switch, line)


def _command(switch: Switch, line: bytes) -> None:
    try:
        request = json.loads(line)
        if 'set' in request:
            switch.set_profile(request['set'], LinkProfile.from_dict(request.get('profile', {})))
            print(f'set {request["set"]}', flush=True)
        if request.get('stats'):
            print('stats ' + json.dumps(switch.stats()), flush=True)
    except (ValueError, KeyError, TypeError) as exc:
        print(f'error {exc}', flush=True)


class Island:
    """Context manager: the namespaces, the switch process, and processes started in the hosts.

    ``Island(['fleet', 'robot1'])``; ``island.run('robot1', argv, env)`` starts a process in that
    host (an ``omnifleet_ros.testing.Process``); ``island.set_profile('robot1', PROFILES['loss5'])``
    changes its link at once; leaving the context ends every process by its pid, then the switch,
    then deletes every namespace, also when the test failed.
    """

    def __init__(self, hosts: list[str], seed: int = 0):
        for host in hosts:
            if not HOST_NAME.match(host):
                raise ValueError(f'host {host!r}: use 1-16 lowercase letters, digits or _')
        if not 0 < len(hosts) <= MAX_HOSTS or len(set(hosts)) != len(hosts):
            raise ValueError(f'hosts: 1..{MAX_HOSTS} distinct names, got {hosts}')
        self.hosts = list(hosts)
        self.seed = seed
        self.net = os.getpid() % 250 + 1
        self.prefix = f'ofi{os.getpid()}'
        self.processes: list = []
        self._switch = None

    def namespace(self, host: str) -> str:
        return namespace_name(self.prefix, host)

    def address(self, host: str) -> str:
        return host_address(self.net, self.hosts.index(host))

    def __enter__(self) -> 'Island':
        from omnifleet_ros.testing import Process
        why = available()
        if why:
            raise RuntimeError(why)
        remove_stale_islands()
        try:
            for host in self.hosts:
                ns = self.namespace(host)
                _ip('netns', 'add', ns)
                _ip('-n', ns, 'link', 'set', 'lo', 'up')
            self._switch = Process([sys.executable, '-m', 'omnifleet_ros.network_island', 'switch',
                                    '--prefix', self.prefix, '--net', str(self.net),
                                    '--seed', str(self.seed), *self.hosts], name='island-switch',
                                   stdin=True)
            self._switch.wait_for_line(r'^ready$', 20.0)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def run(self, host: str, argv: list[str], env: dict | None = None, name: str | None = None,
            stdin: bool = False):
        """Start ``argv`` inside ``host``'s namespace (``ip netns exec`` execs it: same pid);
        ``stdin``: a pipe to it (``proc.send``)."""
        from omnifleet_ros.testing import Process
        proc = Process(['ip', 'netns', 'exec', self.namespace(host), *argv], env=env,
                       name=name or f'{host}:{Path(argv[0]).name}', stdin=stdin)
        self.processes.append(proc)
        return proc

    def _ask(self, request: dict, answer: str) -> str:
        start = len(self._switch.lines)
        self._switch.send(json.dumps(request) + '\n')
        return self._switch.wait_for_line(rf'^({answer}|error .*)', 10.0, start=start).group(0)

    def set_profile(self, host: str, profile: LinkProfile) -> None:
        line = self._ask({'set': host, 'profile': dataclasses.asdict(profile)}, f'set {host}')
        if line.startswith('error'):
            raise ValueError(line)

    def stats(self) -> dict:
        """Per host: the switch's counters (frames each way, lost, blacked out, multicast blocked)
        and ``queue_dropped``, the frames the host sent that its TAP queue dropped before the switch
        read them (the island itself, not a profile, lost them)."""
        out = json.loads(self._ask({'stats': True}, r'stats .*')[len('stats '):])
        for host in self.hosts:
            out[host]['queue_dropped'] = _tx_dropped(self.namespace(host))
        return out

    def __exit__(self, *exc) -> None:
        for proc in reversed(self.processes):
            proc.stop()
        if self._switch is not None:
            self._switch.stop()
        for host in self.hosts:
            _delete_namespace(self.namespace(host))


def _tx_dropped(ns: str) -> int:
    """The TX drops of ``ns``'s eth0 (frames its TAP queue could not hold)."""
    result = subprocess.run(['ip', '-n', ns, '-s', '-j', 'link', 'show', 'eth0'],
                            capture_output=True, text=True)
    if result.returncode != 0:
        return 0
    return int(json.loads(result.stdout)[0]['stats64']['tx']['dropped'])


def _delete_namespace(ns: str) -> None:
    pids = subprocess.run(['ip', 'netns', 'pids', ns], capture_output=True, text=True).stdout.split()
    for pid in pids:
        try:
            os.kill(int(pid), 9)
        except (ProcessLookupError, ValueError):
            pass
    subprocess.run(['ip', 'netns', 'del', ns], capture_output=True)


def remove_stale_islands() -> list[str]:
    """Delete the namespaces of islands whose owning process is gone (a test killed mid-run)."""
    listed = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    removed = []
    for line in listed.splitlines():
        ns = line.split()[0] if line.split() else ''
        match = re.match(r'^ofi(\d+)-', ns)
        if match and not Path(f'/proc/{match.group(1)}').exists():
            _delete_namespace(ns)
            removed.append(ns)
    return removed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='network_island', description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    serve = sub.add_parser('switch', help='run the island switch (started by Island)')
    serve.add_argument('--prefix', required=True)
    serve.add_argument('--net', type=int, required=True)
    serve.add_argument('--seed', type=int, default=0)
    serve.add_argument('hosts', nargs='+')
    args = parser.parse_args(argv)
    return _serve(args.prefix, args.net, args.hosts, args.seed)


if __name__ == '__main__':
    sys.exit(main())

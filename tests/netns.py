"""Hosts for multi-host tests: Linux network namespaces joined by veth links to a bridge in a namespace of its own.

Each host is a namespace with one interface, `eth0`, on the network 10.231.0.0/24 (only inside these namespaces:
the machine's own namespace gets no address and no route). A process runs on a host through `ip netns exec`, which
switches namespaces and execs the command, so the process started is the command itself (its pid is the
service's, a signal reaches it). The test process talks to the hosts from a thread that joined one host's
namespace (`Network.thread_on`): sockets belong to the namespace of the thread that opens them. Needs root.
"""

import contextlib
import ctypes
import os
import re
import shutil
import signal
import subprocess
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

SUBNET = "10.231.0"
CLONE_NEWNET = 0x40000000
T = TypeVar("T")


def netns_unavailable() -> str | None:
    """Why namespaces cannot be made here, or None."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    if shutil.which("ip") is None:
        return "iproute2's ip is not installed"
    return None


def ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def delete_namespace(namespace: str) -> None:
    """Kill what still runs in it (a daemon that outlived its test), then remove it."""
    pids = subprocess.run(["ip", "netns", "pids", namespace], capture_output=True, text=True).stdout.split()
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(int(pid), signal.SIGKILL)
    subprocess.run(["ip", "netns", "del", namespace], capture_output=True)


def sweep_stale_namespaces() -> None:
    """Namespaces `lvp<pid>-*` of test runs whose process is gone (killed before their teardown ran)."""
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    for line in listed.splitlines():
        if (match := re.match(r"(lvp(\d+)-\S+)", line)) and not os.path.exists(f"/proc/{match.group(2)}"):
            delete_namespace(match.group(1))


@dataclass
class Host:
    name: str
    namespace: str
    address: str
    link: str  # its veth end on the bridge: down, the host is cut off


@dataclass
class Network:
    """Namespaces named `<tag>-<host>` (tag `lvp<pid>`); `close` removes them all, with their links and anything
    still running in them."""

    tag: str
    hosts: dict[str, Host] = field(default_factory=dict)
    _executors: list[ThreadPoolExecutor] = field(default_factory=list)

    def __post_init__(self) -> None:
        sweep_stale_namespaces()
        self.bridge = f"{self.tag}-bridge"
        ip("netns", "add", self.bridge)
        ip("-n", self.bridge, "link", "add", "br0", "type", "bridge")
        ip("-n", self.bridge, "link", "set", "br0", "up")

    def add_host(self, name: str) -> Host:
        index = len(self.hosts) + 1
        host = Host(name, f"{self.tag}-{name}", f"{SUBNET}.{index}", f"veth{index}")
        ip("netns", "add", host.namespace)
        ip("-n", self.bridge, "link", "add", host.link, "type", "veth", "peer", "name", "eth0", "netns", host.namespace)
        ip("-n", self.bridge, "link", "set", host.link, "master", "br0", "up")
        ip("-n", host.namespace, "addr", "add", f"{host.address}/24", "dev", "eth0")
        ip("-n", host.namespace, "link", "set", "eth0", "up")
        # A host's traffic to its own address goes through its loopback device.
        ip("-n", host.namespace, "link", "set", "lo", "up")
        self.hosts[name] = host
        return host

    def set_link(self, host: Host, up: bool) -> None:
        ip("-n", self.bridge, "link", "set", host.link, "up" if up else "down")

    def command(self, host: Host, argv: list[str]) -> list[str]:
        return ["ip", "netns", "exec", host.namespace, *argv]

    def spawn(self, host: Host, argv: list[str], env: dict[str, str], log: Path, cwd: Path) -> subprocess.Popen:
        cwd.mkdir(parents=True, exist_ok=True)
        with log.open("ab") as out:
            return subprocess.Popen(self.command(host, argv), env=env, cwd=cwd, stdout=out, stderr=subprocess.STDOUT)

    def thread_on(self, host: Host) -> "HostThread":
        executor = ThreadPoolExecutor(max_workers=1, initializer=_join_namespace, initargs=(host.namespace,))
        self._executors.append(executor)
        return HostThread(executor)

    def close(self) -> None:
        for executor in self._executors:
            executor.shutdown(wait=False, cancel_futures=True)
        for host in self.hosts.values():
            delete_namespace(host.namespace)
        delete_namespace(self.bridge)


@dataclass
class HostThread:
    """One thread in a host's namespace: what it calls opens its sockets there."""

    executor: ThreadPoolExecutor

    def call(self, fn: Callable[[], T]) -> T:
        return self.executor.submit(fn).result()


def _join_namespace(namespace: str) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    fd = os.open(f"/run/netns/{namespace}", os.O_RDONLY)
    try:
        if libc.setns(fd, CLONE_NEWNET) != 0:
            raise OSError(ctypes.get_errno(), f"setns into {namespace}")
    finally:
        os.close(fd)

"""Two hosts through ``stepopt serve router``: two network namespaces linked by a veth pair.

Namespace A (10.x.y.1) runs the router and the planner (client mode, connected to
the router); namespace B (10.x.y.2) runs ``stepopt query`` (client mode, connected
to the router across the veth link). Skipped, with the reason, where namespaces
cannot be made (not root, no ``ip``, no CAP_NET_ADMIN).
"""

from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from servicekit import JsonLog

pytestmark = pytest.mark.service

ROOT = Path(__file__).resolve().parents[1]
SCENE_FILE = ROOT / "models/scenes/example.json"
PORT = 7447


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], check=False, capture_output=True, text=True, timeout=10)


@pytest.fixture()
def two_hosts():
    """Namespaces A and B linked by veth; yields (ns_a, ns_b, addr_a); removed afterwards."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2) to create network namespaces")
    if os.geteuid() != 0:
        pytest.skip("creating network namespaces needs root (CAP_NET_ADMIN)")
    tag = f"{os.getpid() % 10000}{random.randrange(100)}"
    ns_a, ns_b = f"stepoptA{tag}", f"stepoptB{tag}"
    veth_a, veth_b = f"vsa{tag}", f"vsb{tag}"
    net = f"10.{random.randrange(200, 250)}.{random.randrange(1, 250)}"
    r = _ip("netns", "add", ns_a)
    if r.returncode != 0:
        pytest.skip(f"cannot create a network namespace: {r.stderr.strip()}")
    try:
        steps = [
            ("netns", "add", ns_b),
            ("link", "add", veth_a, "type", "veth", "peer", "name", veth_b),
            ("link", "set", veth_a, "netns", ns_a),
            ("link", "set", veth_b, "netns", ns_b),
            ("-n", ns_a, "addr", "add", f"{net}.1/24", "dev", veth_a),
            ("-n", ns_b, "addr", "add", f"{net}.2/24", "dev", veth_b),
            ("-n", ns_a, "link", "set", veth_a, "up"),
            ("-n", ns_b, "link", "set", veth_b, "up"),
            ("-n", ns_a, "link", "set", "lo", "up"),
            ("-n", ns_b, "link", "set", "lo", "up"),
        ]
        for step in steps:
            r = _ip(*step)
            if r.returncode != 0:
                pytest.skip(f"cannot set up the veth link (`ip {' '.join(step)}`): {r.stderr.strip()}")
        yield ns_a, ns_b, f"{net}.1"
    finally:
        _ip("netns", "del", ns_a)  # deleting a namespace deletes its end of the veth pair
        _ip("netns", "del", ns_b)


def _in_ns(ns: str, *cmd: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, *cmd], cwd=ROOT, **kw)


def test_query_from_another_namespace_is_planned_through_the_router(two_hosts) -> None:
    ns_a, ns_b, addr_a = two_hosts
    router_ep = f"tcp/{addr_a}:{PORT}"
    procs = []
    try:
        router = _in_ns(
            ns_a, "-m", "services.router", "--listen", router_ep, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        procs.append(router)
        assert router.stderr is not None
        router_log = JsonLog(router.stderr)
        assert router_log.wait_event("ready", 60.0) is not None, (
            f"the router listens on {router_ep} before the planner connects: {router_log.lines[-5:]}"
        )
        procs.append(
            _in_ns(
                ns_a,
                "-m",
                "services.planner",
                "--mode",
                "client",
                "--connect",
                router_ep,
                "--prefix",
                "far",
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        code = "import sys; from services.commands.query import main; sys.exit(main(sys.argv[1:]))"
        q = _in_ns(
            ns_b,
            "-c",
            code,
            str(SCENE_FILE),
            "--mode",
            "client",
            "--connect",
            router_ep,
            "--prefix",
            "far",
            "--timeout",
            "60",
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        out, err = q.communicate(timeout=120)
        assert q.returncode == 0, err.decode()
        plan = json.loads(out)
        assert plan["stats"]["verified"] and len(plan["footsteps"]) >= 2

        # The client namespace has no route to the planner except the router: nothing listens there.
        direct = _in_ns(
            ns_b,
            "-c",
            code,
            str(SCENE_FILE),
            "--connect",
            f"tcp/{addr_a}:{PORT + 1}",
            "--prefix",
            "far",
            "--timeout",
            "1",
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        _, err = direct.communicate(timeout=60)
        assert direct.returncode == 3, "no planner reachable without the router"
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

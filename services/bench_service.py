"""Latency and load of the planner service, measured from other processes (run by hand).

    python -m services.bench_service latency [-n 1000] [--json FILE]
    python -m services.bench_service load [--clients 4] [--rate 20] [--duration 60] [--json FILE]
    python -m services.bench_service echo [-n 2000] [--work-ms 0 3] [--json FILE]

Both start ``python -m services.planner`` on a free loopback port (or use
``--connect EP`` to measure a running service) and query it from this process
(latency) or from ``--clients`` client processes (load).

latency: one client, a cold plan of ``models/scenes/example.json`` first, then
``n`` warm replans, each with the goal moved by ``N(0, 2 cm)`` in x and y. For each
reply: round trip ``rt`` [ms] at the client, ``solve_ms`` (solver time, plan stats),
``plan_ms`` (the service's wall time of the whole ``planner.plan`` call), ``handled_ms``
(arrival of the query to encoding of the reply). It reports ``rt - solve_ms``
(includes the planner's own search and verification), ``rt - plan_ms`` (the service's
overhead: transport, decoding, encoding), split into ``handled_ms - plan_ms`` (decoding
and hand-over inside the service) and ``rt - handled_ms`` (Zenoh both ways, reply
encoding, the client's own encoding and decoding). Last, a second client's first plan
(``second_client_cold_ms``): cold for that client, on the NLPs the service already built.

echo: the floor under the latency figures. A bare Zenoh echo in another process (a
queryable whose callback busy-waits ``--work-ms`` and replies with a 1.7 kB payload,
as big as a plan) is queried with a 400-byte payload, as big as a request; reports the
round trip minus the work, per ``--work-ms`` value.

load: every client warms up (its cold plan builds its NLP), then all send at
``rate`` Hz for ``duration`` s (a period already over is skipped, not caught up;
all clients in phase unless ``--stagger``),
each request with a unique ``request_id``; a reply counts once, when its id matches
an outstanding request of that client. Reports sent, answered, lost, duplicated,
mismatched, errors by code, and round-trip percentiles.
"""

from __future__ import annotations

import argparse
import copy
import json
import multiprocessing as mp
import os
import platform
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE_FILE = ROOT / "models/scenes/example.json"


def free_endpoint() -> str:
    """A loopback TCP endpoint nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


@contextmanager
def planner_process(connect: str | None, workers: int, processes: bool = False) -> Iterator[str]:
    """Yield the endpoint of a planner service: ``connect`` as given, or a fresh subprocess
    (with worker processes if ``processes``)."""
    if connect is not None:
        yield connect
        return
    ep = free_endpoint()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "services.planner",
            "--listen",
            ep,
            "--workers",
            str(workers),
            "--log-level",
            "WARNING",
            *(["--processes"] if processes else []),
        ],
        cwd=ROOT,
    )
    try:
        yield ep
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def percentiles(v: np.ndarray | list[float]) -> dict[str, float]:
    """p50, p90, p99, max and mean of ``v`` [ms]."""
    a = np.asarray(v, dtype=float)
    if a.size == 0:
        return {}
    return {
        "p50": float(np.percentile(a, 50)),
        "p90": float(np.percentile(a, 90)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }


def machine() -> dict[str, Any]:
    """Where the figures were measured."""
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()}


def moved_goal(scene: dict[str, Any], rng: np.random.Generator, sigma: float = 0.02) -> dict[str, Any]:
    """``scene`` with its goal moved by ``N(0, sigma)`` [m] in x and y."""
    s = copy.deepcopy(scene)
    s["goal"]["x"] += float(rng.normal(0.0, sigma))
    s["goal"]["y"] += float(rng.normal(0.0, sigma))
    return s


def run_latency(n: int = 1000, connect: str | None = None, seed: int = 0, processes: bool = False) -> dict[str, Any]:
    """``n`` warm replans by query from this process; return the figures (see module doc)."""
    from services.client import PlannerClient
    from services.zenoh_session import ZenohConfig

    scene = json.loads(SCENE_FILE.read_text())
    rng = np.random.default_rng(seed)
    with (
        planner_process(connect, workers=2, processes=processes) as ep,
        PlannerClient(ZenohConfig(connect=(ep,))) as client,
    ):
        if not client.wait_ready(60.0):
            raise RuntimeError(f"no planner service on {ep}")
        t0 = time.perf_counter()
        client.plan(scene, timeout=60.0)
        cold_ms = (time.perf_counter() - t0) * 1e3
        rt, solve, plan_ms, handled, warm = [], [], [], [], 0
        for _ in range(n):
            s = moved_goal(scene, rng)
            t0 = time.perf_counter()
            p = client.plan(s, timeout=10.0)
            rt.append((time.perf_counter() - t0) * 1e3)
            solve.append(p["stats"]["solve_ms"])
            plan_ms.append(p["service"]["plan_ms"])
            handled.append(p["service"]["handled_ms"])
            warm += bool(p["stats"]["warm"])
        with PlannerClient(ZenohConfig(connect=(ep,)), client_id="second-client") as second:
            second.wait_ready(10.0)
            t0 = time.perf_counter()
            second.plan(scene, timeout=60.0)  # cold for this client, but the NLPs are the service's
            second_cold_ms = (time.perf_counter() - t0) * 1e3
    rt_a, solve_a, plan_a, handled_a = np.array(rt), np.array(solve), np.array(plan_ms), np.array(handled)
    return {
        "n": n,
        "warm": warm,
        "worker_processes": processes,
        "cold_ms": cold_ms,
        "second_client_cold_ms": second_cold_ms,
        "machine": machine(),
        "round_trip_ms": percentiles(rt_a),
        "solve_ms": percentiles(solve_a),
        "plan_call_ms": percentiles(plan_a),
        "overhead_vs_solve_ms": percentiles(rt_a - solve_a),
        "overhead_vs_plan_call_ms": percentiles(rt_a - plan_a),
        "service_decode_ms": percentiles(handled_a - plan_a),
        "transport_ms": percentiles(rt_a - handled_a),
    }


def echo_server(listen: str) -> None:
    """A queryable ``bench/echo`` that busy-waits the float in the payload [ms], then replies (run as a child)."""
    from services.zenoh_session import ZenohConfig, open_session

    session = open_session(ZenohConfig(mode="peer", listen=(listen,), connect=()))
    reply = b"x" * 1700

    def on_query(query: Any) -> None:
        with query:
            work_s = float(query.payload.to_bytes().split(b":")[0]) / 1e3
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < work_s:
                pass
            query.reply("bench/echo", reply)

    queryable = session.declare_queryable("bench/echo", on_query)
    token = session.liveliness().declare_token("bench/alive/echo")  # both kept alive by these names
    while queryable is not None and token is not None:
        time.sleep(3600)


def run_echo(n: int = 2000, work_ms: tuple[float, ...] = (0.0, 3.0)) -> dict[str, Any]:
    """Round trips to :func:`echo_server` in a child process, minus its work, for each ``work_ms``."""
    from services.zenoh_session import ZenohConfig, open_session

    ep = free_endpoint()
    proc = subprocess.Popen([sys.executable, "-m", "services.bench_service", "echo-server", ep], cwd=ROOT)
    try:
        session = open_session(ZenohConfig(connect=(ep,)))
        deadline = time.monotonic() + 30
        while not list(session.liveliness().get("bench/alive/echo", timeout=1.0)):
            if time.monotonic() > deadline:
                raise RuntimeError(f"no echo server on {ep}")
        querier = session.declare_querier("bench/echo", timeout=2.0)
        out: dict[str, Any] = {"n": n, "machine": machine(), "rows": []}
        for w in work_ms:
            payload = f"{w}:".encode() + b"x" * 400
            rts = []
            for _ in range(n + 100):
                t0 = time.perf_counter()
                reply = querier.get(payload=payload).recv()
                assert reply.ok is not None, "echo server replied with an error"
                reply.ok.payload.to_bytes()
                rts.append((time.perf_counter() - t0) * 1e3 - w)
            out["rows"].append({"work_ms": w, "round_trip_minus_work_ms": percentiles(rts[100:])})
        session.close()
        return out
    finally:
        proc.terminate()
        proc.wait(10)


def _load_client(
    k: int, clients: int, ep: str, rate: float, duration: float, stagger: bool, ready: Any, out: Any
) -> None:
    """One load client (own process): warm up, wait for the others (``ready`` barrier), then query
    at ``rate`` Hz. Like a controller, a period that is already over is skipped, not caught up."""
    from services.client import PlannerClient, ServiceError
    from services.zenoh_session import ZenohConfig

    scene = json.loads(SCENE_FILE.read_text())
    rng = np.random.default_rng(k)
    sent: list[str] = []
    answered: dict[str | None, int] = {}  # by the request_id of each reply (None: a reply without one)
    mismatched = 0
    errors: dict[str, int] = {}
    rts: list[float] = []
    with PlannerClient(ZenohConfig(connect=(ep,)), client_id=f"load-{k}") as c:
        c.wait_ready(60.0)
        for _ in range(50):  # the service may be busy warming the others up
            try:
                c.plan(scene, timeout=60.0)
                break
            except ServiceError:
                time.sleep(0.2)
        ready.wait(600)
        period = 1.0 / rate
        if stagger:  # independent clients: spread their phases over one period
            time.sleep(period * k / clients)
        t_start = time.perf_counter()
        i = 0
        while time.perf_counter() - t_start < duration:
            rid = f"load-{k}-{i}"
            sent.append(rid)
            t0 = time.perf_counter()
            try:
                p = c.plan(moved_goal(scene, rng), request_id=rid, timeout=2.0)
                got = p.get("request_id")
                if got in answered or got not in sent:
                    mismatched += 1
                answered[got] = answered.get(got, 0) + 1
                rts.append((time.perf_counter() - t0) * 1e3)
            except ServiceError as e:
                errors[e.code] = errors.get(e.code, 0) + 1
            i += 1
            next_slot = max(i, int((time.perf_counter() - t_start) / period) + 1)  # skip missed periods
            time.sleep(max(0.0, t_start + next_slot * period - time.perf_counter()))
    out.put(
        {
            "client": k,
            "sent": len(sent),
            "answered": len(answered),
            "duplicated": sum(v - 1 for v in answered.values()),
            "mismatched": mismatched,
            "lost": len(set(sent) - set(answered)) - sum(errors.values()),
            "errors": errors,
            "rt_ms": rts,
        }
    )


def run_load(
    clients: int = 4,
    rate: float = 20.0,
    duration: float = 60.0,
    workers: int = 4,
    connect: str | None = None,
    stagger: bool = False,
    processes: bool = False,
) -> dict[str, Any]:
    """``clients`` processes at ``rate`` Hz each for ``duration`` s; return the figures (see module doc)."""
    ctx = mp.get_context("spawn")
    with planner_process(connect, workers=workers, processes=processes) as ep:
        out = ctx.Queue()
        ready = ctx.Barrier(clients)  # every client warm (cold plan done) before the measured phase
        procs = [
            ctx.Process(target=_load_client, args=(k, clients, ep, rate, duration, stagger, ready, out))
            for k in range(clients)
        ]
        for p in procs:
            p.start()
        results = [out.get(timeout=duration + 300) for _ in procs]
        for p in procs:
            p.join(30)
    rt = np.concatenate([np.array(r.pop("rt_ms")) for r in results]) if results else np.array([])
    errors: dict[str, int] = {}
    for r in results:
        for code, n in r["errors"].items():
            errors[code] = errors.get(code, 0) + n
    return {
        "clients": clients,
        "rate_hz": rate,
        "duration_s": duration,
        "workers": workers,
        "stagger": stagger,
        "worker_processes": processes,
        "machine": machine(),
        "sent": sum(r["sent"] for r in results),
        "answered": sum(r["answered"] for r in results),
        "lost": sum(r["lost"] for r in results),
        "duplicated": sum(r["duplicated"] for r in results),
        "mismatched": sum(r["mismatched"] for r in results),
        "errors": errors,
        "round_trip_ms": percentiles(rt),
        "per_client": sorted(results, key=lambda r: r["client"]),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.bench_service", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    lat = sub.add_parser("latency", help="1000 warm replans by query from a second process")
    lat.add_argument("-n", type=int, default=1000)
    load = sub.add_parser("load", help="several clients at a fixed rate")
    load.add_argument("--clients", type=int, default=4)
    load.add_argument("--rate", type=float, default=20.0, help="queries per second per client [Hz]")
    load.add_argument("--duration", type=float, default=60.0, help="[s]")
    load.add_argument("--workers", type=int, default=4)
    load.add_argument(
        "--stagger",
        action="store_true",
        help="spread the clients' phases over one period (default: all in phase, the worst case)",
    )
    echo = sub.add_parser("echo", help="the floor: a bare Zenoh echo in another process")
    echo.add_argument("-n", type=int, default=2000)
    echo.add_argument(
        "--work-ms",
        type=float,
        nargs="+",
        default=[0.0, 3.0],
        help="server busy time before replying [ms] (a replan's planning call is about 3 ms)",
    )
    echo.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    srv = sub.add_parser("echo-server", help=argparse.SUPPRESS)
    srv.add_argument("listen")
    for sp in (lat, load):
        sp.add_argument("--connect", metavar="EP", help="measure a running service instead of starting one")
        sp.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
        sp.add_argument("--processes", action="store_true", help="the service solves in worker processes")
    args = p.parse_args(argv)
    if args.what == "echo-server":
        echo_server(args.listen)
        return 0
    if args.what == "echo":
        res = run_echo(args.n, tuple(args.work_ms))
    elif args.what == "latency":
        res = run_latency(args.n, args.connect, processes=args.processes)
    else:
        res = run_load(args.clients, args.rate, args.duration, args.workers, args.connect, args.stagger, args.processes)
    text = json.dumps(res, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

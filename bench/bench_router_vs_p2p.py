"""One-way latency through a router between two network namespaces, against
direct peer-to-peer in the same run (issue 8), and through a locked-down router
(mutual TLS + access control, the manifest's ``secure = true``). Needs root
and iproute2.

Hosts: tbb-a 10.79.0.1 (publisher), tbb-b 10.79.0.2 (subscriber), tbb-r
10.79.0.3 (router), all on a bridge. The one clock of the kernel is shared,
so publisher stamps and subscriber arrival times are comparable.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time

import numpy as np

HOSTS = {"tbb-a": "10.79.0.1", "tbb-b": "10.79.0.2", "tbb-r": "10.79.0.3"}
N = 3000
KEY = "tb/bench/robot/1/cmd"  # a key the access control lets the controller publish


def sh(*cmd: str) -> None:
    subprocess.run(cmd, check=True, capture_output=True)


def setup() -> None:
    teardown()
    sh("ip", "link", "add", "tbbbr", "type", "bridge")
    sh("ip", "link", "set", "tbbbr", "up")
    for h, addr in HOSTS.items():
        sh("ip", "netns", "add", h)
        sh("ip", "link", "add", f"v{h}", "type", "veth", "peer", "name", f"p{h}")
        sh("ip", "link", "set", f"v{h}", "netns", h)
        sh("ip", "netns", "exec", h, "ip", "addr", "add", f"{addr}/24", "dev", f"v{h}")
        sh("ip", "netns", "exec", h, "ip", "link", "set", f"v{h}", "up")
        sh("ip", "netns", "exec", h, "ip", "link", "set", "lo", "up")
        sh("ip", "link", "set", f"p{h}", "master", "tbbbr")
        sh("ip", "link", "set", f"p{h}", "up")


def teardown() -> None:
    for h in HOSTS:
        subprocess.run(["ip", "netns", "del", h], capture_output=True)
    subprocess.run(["ip", "link", "del", "tbbbr"], capture_output=True)


def role(name: str, mode: str, endpoint_args: list[str]) -> None:
    """Run in a namespace: 'sub' prints latencies as JSON; 'pub' sends N stamped puts."""
    from testbed.transport.zenoh import ZenohArgs, open_session

    listen = tuple(a[2:] for a in endpoint_args if a.startswith("l="))
    connect = tuple(a[2:] for a in endpoint_args if a.startswith("c="))
    certs = next((a[6:] for a in endpoint_args if a.startswith("certs=")), None)
    identity = ("robot_1" if name == "sub" else "controller") if certs else None
    sys.setswitchinterval(0.0005)
    with open_session(ZenohArgs(mode=mode, listen=listen, connect=connect, certs=certs,
                                identity=identity)) as s:
        if name == "sub":
            lat: list[int] = []
            s.declare_subscriber(KEY, lambda smp: lat.append(
                time.time_ns() - int.from_bytes(smp.payload.to_bytes(), "little")))
            time.sleep(1.5 + N / 1000 + 1.0)
            print(json.dumps(lat))
        else:
            pub = s.declare_publisher(KEY)
            time.sleep(1.5)
            t = time.perf_counter()
            for _ in range(N):
                pub.put(time.time_ns().to_bytes(8, "little"))
                t += 0.001
                while time.perf_counter() < t:
                    time.sleep(0.0002)


def run_pair(sub_args: list[str], pub_args: list[str], mode: str) -> np.ndarray:
    me = [sys.executable, __file__]
    sub = subprocess.Popen(["ip", "netns", "exec", "tbb-b", *me, "sub", mode, *sub_args],
                           stdout=subprocess.PIPE, text=True)
    time.sleep(0.5)
    pub = subprocess.Popen(["ip", "netns", "exec", "tbb-a", *me, "pub", mode, *pub_args])
    out, _ = sub.communicate(timeout=60)
    pub.wait(30)
    return np.array(json.loads(out)) * 1e-6


def start_router(listen: str, *extra: str) -> subprocess.Popen[bytes]:
    r = subprocess.Popen(["ip", "netns", "exec", "tbb-r", sys.executable, "-m", "testbed.cli",
                          "router", "--listen", listen, *extra], stdout=subprocess.DEVNULL)
    time.sleep(1.5)
    return r


def stop(router: subprocess.Popen[bytes]) -> None:
    router.terminate()
    router.wait(10)


def main() -> None:
    from testbed.certs import make_certs
    from testbed.security import access_control

    certs = tempfile.mkdtemp(prefix="tb-bench-certs-")
    make_certs(certs, {"router-r": ["10.79.0.3"], "controller": [], "robot_1": []})
    acl = f"{certs}/acl.json"
    with open(acl, "w") as f:
        json.dump(access_control(["router-r", "controller", "robot_1"]), f)
    setup()
    try:
        p2p = run_pair(["l=tcp/10.79.0.2:7450"], ["c=tcp/10.79.0.2:7450"], "peer")
        router = start_router("tcp/10.79.0.3:7447")
        try:
            via = run_pair(["c=tcp/10.79.0.3:7447"], ["c=tcp/10.79.0.3:7447"], "client")
        finally:
            stop(router)
        router = start_router("tls/10.79.0.3:7448", "--certs", certs, "--identity", "router-r",
                              "--acl", acl)
        try:
            ep = ["c=tls/10.79.0.3:7448", f"certs={certs}"]
            locked = run_pair(ep, ep, "client")
        finally:
            stop(router)
    finally:
        teardown()
    rows = (("peer-to-peer", p2p), ("through router", via), ("locked-down router", locked))
    for name, a in rows:
        print(f"{name:18s}: {len(a)} msgs, median {np.median(a):.3f} ms, p99 {np.percentile(a, 99):.3f} ms")
    for name, a in rows[1:]:
        print(f"ratio {name}/p2p: median {np.median(a) / np.median(p2p):.2f}, "
              f"p99 {np.percentile(a, 99) / np.percentile(p2p, 99):.2f}")
    print(f"ratio locked-down/plain router: median {np.median(locked) / np.median(via):.2f}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] in ("sub", "pub"):
        sys.path.insert(0, ".")
        role(sys.argv[1], sys.argv[2], sys.argv[3:])
    else:
        main()

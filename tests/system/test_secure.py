"""The locked-down deployment over real Zenoh on loopback: mutual TLS and access control.

A router with the access control of :mod:`testbed.security` listens on
``tls/127.0.0.1``; clients connect with the certificates of ``testbed certs``.
"""

import json
import time

import pytest

from testbed import keys
from testbed.certs import make_certs
from testbed.launch import free_port
from testbed.security import access_control
from testbed.transport.zenoh import Router, Subscriber, ZenohArgs, open_session

IDENTITIES = ["controller", "robot_1", "robot_2", "plant", "tracker", "operator"]


@pytest.fixture(scope="module")
def router(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    make_certs(d, {"router-lo": ["127.0.0.1"], **{i: [] for i in IDENTITIES}, "intruder": []})
    rogue = tmp_path_factory.mktemp("rogue")  # another CA's "controller"
    make_certs(rogue, {"controller": []})
    acl = d / "acl.json"
    acl.write_text(json.dumps(access_control(["router-lo", *IDENTITIES])))
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    with Router((ep,), certs=str(d), identity="router-lo", acl=str(acl)):
        yield {"ep": ep, "port": port, "certs": str(d), "rogue": str(rogue)}


def client(r, identity, certs=None):
    return open_session(ZenohArgs(mode="client", connect=(r["ep"],), certs=certs or r["certs"],
                                  identity=identity))


def test_sessions_without_valid_credentials_cannot_connect(router, tmp_path):
    ca_only = tmp_path / "ca_only.json5"  # trusts the router, presents no certificate
    ca_only.write_text(json.dumps({"transport": {"link": {"tls": {
        "root_ca_certificate": f"{router['certs']}/ca.pem"}}}}))
    attempts = {
        "no client certificate": ZenohArgs(mode="client", connect=(router["ep"],),
                                           config=str(ca_only)),
        "no TLS settings": ZenohArgs(mode="client", connect=(router["ep"],)),
        "plain TCP to the TLS port": ZenohArgs(mode="client", connect=(f"tcp/127.0.0.1:{router['port']}",)),
        "a certificate of another CA": ZenohArgs(mode="client", connect=(router["ep"],),
                                                 certs=router["rogue"], identity="controller"),
    }
    for what, za in attempts.items():
        with pytest.raises(Exception, match="(?i)unable to connect"):
            with open_session(za):
                pass
        print(f"refused: {what}")
    with client(router, "controller"):  # and the right credentials do connect
        pass


def test_only_the_controller_commands_robots_and_only_the_plant_publishes_truth(router):
    run = "sec"
    with client(router, "robot_2") as rx, client(router, "controller") as ctl, \
            client(router, "robot_1") as r1, client(router, "tracker") as trk, \
            client(router, "plant") as plant, client(router, "intruder") as intruder, \
            client(router, "operator") as op:
        sub = Subscriber(rx, f"tb/{run}/**")
        time.sleep(1.0)
        for i in range(50):
            ctl.put(keys.cmd(run, 2), f"controller {i}".encode())
            r1.put(keys.cmd(run, 2), f"robot_1 {i}".encode())  # authenticated, not authorised
            intruder.put(keys.cmd(run, 2), f"intruder {i}".encode())  # our CA, not in the ACL
            r1.put(keys.force(run, 1), f"robot_1 force {i}".encode())  # its own key: allowed
            trk.put(keys.truth(run), f"tracker truth {i}".encode())
            plant.put(keys.truth(run), f"plant truth {i}".encode())
            op.put(keys.impair(run), f"operator {i}".encode())  # testbed inject's identity
            r1.put(keys.impair(run), f"robot_1 impair {i}".encode())
            time.sleep(0.005)
        time.sleep(1.0)
        got = sub.drain()
        sub.close()
    by_key: dict[str, list[str]] = {}
    for _, key, payload, _ in got:
        by_key.setdefault(key, []).append(payload.decode())
    assert by_key[keys.cmd(run, 2)] == [f"controller {i}" for i in range(50)]
    assert by_key[keys.truth(run)] == [f"plant truth {i}" for i in range(50)]
    assert by_key[keys.force(run, 1)] == [f"robot_1 force {i}" for i in range(50)]
    assert by_key[keys.impair(run)] == [f"operator {i}" for i in range(50)]
    assert set(by_key) == {keys.cmd(run, 2), keys.truth(run), keys.force(run, 1), keys.impair(run)}


def test_liveliness_tokens_cannot_be_forged(router):
    run = "alive"
    with client(router, "controller") as ctl, client(router, "robot_1") as r1:
        tokens = [r1.liveliness().declare_token(keys.alive(run, "robot_1")),
                  r1.liveliness().declare_token(keys.alive(run, "robot_2"))]  # pretends robot_2 is up
        time.sleep(1.0)
        seen = sorted(str(rep.ok.key_expr) for rep in
                      ctl.liveliness().get(f"tb/{run}/alive/*", timeout=2.0) if rep.ok)
        for t in tokens:
            t.undeclare()
    assert seen == [keys.alive(run, "robot_1")]

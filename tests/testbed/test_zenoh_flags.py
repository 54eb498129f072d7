"""Bad Zenoh flags get a clear error naming the flag, from the library and from a node process."""

import json
import subprocess
import sys

import pytest

from testbed.config import ConfigError
from testbed.transport.zenoh import ZenohArgs, make_config


@pytest.mark.parametrize("endpoint", ["tcp/127.0.0.1", "127.0.0.1:7447", "tcp/1.2.3.4:99999",
                                      "tcp/127.0.0.1:abc", "carrier-pigeon/a:1"])
def test_malformed_endpoints_name_the_flag(endpoint):
    with pytest.raises(ConfigError, match=r"--connect .*PROTO/ADDRESS:PORT"):
        make_config(ZenohArgs(connect=(endpoint,)))
    with pytest.raises(ConfigError, match=r"--listen"):
        make_config(ZenohArgs(listen=(endpoint,)))


def test_good_endpoints_pass():
    make_config(ZenohArgs(connect=("tcp/127.0.0.1:7447", "tls/[::1]:7447", "tcp/host-a:1",
                                   "tcp/10.0.0.1:7447#iface=eth0", "udp/10.0.0.1:7447?rel=0")))


def test_access_control_zenoh_refuses_is_named(tmp_path):
    f = tmp_path / "acl.json"
    f.write_text(json.dumps({"enabled": "yes"}))
    with pytest.raises(ConfigError, match=r"--acl .*access_control.*boolean"):
        make_config(ZenohArgs(acl=str(f)))
    f.write_text("{not json")
    with pytest.raises(ConfigError, match=r"--acl .*JSON"):
        make_config(ZenohArgs(acl=str(f)))


def test_certs_and_identity_go_together():
    with pytest.raises(ConfigError, match="--certs and --identity"):
        make_config(ZenohArgs(identity="controller"))


def test_a_node_process_exits_2_with_the_message():
    r = subprocess.run([sys.executable, "-m", "plant_sim", "--scenario",
                        "deploy/scenarios/paper.toml", "--connect", "tcp/127.0.0.1:abc"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "configuration error: --connect 'tcp/127.0.0.1:abc'" in r.stderr
    assert "Traceback" not in r.stderr

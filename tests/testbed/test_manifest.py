"""Host manifests: identities, endpoints, and the checks on them."""

import pytest

from testbed.config import ConfigError
from testbed.manifest import _node_argv, load_manifest


def test_manifest_identities_and_secure_endpoints(tmp_path):
    text = open("deploy/hosts/three_hosts.toml").read()
    m = load_manifest("deploy/hosts/three_hosts.toml")
    assert m.routers() == ["tcp/10.77.0.3:7447"]
    secure = tmp_path / "s.toml"
    secure.write_text(text.replace('out = "out/hosts"', 'out = "out/hosts"\nsecure = true'))
    ms = load_manifest(secure)
    assert ms.routers() == ["tls/10.77.0.3:7447"]
    ids = ms.identities()
    assert ids["router-tb-plt"] == ["10.77.0.3"] and ids["controller"] == ["10.77.0.1"]
    assert set(ids) == {"operator", "router-tb-plt", "plant", "tracker", "recorder", "robot_1",
                        "robot_2", "controller"}
    bad = tmp_path / "b.toml"
    bad.write_text(text.replace('out = "out/hosts"', 'out = "out/hosts"\nsecure = "yes"'))
    with pytest.raises(ConfigError, match="secure"):
        load_manifest(bad)


def test_host_endpoints_override_and_are_checked(tmp_path):
    text = open("deploy/hosts/three_hosts.toml").read()
    f = tmp_path / "m.toml"
    f.write_text(text.replace('address = "10.77.0.2"',
                              'address = "10.77.0.2"\nconnect = ["tcp/192.168.1.5:7447"]'))
    m = load_manifest(f)
    argv = _node_argv(m, "tb-rob", "robot_1", "r", 0, tmp_path)
    assert argv[argv.index("--connect") + 1] == "tcp/192.168.1.5:7447"
    assert argv.count("--connect") == 1
    argv = _node_argv(m, "tb-ctl", "controller", "r", 0, tmp_path)
    assert argv[argv.index("--connect") + 1] == "tcp/10.77.0.3:7447"  # default: every router
    f.write_text(text.replace('address = "10.77.0.2"', 'address = "10.77.0.2"\nconnect = ["10.0.0.1"]'))
    with pytest.raises(ConfigError, match=r"hosts.tb-rob.connect.*tcp/ADDRESS:PORT"):
        load_manifest(f)

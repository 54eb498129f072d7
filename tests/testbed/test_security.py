"""Who may publish what (the routers' access control), certificates, manifest identities."""

import json
import stat

import pytest
from cryptography import x509

from testbed import keys
from testbed.certs import common_name, make_certs
from testbed.config import ConfigError
from testbed.security import access_control, may_put, publish_rights, role_of, tls_config

IDS = ["plant", "tracker", "controller", "robot_1", "robot_2", "recorder", "operator"]


def concrete(template: str) -> str:
    return template.replace("<run>", "r1").replace("<id>", "1").replace("<body>", "box") \
        .replace("<source>", "plant").replace("<node>", "plant")


def test_every_key_of_the_key_table_has_exactly_its_publishers():
    for key_t, message, publisher, _ in keys.KEY_TABLE:
        if message == "liveliness token" or "query reply" in message:  # not puts
            continue
        key = concrete(key_t)
        allowed = {i for i in IDS if may_put(i, key)}
        named = {p.strip().replace("<id>", "1") for p in publisher.split(",")}
        if publisher == "testbed inject" or publisher.startswith("testbed inject"):
            assert allowed == {"operator"}, key
        elif "every node" in publisher or "any node" in publisher:
            assert allowed == {"plant"}, key  # only the node the key names
        else:
            assert allowed == named, (key, allowed)


def test_commands_only_from_the_controller_and_truth_only_from_the_plant():
    cmd2, truth = keys.cmd("r", 2), keys.truth("r")
    assert [i for i in IDS if may_put(i, cmd2)] == ["controller"]
    assert [i for i in IDS if may_put(i, truth)] == ["plant"]
    assert not may_put("robot_1", keys.force("r", 2))  # a robot speaks only for itself
    assert may_put("robot_1", keys.force("r", 1))
    assert not may_put("robot_1", keys.events("r", "controller"))  # no forged events
    assert may_put("router-a", cmd2)  # routers forward between routers


def test_access_control_is_default_deny_with_one_policy_per_identity():
    acl = access_control(IDS)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    ids = {r["id"] for r in acl["rules"]}
    for p in acl["policies"]:
        assert set(p["rules"]) <= ids
    ctl = next(r for r in acl["rules"] if r["id"] == "put-controller")
    assert ctl["flows"] == ["ingress"] and "tb/*/robot/*/cmd" in ctl["key_exprs"]
    alive = next(r for r in acl["rules"] if r["id"] == "alive-robot_1")
    assert alive["messages"] == ["liveliness_token"] and alive["key_exprs"] == ["tb/*/alive/robot_1"]
    json.dumps(acl)  # what the router reads


def test_unknown_identities_are_named():
    with pytest.raises(ConfigError, match="robot_<id>"):
        role_of("robot_x")
    with pytest.raises(ConfigError, match="intruder"):
        publish_rights("intruder")


def test_certificates(tmp_path):
    paths = make_certs(tmp_path, {"router-h": ["10.1.2.3"], "controller": []})
    assert [p.name for p in paths] == ["router-h.pem", "controller.pem"]
    assert common_name(tmp_path / "controller.pem") == "controller"
    cert = x509.load_pem_x509_certificate((tmp_path / "router-h.pem").read_bytes())
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    cert.verify_directly_issued_by(ca)
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "10.1.2.3" in {str(ip) for ip in san.get_values_for_type(x509.IPAddress)}
    for key in ("ca.key", "controller.key"):
        assert stat.S_IMODE((tmp_path / key).stat().st_mode) == 0o600
    ca_before = (tmp_path / "ca.pem").read_bytes()
    make_certs(tmp_path, {"robot_1": []})  # adding an identity keeps the CA
    assert (tmp_path / "ca.pem").read_bytes() == ca_before
    x509.load_pem_x509_certificate((tmp_path / "robot_1.pem").read_bytes()).verify_directly_issued_by(ca)
    conf = tls_config(tmp_path, "robot_1")
    assert conf["enable_mtls"] and conf["verify_name_on_connect"]
    with pytest.raises(ConfigError, match="testbed certs"):
        tls_config(tmp_path, "plant")
    with pytest.raises(ConfigError, match="one key chunk"):
        make_certs(tmp_path, {"bad name": []})

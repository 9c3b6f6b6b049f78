"""Addresses and keys of the hardware link (hardware/security.py): the bind address that
routes to the robot, --bind parsing, key files (permissions, format, length), and the rule
that an unauthenticated link is allowed on loopback only, unless --insecure."""

import logging
import os

import pytest

from mcc_drake.errors import ConfigError
from mcc_drake.hardware import security
from mcc_drake.hardware.protocol import NO_KEY


def _key_file(tmp_path, text="ab" * 32, mode=0o600):
    path = tmp_path / "robot.key"
    path.write_text(text + "\n")
    os.chmod(path, mode)
    return path


def test_the_route_to_loopback_starts_on_loopback():
    assert security.route_source("127.0.0.1", 15000) == "127.0.0.1"
    assert security.route_source("localhost") == "127.0.0.1"


def test_no_route_is_a_clear_error(monkeypatch):
    class Unroutable:
        def __init__(self, *a):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *a):
            pass

        def connect(self, address):
            raise OSError(101, "Network is unreachable")

    monkeypatch.setattr(security.socket, "socket", Unroutable)
    with pytest.raises(ConfigError, match=r"no route to 10.0.0.1 .*Network is unreachable.*"
                       "--bind"):
        security.route_source("10.0.0.1", 15000)


def test_parse_bind():
    assert security.parse_bind("10.0.0.2") == ("10.0.0.2", 0)
    assert security.parse_bind("10.0.0.2:15002") == ("10.0.0.2", 15002)
    assert security.parse_bind("0.0.0.0", 15000) == ("0.0.0.0", 15000)
    for bad in (":80", "host:x", "host:70000"):
        with pytest.raises(ConfigError, match="--bind"):
            security.parse_bind(bad)


def test_a_key_file_is_read(tmp_path):
    key = security.load_key(_key_file(tmp_path))
    assert key.keyed and key.tag(b"x") == security.load_key(_key_file(tmp_path)).tag(b"x")


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o606])
def test_a_key_file_others_can_read_or_change_is_refused(tmp_path, mode):
    path = _key_file(tmp_path, mode=mode)
    with pytest.raises(ConfigError, match=f"let group or others read or change the key; run "
                       f"`chmod 600 {path}`"):
        security.load_key(path)


@pytest.mark.parametrize("text, needle", [
    ("not hex at all", "expected one line of hex digits"),
    ("abcd" * 4, "key of 8 bytes, at least 16 needed"),
])
def test_a_malformed_key_is_refused(tmp_path, text, needle):
    with pytest.raises(ConfigError, match=needle):
        security.load_key(_key_file(tmp_path, text))


def test_a_missing_key_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="key file .*missing.key"):
        security.load_key(tmp_path / "missing.key")


def test_no_key_is_allowed_on_loopback_with_a_warning_and_refused_elsewhere(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, logger="mcc_drake.hardware.security"):
        assert security.link_key("test-loopback", ["127.0.0.1"], None, False) is NO_KEY
    assert "packets are not authenticated (loopback simulation only)" in caplog.text
    with pytest.raises(ConfigError, match="192.0.2.1 is not a loopback address: .* give "
                       "--key-file .* or --insecure"):
        security.link_key("controller", ["192.0.2.1"], None, False)
    with pytest.raises(ConfigError, match="0.0.0.0 is not a loopback"):
        security.link_key("robot-emulator", ["0.0.0.0", "127.0.0.1"], None, False)
    assert security.link_key("controller", ["192.0.2.1"], None, True) is NO_KEY
    assert security.link_key("controller", ["192.0.2.1"], str(_key_file(tmp_path)),
                             False).keyed


def test_the_cli_refuses_a_lan_robot_without_a_key_before_anything_runs(tmp_path, capsys):
    from mcc_drake import cli

    code = cli.main(["run", "knee-contact", "--hardware", "udp://192.0.2.1:15000", "--out",
                     str(tmp_path / "out"), "--quiet", "--no-html"])
    assert code == 2 and not (tmp_path / "out").exists()
    err = capsys.readouterr().err
    assert "192.0.2.1 is not a loopback address" in err and "--key-file" in err
    path = _key_file(tmp_path, mode=0o644)
    code = cli.main(["robot-emulator", "--bind", "0.0.0.0:15000", "--key-file", str(path)])
    assert code == 2 and "chmod 600" in capsys.readouterr().err

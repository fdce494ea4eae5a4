"""deploy/make_secrets.py and the router's handling of the dictionary path (no network)."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest
import zenoh

from deploy import make_secrets as ms
from deploy.router import DICTIONARY_ENV, router_config
from protocol.bus import read_credentials
from protocol.mavlink.link import SIGNING_KEY_LEN, load_signing_key
from tests.security.helpers import SECURE_CONFIG, TLS_CONFIG

ACCOUNTS = ["planner", "estimator", "controller", "sim", "dvl", "operator", "viewer"]


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_make_secrets_writes_private_files(tmp_path: Path) -> None:
    out = ms.make_secrets(tmp_path / "s")
    assert mode(out.folder) == 0o700
    lines = out.dictionary.read_text().splitlines()
    assert [ln.split(":", 1)[0] for ln in lines] == ACCOUNTS
    assert dict(ln.split(":", 1) for ln in lines) == out.passwords
    assert len(set(out.passwords.values())) == len(ACCOUNTS)
    assert all(len(pw) == 32 and ":" not in pw for pw in out.passwords.values())
    for user in ACCOUNTS:
        assert read_credentials(out.credentials(user)) == (user, out.passwords[user])
    key = load_signing_key(out.signing_key)
    assert len(key) == SIGNING_KEY_LEN and key != bytes(SIGNING_KEY_LEN)
    for p in (out.dictionary, out.signing_key, *(out.credentials(u) for u in ACCOUNTS)):
        assert mode(p) == 0o600, p


def test_make_secrets_keeps_existing_files_unless_forced(tmp_path: Path) -> None:
    first = ms.make_secrets(tmp_path)
    before = first.dictionary.read_bytes()
    with pytest.raises(FileExistsError, match="--force"):
        ms.make_secrets(tmp_path)
    assert first.dictionary.read_bytes() == before
    second = ms.make_secrets(tmp_path, force=True)
    assert second.passwords != first.passwords
    assert mode(second.dictionary) == 0o600


def test_make_secrets_cli_accounts_and_errors(tmp_path: Path, capsys) -> None:
    assert ms.main([str(tmp_path / "a"), "--operator", "alice", "--operator", "bob", "--viewer", "eve"]) == 0
    users = [ln.split(":")[0] for ln in (tmp_path / "a" / ms.DICTIONARY).read_text().splitlines()]
    assert users == ["planner", "estimator", "controller", "sim", "dvl", "alice", "bob", "eve"]
    assert ms.main([str(tmp_path / "a")]) == 2
    assert "would overwrite" in capsys.readouterr().err
    assert ms.main([str(tmp_path / "b"), "--operator", "bad:name"]) == 2
    assert ms.main([str(tmp_path / "c"), "--operator", "planner"]) == 2
    assert not (tmp_path / "b" / ms.DICTIONARY).exists()


def _dictionary(conf: zenoh.Config) -> str:
    return json.loads(conf.get_json("transport/auth/usrpwd/dictionary_file"))


def test_router_dictionary_from_cli_env_or_next_to_the_config(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv(DICTIONARY_ENV, raising=False)
    out = ms.make_secrets(tmp_path / "secrets")
    # explicit path
    assert _dictionary(router_config(SECURE_CONFIG, None, out.dictionary)) == str(out.dictionary)
    # environment
    monkeypatch.setenv(DICTIONARY_ENV, str(out.dictionary))
    assert _dictionary(router_config(SECURE_CONFIG, None)) == str(out.dictionary)
    monkeypatch.delenv(DICTIONARY_ENV)
    # relative to the config file: a copy next to the secrets folder
    copy = tmp_path / SECURE_CONFIG.name
    copy.write_bytes(SECURE_CONFIG.read_bytes())
    resolved = Path(_dictionary(router_config(copy, ["tcp/127.0.0.1:0"])))
    assert resolved == tmp_path / "secrets" / ms.DICTIONARY
    # missing: a clear error before anything is opened
    with pytest.raises(ValueError, match="make_secrets"):
        router_config(SECURE_CONFIG, None, tmp_path / "nope.txt")


def test_router_resolves_tls_paths_next_to_the_config(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv(DICTIONARY_ENV, raising=False)
    ms.make_secrets(tmp_path / "secrets")
    copy = tmp_path / TLS_CONFIG.name
    copy.write_bytes(TLS_CONFIG.read_bytes())
    conf = router_config(copy, None)
    tls = json.loads(conf.get_json("transport/link/tls"))
    assert tls["root_ca_certificate"] == str(tmp_path / "secrets" / "tls" / "ca.pem")
    assert tls["listen_private_key"] == str(tmp_path / "secrets" / "tls" / "router.key")
    assert tls["listen_certificate"] == str(tmp_path / "secrets" / "tls" / "router.pem")


def test_plain_config_unchanged_by_the_router(monkeypatch) -> None:
    monkeypatch.delenv(DICTIONARY_ENV, raising=False)
    conf = router_config(SECURE_CONFIG.with_name("zenohd.json5"), None)
    assert json.loads(conf.get_json("transport/auth/usrpwd/dictionary_file")) is None


def test_secrets_folder_commits_no_secret() -> None:
    folder = SECURE_CONFIG.parent / "secrets"
    ignore = (folder / ".gitignore").read_text().split()
    assert "*" in ignore and "!*.example" in ignore


def test_fleet_secrets_accounts_keys_and_router_config(tmp_path: Path) -> None:
    assert ms.main([str(tmp_path / "s"), "--vehicle", "uuv1", "--vehicle", "uuv2", "--viewer", "eve",
                    "--acl", str(tmp_path / "fleet.json5")]) == 0
    users = [ln.split(":")[0] for ln in (tmp_path / "s" / ms.DICTIONARY).read_text().splitlines()]
    assert users == [f"{v}-{r}" for v in ("uuv1", "uuv2")
                     for r in ("planner", "estimator", "controller", "sim", "dvl", "operator")] + ["eve"]
    for v in ("uuv1", "uuv2"):
        assert len(load_signing_key(tmp_path / "s" / f"{v}-{ms.SIGNING_KEY}")) == SIGNING_KEY_LEN
    assert not (tmp_path / "s" / ms.SIGNING_KEY).exists()
    conf = router_config(tmp_path / "fleet.json5", None)  # zenoh parses it; the dictionary resolves
    assert _dictionary(conf) == str(tmp_path / "s" / ms.DICTIONARY)
    acl = json.loads(conf.get_json("access_control"))
    assert acl["default_permission"] == "deny"
    subjects = {s["id"]: s["usernames"] for s in acl["subjects"]}
    assert subjects["uuv1-controller"] == ["uuv1-controller"] and subjects["viewers"] == ["eve"]
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["uuv1-controller-out"]["key_exprs"] == ["uuv/uuv1/nav", "uuv/uuv1/setpoint",
                                                         "uuv/uuv1/origin", "uuv/uuv1/cancel"]
    assert rules["uuv2-operator-out"]["key_exprs"] == ["uuv/uuv2/goal", "uuv/uuv2/map", "uuv/uuv2/cancel",
                                                       "uuv/uuv2/resume", "uuv/uuv2/current_field"]
    for r in acl["rules"]:  # every per-vehicle rule names its own vehicle, none matches uuv/*/...
        v = r["id"].split("-")[0]
        if v != "fleet":
            assert all(k.startswith(f"uuv/{v}/") for k in r["key_exprs"]), r


@pytest.mark.parametrize("argv,message", [
    (["--vehicle", "uuv/1"], "vehicle id 'uuv/1'"),
    (["--vehicle", "uuv1", "--vehicle", "uuv1"], "distinct"),
    (["--acl", "fleet.json5"], "need --vehicle"),
    (["--vehicle", "uuv1", "--operator", "alice"], "--fleet-operator"),
    (["--vehicle", "uuv1", "--acl", "no/such/dir/fleet.json5"], "does not exist"),
])
def test_fleet_secrets_bad_input_writes_nothing(tmp_path: Path, monkeypatch, capsys, argv, message) -> None:
    monkeypatch.chdir(tmp_path)
    assert ms.main([str(tmp_path / "s"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("make_secrets: ") and message in err and err.count("\n") == 1, err
    assert not (tmp_path / "s").exists() and not (tmp_path / "fleet.json5").exists()

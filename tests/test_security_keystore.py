"""``valter keys init DIR`` as its --help and docs/security.md describe it: one folder per
role with its Zenoh configs, certificates and keys, every file 0600, no overwrite without
--force, nothing else in DIR touched, one-line errors with the documented exit codes."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import json5
import pytest
from cryptography import x509

from valter.bus import config_from_file
from valter.security import Deployment, KeystoreError
from valter.security.keystore import load_sample_keys
from valter.security.pki import common_name
from valter.security.router_keys import RouterDeployment

ROLES = {"gateway", "emulator", "operator", "sensor.ultrasound.ultrasound0", "sensor.ultrasound.u2"}


def keys(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "valter.cli", "keys", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("deploy") / "keys"
    done = keys(
        "init", str(root), "--robot", "cell1", "--sensor", "ultrasound/ultrasound0",
        "--sensor", "ultrasound/u2", "--host", "gw.example", "--json",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert set(out["roles"]) == ROLES and out["robot"] == "cell1"
    return root


def test_every_file_is_owner_only(store: Path) -> None:
    for path in [store, *store.rglob("*")]:
        mode = stat.S_IMODE(path.stat().st_mode)
        assert mode == (0o700 if path.is_dir() else 0o600), path


def test_each_role_has_its_configs_and_a_certificate_named_after_it(store: Path) -> None:
    deployment = Deployment.load(store)
    assert set(deployment.users) == ROLES
    ca = x509.load_pem_x509_certificate((store / "ca" / "ca.pem").read_bytes())
    for user in ROLES:
        folder = store / user
        cert = x509.load_pem_x509_certificate((folder / "cert.pem").read_bytes())
        assert common_name((folder / "cert.pem").read_bytes()) == user
        cert.verify_directly_issued_by(ca)
        names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert "gw.example" in names.get_values_for_type(x509.DNSName)
        for name in ("zenoh.json5", "zenoh-usrpwd.json5"):
            config_from_file(folder / name)  # Zenoh itself accepts every config
        tls = json5.loads((folder / "zenoh.json5").read_text())
        assert tls["transport"]["link"]["tls"]["enable_mtls"] is True
        assert tls["access_control"]["default_permission"] == "deny"
        usrpwd = json5.loads((folder / "zenoh-usrpwd.json5").read_text())["transport"]["auth"]
        assert usrpwd["usrpwd"]["user"] == user
        dictionary = Path(usrpwd["usrpwd"]["dictionary_file"]).read_text().splitlines()
        assert f"{user}:{usrpwd['usrpwd']['password']}" in dictionary


def test_the_manifest_says_when_the_certificates_expire(store: Path) -> None:
    deployment = Deployment.load(store)
    gateway = x509.load_pem_x509_certificate((store / "gateway" / "cert.pem").read_bytes())
    assert deployment.expires <= gateway.not_valid_after_utc
    assert (gateway.not_valid_after_utc - deployment.expires).total_seconds() < 60
    assert not deployment.expired()
    assert deployment.expired(gateway.not_valid_after_utc)


def test_sample_keys_go_to_the_gateway_and_each_sensor_only(store: Path) -> None:
    def held(user: str) -> set[str]:
        path = store / user / "sample-keys.json"
        return set(json.loads(path.read_text())["keys"]) if path.exists() else set()

    s0, s2 = "valter/cell1/sensor/ultrasound/ultrasound0", "valter/cell1/sensor/ultrasound/u2"
    assert held("gateway") == {s0, s2}
    assert held("sensor.ultrasound.ultrasound0") == {s0}
    assert held("sensor.ultrasound.u2") == {s2}
    assert held("operator") == held("emulator") == set()
    k0 = json.loads((store / "gateway" / "sample-keys.json").read_text())["keys"]
    assert k0[s0] != k0[s2] and len(bytes.fromhex(k0[s0])) == 32


def test_access_control_names_each_sensor_for_its_own_key(store: Path) -> None:
    acl = json5.loads((store / "gateway" / "zenoh.json5").read_text())["access_control"]
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["put_sensor.ultrasound.u2"]["key_exprs"] == [
        "valter/cell1/sensor/ultrasound/u2",
        "valter/cell1/sensor/ultrasound/u2/health",
    ]
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert subjects["sensor.ultrasound.u2"]["cert_common_names"] == ["sensor.ultrasound.u2"]
    policy = next(p for p in acl["policies"] if p["rules"] == ["put_sensor.ultrasound.u2"])
    assert policy["subjects"] == ["sensor.ultrasound.u2"]


def test_an_existing_store_is_not_replaced_without_force(store: Path) -> None:
    before = (store / "gateway" / "key.pem").read_bytes()
    refused = keys("init", str(store))
    assert refused.returncode == 2
    assert refused.stderr.count("\n") == 1 and "--force" in refused.stderr
    assert (store / "gateway" / "key.pem").read_bytes() == before


def test_an_existing_folder_keeps_its_mode(tmp_path: Path) -> None:
    root = tmp_path / "shared"
    root.mkdir(mode=0o755)
    os.chmod(root, 0o755)
    assert keys("init", str(root)).returncode == 0
    assert stat.S_IMODE(root.stat().st_mode) == 0o755
    assert stat.S_IMODE((root / "gateway").stat().st_mode) == 0o700
    assert stat.S_IMODE((root / "gateway" / "key.pem").stat().st_mode) == 0o600


def test_force_replaces_only_the_store(tmp_path: Path) -> None:
    root = tmp_path / "keys"
    assert keys("init", str(root)).returncode == 0
    mine = root / "notes.txt"
    mine.write_text("operator's own file")
    old = (root / "gateway" / "key.pem").read_bytes()
    assert keys("init", str(root), "--force").returncode == 0
    assert (root / "gateway" / "key.pem").read_bytes() != old
    assert mine.read_text() == "operator's own file"


def test_a_symlink_in_the_store_is_replaced_not_followed(tmp_path: Path) -> None:
    root = tmp_path / "keys"
    assert keys("init", str(root)).returncode == 0
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = root / "gateway" / "key.pem"
    link.unlink()
    os.symlink(victim, link)
    assert keys("init", str(root), "--force").returncode == 0
    assert victim.read_text() == "precious"
    assert not link.is_symlink()


@pytest.mark.parametrize(
    ("argv", "code", "words"),
    [
        (["--sensor", "ultrasound"], 2, "KIND/ID"),
        (["--sensor", "ultra*/x"], 2, "not a valid key chunk"),
        (["--robot", "a/b"], 2, "robot"),
        (["--days", "0"], 2, "--days"),
        (["--days", "nan"], 2, "invalid int"),
        (["--sensor", "a.b/c", "--sensor", "a/b.c"], 2, "repeat a user name"),
    ],
)
def test_bad_arguments_give_one_line(
    tmp_path: Path, argv: list[str], code: int, words: str
) -> None:
    done = keys("init", str(tmp_path / "k"), *argv)
    assert done.returncode == code
    assert words in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "k" / "deployment.json").exists()


def test_a_file_where_the_folder_should_be_is_refused(tmp_path: Path) -> None:
    target = tmp_path / "file"
    target.write_text("x")
    done = keys("init", str(target))
    assert done.returncode == 2 and "not a directory" in done.stderr
    assert "Traceback" not in done.stderr and target.read_text() == "x"


def test_docs_list_every_rule_of_the_shipped_template(store: Path) -> None:
    """docs/security.md's access-control table is the contract: the same rules, the same
    messages and flows, as the configs written from the template."""
    import re

    doc = (Path(__file__).parents[1] / "docs" / "security.md").read_text()
    table = doc.split("## Access control", 1)[1].split("\n\n")[2]
    documented = {}
    for row in table.splitlines()[2:]:
        cells = [c.strip() for c in row.strip("|").split("|")]
        rule = re.match(r"`([^`]+)`", cells[0]).group(1).replace("<kind>.<id>", "ultrasound.u2")
        messages = sorted(m.strip() for m in cells[1].split("(")[0].split(","))
        documented[rule] = (messages, cells[1].split("(")[1].rstrip(")"))
    acl = json5.loads((store / "operator" / "zenoh.json5").read_text())["access_control"]
    shipped = {
        r["id"]: (sorted(r["messages"]), "".join(r["flows"]))
        for r in acl["rules"]
        if r["id"] != "put_sensor.ultrasound.ultrasound0"
    }
    assert documented == shipped


@pytest.mark.parametrize(
    ("name", "load"),
    [
        ("deployment.json", Deployment.load),
        ("sample-keys.json", lambda root: load_sample_keys(root / "sample-keys.json")),
        ("deployment.json", RouterDeployment.load),
    ],
)
def test_a_key_file_nested_too_deeply_is_refused_naming_it(tmp_path: Path, name, load) -> None:
    # json.loads raises RecursionError on 50k "[": it was a traceback, not a KeystoreError
    (tmp_path / name).write_text("[" * 50_000)
    with pytest.raises(KeystoreError, match=name):
        load(tmp_path)


@pytest.mark.parametrize(("stdout", "said"), [("gone", ""), ("closed", ""), ("full", "lost")])
def test_keys_init_into_a_stdout_that_has_gone_is_still_written_and_exit_0(
    stdout: str, said: str, tmp_path: Path
):
    """``valter keys init DIR | head -c0``: the key store is the work and is written whole
    before the report of it is printed, so stdout failing then is no failure (docs/
    security.md: exit 0). No reader: nothing on stderr; a full disk: one line that the
    report is lost."""
    from tests.test_cli_bad_input import VALTER, Row, run_row

    done = run_row(Row((*VALTER, "keys", "init", "{tmp}/keys", "--json"), 0, stdout), tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stderr == (
        ""
        if not said
        else "valter keys init: done, but its report is lost: "
        "cannot write to stdout: No space left on device\n"
    )
    store = Deployment.load(tmp_path / "keys")
    assert all(store.zenoh_config(user).is_file() for user in store.users)

"""The user file: hashes only, a wrong password or a bad file refused."""

from __future__ import annotations

import json
import stat

import pytest

from hrc.opcua.errors import UserFileError
from hrc.opcua.users import add_user, load_users, verify


def test_added_users_verify_and_the_file_holds_no_password(tmp_path) -> None:
    path = tmp_path / "users.json"
    add_user(path, "plc-1", "s3cret-one")
    add_user(path, "plc-2", "s3cret-two")
    users = load_users(path)
    assert verify("s3cret-one", users["plc-1"]) and verify("s3cret-two", users["plc-2"])
    assert not verify("s3cret-two", users["plc-1"]) and not verify("", users["plc-1"])
    assert "s3cret" not in path.read_text()
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_a_bad_file_or_entry_is_a_clear_error(tmp_path) -> None:
    path = tmp_path / "users.json"
    with pytest.raises(UserFileError, match="cannot read"):
        load_users(path)
    for text in ("not json", json.dumps({"users": {}}), json.dumps({"users": {"a b": "x$y$z$w"}})):
        path.write_text(text)
        with pytest.raises(UserFileError, match=str(path)):
            load_users(path)
    assert not verify("x", "pbkdf2_sha256$notanumber$AA==$AA==")
    with pytest.raises(UserFileError, match="empty password"):
        add_user(tmp_path / "new.json", "plc", "")

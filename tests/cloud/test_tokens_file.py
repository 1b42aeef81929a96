"""``hrc tokens new`` (cloud.tokens_file): a fresh token printed once, only its digest kept,
and a file the cloud itself accepts."""

from __future__ import annotations

import hashlib
import json
import stat

import pytest

from cloud.auth import Role, TokenTable
from cloud.errors import ConfigError
from cloud.tokens_file import new_token
from hrc.cli import main


def test_new_token_is_printed_once_and_only_its_sha256_digest_is_written(tmp_path, capsys):
    path = tmp_path / "secrets" / "tokens.json"
    assert main(["tokens", "new", "--file", str(path), "--role", "edge", "--cell", "cell-1",
                 "--name", "edge-1"]) == 0  # fmt: skip
    out, err = capsys.readouterr()
    token = out.strip()
    assert len(out.splitlines()) == 1 and len(token) >= 40
    assert "shown only now" in err and token not in err
    text = path.read_text()
    assert token not in text
    entry = json.loads(text)["tokens"][0]
    assert entry == {
        "token": "sha256:" + hashlib.sha256(token.encode()).hexdigest(),
        "role": "edge",
        "cells": ["cell-1"],
        "name": "edge-1",
    }
    principal = TokenTable.from_file(path).authenticate(token)
    assert principal is not None
    assert principal.role is Role.EDGE and principal.cells == frozenset({"cell-1"})


def test_an_edge_token_made_with_edge_id_is_bound_to_that_edge(tmp_path, capsys):
    path = tmp_path / "tokens.json"
    assert main(["tokens", "new", "--file", str(path), "--role", "edge", "--cell", "cell-1",
                 "--name", "edge-1", "--edge-id", "edge-1"]) == 0  # fmt: skip
    token = capsys.readouterr().out.strip()
    assert json.loads(path.read_text())["tokens"][0]["edge_id"] == "edge-1"
    principal = TokenTable.from_file(path).authenticate(token)
    assert principal.edge_id == "edge-1"


def test_an_edge_id_on_a_token_that_is_not_an_edge_token_is_refused(tmp_path, capsys):
    path = tmp_path / "tokens.json"
    assert main(["tokens", "new", "--file", str(path), "--role", "robot", "--cell", "cell-1",
                 "--edge-id", "edge-1"]) == 1  # fmt: skip
    out, err = capsys.readouterr()
    assert out == "" and "only an edge token may name an edge_id" in err
    assert not path.exists()


def test_the_tokens_file_is_readable_by_the_service_user(tmp_path):
    path = tmp_path / "tokens.json"
    new_token(path, role="admin")
    mode = stat.S_IMODE(path.stat().st_mode)
    assert mode & stat.S_IROTH, oct(mode)  # another uid (10001 in the image) reads it
    assert not mode & (stat.S_IWGRP | stat.S_IWOTH), oct(mode)


def test_new_tokens_are_appended_and_every_one_is_accepted(tmp_path):
    path = tmp_path / "tokens.json"
    tokens = [
        new_token(path, role="admin", name="admin"),
        new_token(path, role="robot", cells=["cell-1"], name="robot-1"),
        new_token(path, role="edge", cells=["cell-1", "cell-2"], name="edge-1"),
    ]
    assert len(set(tokens)) == 3
    table = TokenTable.from_file(path)
    assert len(table) == 3
    assert [table.authenticate(t).role for t in tokens] == [Role.ADMIN, Role.ROBOT, Role.EDGE]


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"role": "robot"}, "must list the cells"),
        ({"role": "pilot"}, "role"),
        ({"role": "edge", "cells": ["cell/1"]}, "cells"),
    ],
    ids=["robot-without-cells", "unknown-role", "bad-cell-id"],
)
def test_an_invalid_entry_is_refused_and_the_file_is_left_as_it_was(tmp_path, fields, message):
    path = tmp_path / "tokens.json"
    new_token(path, role="admin")
    before = path.read_bytes()
    with pytest.raises(ConfigError, match=message):
        new_token(path, **fields)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["tokens.json"]  # no temporary file left


def test_a_repeated_name_is_refused(tmp_path):
    path = tmp_path / "tokens.json"
    new_token(path, role="edge", name="edge-1")
    with pytest.raises(ConfigError, match="exists already"):
        new_token(path, role="edge", name="edge-1")


def test_an_invalid_existing_file_is_refused_with_one_line(tmp_path, capsys):
    path = tmp_path / "tokens.json"
    path.write_text('{"tokens": [{"token": "sha256:1234", "role": "edge"}]}')
    assert main(["tokens", "new", "--file", str(path), "--role", "edge"]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and "64 hex digits" in err

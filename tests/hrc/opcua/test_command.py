"""``hrc opcua``'s flags: bad values and a missing token are one clear line, before any
server or session is opened."""

from __future__ import annotations

import pytest

from hrc.cli import main

BASE = ["opcua", "serve", "--dev", "--cell", "cell-1", "--cloud-url", "http://127.0.0.1:9"]


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--period", "0"], "--period 0.0: expected seconds in (0, 5]"),
        (["--period", "nan"], "--period nan"),
        (["--stale-after", "-1"], "--stale-after -1.0"),
        (["--wait", "31"], "--wait 31.0"),
        (["--guard-max-valid-for", "6"], "--guard-max-valid-for 6.0"),
    ],
)
def test_a_bad_number_is_refused(flags, message, monkeypatch, capsys) -> None:
    monkeypatch.setenv("HRC_CLOUD_TOKEN", "t")
    assert main([*BASE, *flags]) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_no_token_or_no_cloud_url_is_refused(monkeypatch, capsys, tmp_path) -> None:
    monkeypatch.delenv("HRC_CLOUD_TOKEN", raising=False)
    assert main(BASE) == 1
    assert "no cloud token" in capsys.readouterr().err
    assert main([*BASE, "--cloud-token-file", str(tmp_path / "missing")]) == 1
    assert "missing" in capsys.readouterr().err
    monkeypatch.delenv("HRC_CLOUD_URL", raising=False)
    monkeypatch.setenv("HRC_CLOUD_TOKEN", "t")
    assert main(["opcua", "serve", "--dev", "--cell", "cell-1"]) == 1
    assert "no cloud URL" in capsys.readouterr().err

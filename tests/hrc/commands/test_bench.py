"""``hrc bench``: every target is a module with a ``main``, reached by name."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hrc.commands.bench import TARGETS, target_main


@pytest.mark.parametrize("target", TARGETS)
def test_every_target_has_a_main(target: str) -> None:
    assert callable(target_main(target))


def test_an_unknown_target_is_refused_with_the_list() -> None:
    with pytest.raises(ValueError, match="no benchmark 'nope'; the targets are cloud, "):
        target_main("nope")


def test_a_target_gets_its_own_arguments_through_the_cli() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "hrc", "bench", "preprocess", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: hrc bench preprocess") and "--repeat" in done.stdout

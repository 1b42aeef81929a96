"""One zenoh option group: ``hrc edge`` and ``hrc sim`` take the same zenoh flags, with the
same listen-or-connect rule, from ``hrc.commands.zenoh_options``."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from hrc.cli import build_parser
from hrc.commands.zenoh_options import ZENOH_DESTS, add_zenoh_options, zenoh_options

COMMANDS = [
    ["edge"],
    ["sim", "synthetic", "--cell", "c", "--camera", "k"],
    ["sim", "replay", "a.mcap"],
    ["sim", "robot-calibration", "r.json", "--cell", "c"],
]


def _zenoh_flags(parser: argparse.ArgumentParser) -> dict[str, tuple]:
    return {
        a.option_strings[0]: (a.dest, a.choices, a.help, a.type)
        for a in parser._actions
        if a.option_strings and a.option_strings[0].startswith("--zenoh-")
    }


def _subparser(*path: str) -> argparse.ArgumentParser:
    parser = build_parser()
    for name in path:
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = action.choices[name]
    return parser


def test_edge_and_every_sim_source_have_the_one_zenoh_group() -> None:
    reference = argparse.ArgumentParser()
    add_zenoh_options(reference)
    expected = _zenoh_flags(reference)
    assert sorted(expected) == [
        "--zenoh-config",
        "--zenoh-connect",
        "--zenoh-listen",
        "--zenoh-mode",
    ]
    assert all(help for _, _, help, _ in expected.values())
    for path in (
        ["edge"],
        *(
            ["sim", s]
            for s in ("ntu", "kinect", "synthetic", "azure", "replay", "robot-calibration")
        ),
    ):
        assert _zenoh_flags(_subparser(*path)) == expected, path


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c[:2]))
def test_listen_and_connect_together_are_refused_by_every_command(command, capsys) -> None:
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(
            [*command, "--zenoh-listen", "tcp/a:1", "--zenoh-connect", "tcp/b:1"]
        )
    assert info.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c[:2]))
def test_the_flags_are_read_the_same_by_every_command(command) -> None:
    args = build_parser().parse_args(
        [
            *command,
            "--zenoh-connect",
            "tcp/a:1,tcp/b:1",
            "--zenoh-connect",
            "tcp/c:1",
            "--zenoh-mode",
            "client",
            "--zenoh-config",
            "z.json5",
        ]
    )
    assert zenoh_options(args) == {
        "zenoh_connect": ["tcp/a:1", "tcp/b:1", "tcp/c:1"],
        "zenoh_listen": None,
        "zenoh_mode": "client",
        "zenoh_config": Path("z.json5"),
    }


def test_flags_not_given_are_none_so_the_environment_applies() -> None:
    args = build_parser().parse_args(["edge"])
    assert zenoh_options(args) == dict.fromkeys(ZENOH_DESTS)

"""The command line explains itself: ``--version``, plain-text help with exit codes on every command, help on every
option, real help pages for ``serve`` and the ``bench`` sub-commands, usage errors as one JSON line (exit 2)."""

from __future__ import annotations

import argparse
import json
import re

import pytest
from clikit import run

from services import cli
from services.commands.output import Exit

COMMANDS = [
    ["plan"],
    ["validate"],
    ["demo"],
    ["bench", "table1"],
    ["bench", "wholebody"],
    ["simulate"],
    ["query"],
    ["serve", "planner"],
    ["serve", "router"],
    ["serve", "controller"],
    ["record"],
]


def help_of(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert cli.main([*argv, "--help"]) == Exit.OK
    out = capsys.readouterr()
    assert out.err == ""
    return out.out


def parser_of(argv: list[str]) -> argparse.ArgumentParser:
    """The argparse parser of a command (the process commands build their own)."""
    if argv[0] == "serve":
        import importlib

        return importlib.import_module(f"services.{argv[1]}").build_parser()  # type: ignore[no-any-return]
    if argv[0] == "simulate":
        from services.commands.simulate import build_parser

        return build_parser()
    if argv[0] == "query":
        from services.commands.query import build_query_parser

        return build_query_parser()
    if argv[0] == "record":
        from services.commands.record import build_parser as build_record_parser

        return build_record_parser()
    p = cli.build_parser()
    for name in argv:
        sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        p = sub.choices[name]
    return p


def test_version_prints_the_version_and_exits_0() -> None:
    proc = run("--version")
    assert proc.returncode == 0, proc.stderr
    assert re.fullmatch(r"stepopt \d+\.\d+\.\d+\S*\n", proc.stdout)


def test_top_level_help_is_plain_text_with_every_command_and_the_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    text = help_of([], capsys)
    assert "``" not in text and ":mod:" not in text and ":class:" not in text, "no raw reST"
    for name in ("plan", "validate", "demo", "bench", "query", "simulate", "serve"):
        assert re.search(rf"^\s+{name}\s", text, re.M), name
    for code in Exit:
        assert re.search(rf"^\s+{int(code)}\s", text, re.M), f"exit code {int(code)} documented"


@pytest.mark.parametrize("argv", COMMANDS, ids=[" ".join(c) for c in COMMANDS])
def test_every_command_has_help_with_its_exit_codes(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    text = help_of(argv, capsys)
    assert text.startswith(f"usage: stepopt {' '.join(argv)}")
    assert "exit codes:" in text
    assert re.search(r"^\s+0\s+\S", text, re.M) and re.search(r"^\s+2\s+\S", text, re.M)
    assert "``" not in text and "services/config.py" not in text


@pytest.mark.parametrize("argv", COMMANDS, ids=[" ".join(c) for c in COMMANDS])
def test_every_option_has_help_text(argv: list[str]) -> None:
    p = parser_of(argv)
    missing = [
        a.option_strings or a.dest for a in p._actions if not isinstance(a, argparse._SubParsersAction) and not a.help
    ]
    assert not missing, f"options without help: {missing}"


def test_serve_help_is_a_page_naming_the_three_processes(capsys: pytest.CaptureFixture[str]) -> None:
    text = help_of(["serve"], capsys)
    assert text.startswith("usage: stepopt serve")
    assert all(name in text for name in ("planner", "router", "controller"))


def test_bench_table1_help_is_not_the_bench_page(capsys: pytest.CaptureFixture[str]) -> None:
    bench, table1 = help_of(["bench"], capsys), help_of(["bench", "table1"], capsys)
    assert bench != table1
    assert "--tests" in table1 and "--compile" in table1 and "Table I" in table1


def test_plan_help_describes_the_scene_argument(capsys: pytest.CaptureFixture[str]) -> None:
    text = help_of(["plan"], capsys)
    block = text[text.index("SCENE.json  ") :]
    assert "docs/scene.md" in block and "goal" in block and "obstacles" in block


def test_serve_planner_config_help_points_to_a_doc_page(capsys: pytest.CaptureFixture[str]) -> None:
    text = " ".join(help_of(["serve", "planner"], capsys).split())
    config_help = text[text.index("--config FILE service configuration") :][:300]
    assert "docs/service_config.md" in config_help and ".py" not in config_help


@pytest.mark.parametrize(
    "argv",
    [
        ["plan"],
        ["bench", "table1", "--tests", "x"],
        ["frobnicate"],
        ["serve"],
        ["serve", "planer"],
        ["simulate", "a.json", "--video-fps"],
    ],
    ids=["missing scene", "bad number", "unknown command", "serve alone", "serve typo", "simulate missing value"],
)
def test_a_usage_error_is_one_json_line_and_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(argv) == Exit.INVALID
    out = capsys.readouterr()
    assert out.out == ""
    err = json.loads(out.err)["error"]
    assert err["code"] == "usage" and err["message"].startswith("stepopt")


def test_the_zenoh_prefix_option_is_prefix_and_robot_is_a_deprecated_alias(capsys: pytest.CaptureFixture[str]) -> None:
    from services.commands.query import build_query_parser, prefix_of

    args = build_query_parser().parse_args(["s.json", "--robot", "alpha"])
    assert prefix_of(args) == "alpha"
    warning = json.loads(capsys.readouterr().err)["warning"]
    assert warning["code"] == "deprecated" and "--prefix" in warning["message"]
    assert prefix_of(build_query_parser().parse_args(["s.json", "--prefix", "beta"])) == "beta"
    assert capsys.readouterr().err == ""
    assert "not a robot model" in " ".join(help_of(["query"], capsys).split())


def test_no_pybullet_banner_even_for_the_commands_that_import_it() -> None:
    for argv in (["serve", "controller", "--help"], ["simulate", "--help"]):
        proc = run(*argv)
        assert proc.returncode == 0, proc.stderr
        assert "pybullet build time" not in proc.stdout + proc.stderr, argv

"""The command line: one error funnel, exit codes, no tracebacks."""

from __future__ import annotations

from pathlib import Path

import pytest

import gcsplan
from gcsplan.cli import main

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def test_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"gcsplan {gcsplan.__version__}"


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for command in ("plan", "demo", "validate", "export", "upload", "download"):
        assert command in out


def test_no_command_is_a_usage_error(capsys):
    assert main([]) == 2
    assert "usage: gcsplan" in capsys.readouterr().err


def test_bad_arguments_go_through_the_funnel(capsys):
    assert main(["plan"]) == 2
    err = capsys.readouterr().err
    assert err == "gcsplan: error: gcsplan plan: the following arguments are required: SCENARIO\n"


def test_bad_scenario_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((EXAMPLES / "seed-example.toml").read_text().replace("b = 1.0", "b = -5.0", 1))
    assert main(["plan", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err == f"gcsplan: error: {bad}: threats[0].b: must be > 0, got -5.0\n"
    assert not (tmp_path / "out").exists()


def test_missing_scenario_exits_2(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "none.toml")]) == 2
    assert capsys.readouterr().err == f"gcsplan: error: {tmp_path / 'none.toml'}: cannot read: No such file or directory\n"


@pytest.mark.parametrize(
    "argv, command",
    [
        (["demo"], "demo"),
        (["validate", "m.waypoints"], "validate"),
        (["export", "m.waypoints", "--to", "m.plan"], "export"),
        (["upload", "m.waypoints", "--connect", "udpout:127.0.0.1:14550"], "upload"),
        (["download", "--connect", "udpout:127.0.0.1:14550", "--out", "m.plan"], "download"),
    ],
)
def test_commands_not_available_yet_say_so_and_exit_1(argv, command, capsys):
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"gcsplan: error: {command}: not available in gcsplan {gcsplan.__version__} yet (")
    assert err.count("\n") == 1


def test_unexpected_errors_have_no_traceback(monkeypatch, capsys):
    import gcsplan.cli as cli

    def boom(args):
        raise RuntimeError("kaboom")

    real_build_parser = cli.build_parser

    def build_parser_with_a_bug():
        parser = real_build_parser()
        parser.parse_args(["demo"])  # sanity: the command exists
        for action in parser._subparsers._group_actions:
            action.choices["demo"].set_defaults(func=boom)
        return parser

    monkeypatch.setattr(cli, "build_parser", build_parser_with_a_bug)
    monkeypatch.delenv("GCSPLAN_DEBUG", raising=False)
    assert main(["demo"]) == 1
    err = capsys.readouterr().err
    assert err == "gcsplan: error: internal error: RuntimeError: kaboom (set GCSPLAN_DEBUG=1 for the traceback)\n"
    monkeypatch.setenv("GCSPLAN_DEBUG", "1")
    with pytest.raises(RuntimeError, match="kaboom"):
        main(["demo"])

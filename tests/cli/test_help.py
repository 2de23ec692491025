"""``oil --help`` and every group's command list: each command's one-line help is a whole
phrase (click cuts a docstring at its first ". ", so "thesis ch. 7" showed as "(thesis ch.")
and every command's own ``--help`` answers without an error."""

from __future__ import annotations

import click
from click.testing import CliRunner

from cli.main import cli


def _commands(cmd: click.Command, ctx: click.Context | None, path: list[str]):
    if isinstance(cmd, click.Group):
        sub = click.Context(cmd, info_name=path[-1] if path else "oil", parent=ctx)
        for name in cmd.list_commands(sub):
            child = cmd.get_command(sub, name)
            assert child is not None, name
            yield [*path, name], child
            yield from _commands(child, sub, [*path, name])


def test_every_listed_help_line_is_a_whole_phrase():
    found = list(_commands(cli, None, []))
    assert len(found) > 25
    for path, cmd in found:
        line = cmd.get_short_help_str(limit=10_000)
        assert line and line.count("(") == line.count(")"), (path, line)
        assert not line.endswith((" ch.", "Fig.", "Figs.", "e.g.", "Eq.")), (path, line)


def test_every_command_answers_help():
    runner = CliRunner()
    for path, _ in _commands(cli, None, []):
        res = runner.invoke(cli, [*path, "--help"], prog_name="oil")
        assert res.exit_code == 0 and res.output.startswith("Usage: oil "), (path, res.output)


def test_a_missing_file_or_bad_units_are_usage_errors(tmp_path):
    # exit 2 with a one-line reason, before any data is read (was exit 1 for --train and
    # for routes --units, the latter only after the file was parsed)
    runner = CliRunner()
    missing = str(tmp_path / "absent.csv")
    for args, words in (
        (["eval", "uji", "--train", missing], "Invalid value for '--train'"),
        (["eval", "uji", "--test", missing], "Invalid value for '--test'"),
        (["eval", "devices", "--train", missing], "Invalid value for '--train'"),
        (["eval", "calibration", "--train", missing], "Invalid value for '--train'"),
        (["routes", "build", missing, "--units", "ft"], "Invalid value for '[FILE]'"),
        (["routes", "build", __file__, "--units", "furlong"], "unknown units 'furlong'"),
        (["routes", "build", __file__, "--units", "-1"], "Invalid value for '--units'"),
    ):
        res = runner.invoke(cli, args, prog_name="oil")
        assert res.exit_code == 2 and words in res.output, (args, res.output)

"""The one command-line interface, ``oil``.

Sub-commands live in their own modules and are imported only when used, so
``oil --help`` stays fast and a command's heavy imports (FastAPI, matplotlib, CRFsuite)
cost nothing to the others. A command whose module is not installed is not listed.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

import click

# name -> "module:attribute" of a command or command group (one module per group), or a
# nested mapping for a group whose commands live in several modules.
COMMANDS: dict[str, Any] = {
    "serve": "cli.serve:serve",
    "admin": "cli.admin:admin",
    "import-floorplan": "cli.floorplan:import_floorplan",
    "sim": "cli.sim:sim",
    "eval": "cli.eval:eval_",
    "routes": "cli.routes:routes",
    "motion": "cli.motion:motion",
    "match": "cli.match:match",
    "organic": "cli.organic:organic",
}


def _available(target: str) -> bool:
    module = target.split(":", 1)[0]
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def _load(target: str) -> click.Command:
    module, attr = target.split(":", 1)
    return getattr(importlib.import_module(module), attr)


class LazyGroup(click.Group):
    """A click group whose sub-commands are imported on first use."""

    def __init__(self, *args: Any, lazy: dict[str, Any], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._lazy = {k: v for k, v in lazy.items() if not k.startswith("_")}

    def _present(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, target in self._lazy.items():
            if isinstance(target, dict):
                if any(_available(t) for k, t in target.items() if not k.startswith("_")):
                    out[name] = target
            elif _available(target):
                out[name] = target
        return out

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(super().list_commands(ctx)) | set(self._present()))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        target = self._present().get(cmd_name)
        if target is None:
            return super().get_command(ctx, cmd_name)
        if isinstance(target, dict):
            return LazyGroup(name=cmd_name, help=target.get("_help"), lazy=target)
        cmd = _load(target)
        return cmd


@click.group(cls=LazyGroup, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="oil")
def cli() -> None:
    """OIL — Organic Indoor Location: server, evaluations, simulators and tools."""


def main() -> None:
    cli()


if __name__ == "__main__":
    main()

"""Print the pinned versions of ``oil[server]``'s dependency closure, as installed here.

``.venv/bin/python tools/constraints.py > constraints.txt`` after a dependency change; the
Docker image installs with ``pip install -c constraints.txt '.[server]'`` (reproducible
builds; docs/operations.md).
"""

from __future__ import annotations

import re
from importlib.metadata import PackageNotFoundError, distribution

from packaging.requirements import Requirement


def _key(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def closure(name: str, extras: tuple[str, ...] = ()) -> dict[str, str]:
    seen: dict[str, str] = {}
    todo = [(name, extras)]
    while todo:
        pkg, wanted = todo.pop()
        try:
            dist = distribution(pkg)
        except PackageNotFoundError:
            continue  # not for this platform
        key = _key(pkg)
        if key in seen and not wanted:
            continue
        seen[key] = dist.version
        for raw in dist.requires or []:
            req = Requirement(raw)
            env_extras = wanted or ("",)
            if req.marker is None or any(req.marker.evaluate({"extra": e}) for e in env_extras):
                todo.append((req.name, tuple(req.extras)))
    seen.pop(_key(name), None)
    return seen


if __name__ == "__main__":
    print("# oil[server] dependency closure, pinned (tools/constraints.py)")
    for key, version in sorted(closure("oil", ("server",)).items()):
        print(f"{key}=={version}")

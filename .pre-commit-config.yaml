# The same checks as `make lint`, on every commit: `pre-commit install` once (pre-commit is
# not a project dependency: `pipx install pre-commit` or `.venv/bin/pip install pre-commit`).
# All hooks run the tools of the project's virtual environment (`make .venv/.installed`), so
# their versions are the ones pyproject.toml pins and CI uses.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy
        # The whole tree at once, as `make lint` does: per-file runs would miss cross-module errors.
        entry: .venv/bin/mypy oil client server cli
        language: system
        types_or: [python, pyi]
        pass_filenames: false

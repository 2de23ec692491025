"""Where the real data sets live: ``$OIL_DATA_DIR``, else ``../shared/data`` beside the repo."""

from __future__ import annotations

import os
from pathlib import Path

_REPO_ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    env = os.environ.get("OIL_DATA_DIR")
    if env:
        return Path(env).expanduser()
    return (_REPO_ROOT / ".." / "shared" / "data").resolve()


def uji_training() -> Path:
    return data_dir() / "ujiindoorloc" / "trainingData.csv.gz"


def hapt_file() -> Path:
    return data_dir() / "hapt" / "hapt.npz"


def ilc_site(name: str = "site1") -> Path:
    return data_dir() / "ilc" / name

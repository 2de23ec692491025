"""Where the real data sets live: ``$OIL_DATA_DIR``, else ``../shared/data`` beside the repo."""

from __future__ import annotations

import os
from pathlib import Path

_REPO_ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path:
    """The folder of the real data sets: ``$OIL_DATA_DIR``, else ``../shared/data``.

    Returns
    -------
    Path

    Examples
    --------
    >>> import os
    >>> from unittest import mock
    >>> with mock.patch.dict(os.environ, {"OIL_DATA_DIR": "/data/oil"}):
    ...     print(data_dir().as_posix())
    /data/oil
    """
    env = os.environ.get("OIL_DATA_DIR")
    if env:
        return Path(env).expanduser()
    return (_REPO_ROOT / ".." / "shared" / "data").resolve()


def uji_training() -> Path:
    """UJIIndoorLoc's training file (``ujiindoorloc/trainingData.csv.gz``).

    Returns
    -------
    Path
        It may not exist: callers skip with a reason when it does not.

    Examples
    --------
    >>> import os
    >>> from unittest import mock
    >>> with mock.patch.dict(os.environ, {"OIL_DATA_DIR": "/data/oil"}):
    ...     print(uji_training().as_posix())
    /data/oil/ujiindoorloc/trainingData.csv.gz
    """
    return data_dir() / "ujiindoorloc" / "trainingData.csv.gz"


def hapt_file() -> Path:
    """The HAPT smartphone-sensor data set, as one ``hapt/hapt.npz``.

    Returns
    -------
    Path

    Examples
    --------
    >>> import os
    >>> from unittest import mock
    >>> with mock.patch.dict(os.environ, {"OIL_DATA_DIR": "/data/oil"}):
    ...     print(hapt_file().as_posix())
    /data/oil/hapt/hapt.npz
    """
    return data_dir() / "hapt" / "hapt.npz"


def ilc_site(name: str = "site1") -> Path:
    """A site folder of the Indoor Location Competition data (the mall: ``site1``).

    Parameters
    ----------
    name : str, default "site1"

    Returns
    -------
    Path

    Examples
    --------
    >>> import os
    >>> from unittest import mock
    >>> with mock.patch.dict(os.environ, {"OIL_DATA_DIR": "/data/oil"}):
    ...     print(ilc_site().as_posix())
    /data/oil/ilc/site1
    """
    return data_dir() / "ilc" / name

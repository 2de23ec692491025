"""A zipped mall site (or one floor folder) as a floor plan, read defensively.

The ILC mall format (:mod:`oil.floorplan.mall`) is a folder: one sub-folder per floor with
``geojson_map.json`` (and ``floor_info.json``, the floor's size in metres). An archive of
it is accepted in three layouts: ``F1/geojson_map.json`` (a site folder's contents),
``site1/F1/geojson_map.json`` (the site folder itself) or ``geojson_map.json`` at the root
(one floor folder's contents: the floor is named ``F1``, or ``floor`` if given).

Nothing of the archive is trusted:

* members are never extracted under their own names: only the two known files of each
  floor are read (everything else — images, ``__MACOSX`` — is skipped unread) and written
  under names made here (the floor's name, checked as any floor name);
* a member whose name is absolute, has a drive, a backslash or a ``..`` segment is refused
  (422 ``unsafe-zip-path``), as are encrypted members and duplicate floors;
* sizes are bounded on the bytes actually inflated, not on the headers' claims: each read
  member at most ``max_member_bytes``, all of them at most ``max_total_bytes``, and a
  member inflating more than ``max_ratio`` times its compressed size is a zip bomb (413
  ``zip-too-large``); at most ``max_members`` members and ``max_floors`` floors (413).

Every refusal is a problem naming ``body`` and, in ``member``, the offending entry.
"""

from __future__ import annotations

import dataclasses
import tempfile
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path, PurePosixPath

from oil.floorplan.limits import name_problem
from oil.floorplan.validation import ImportResult
from server.errors import DomainError, InvalidInput, TooLarge

FILES = ("geojson_map.json", "floor_info.json")
ZIP_MAGIC = b"PK\x03\x04"


@dataclass(frozen=True)
class ZipLimits:
    """Bounds on what an archive may expand to (see the module doc)."""

    max_member_bytes: int = 16 * 1024 * 1024
    max_total_bytes: int = 64 * 1024 * 1024
    max_ratio: float = 200.0
    max_members: int = 10_000
    max_floors: int = 200

    @classmethod
    def for_member_bytes(cls, n: int) -> ZipLimits:
        """Members of at most ``n`` bytes inflated, ``4 n`` in all."""
        return cls(max_member_bytes=n, max_total_bytes=4 * n)


def _refuse(detail: str, member: str, *, code: str, large: bool = False) -> DomainError:
    cls: type[DomainError] = TooLarge if large else InvalidInput
    return cls(f"{detail}: {member!r}", field="body", code=code, extra={"member": member})


def _floor_of(name: str, default_floor: str) -> tuple[str, str] | None:
    """(floor, file) of a member to read, None for one to skip; unsafe names refused."""
    if name.startswith(("/", "\\")) or "\\" in name or (len(name) > 1 and name[1] == ":"):
        raise _refuse(
            "an archive member with an absolute or Windows path", name, code="unsafe-zip-path"
        )
    parts = PurePosixPath(name).parts
    if ".." in parts:
        raise _refuse("an archive member leaving its folder", name, code="unsafe-zip-path")
    if not parts or parts[-1] not in FILES or parts[0] == "__MACOSX" or len(parts) > 3:
        return None
    return (parts[-2] if len(parts) >= 2 else default_floor), parts[-1]


def _read(zf: zipfile.ZipFile, info: zipfile.ZipInfo, limits: ZipLimits, budget: int) -> bytes:
    """The member's bytes, inflated at most ``min(max_member_bytes, budget)`` (+1 to tell)."""
    if info.flag_bits & 0x1:
        raise _refuse("an encrypted archive member", info.filename, code="invalid-zip")
    cap = min(limits.max_member_bytes, budget)
    if info.file_size > cap:
        raise _refuse(
            "an archive member too large", info.filename, code="zip-too-large", large=True
        )
    with zf.open(info) as f:
        data = f.read(cap + 1)
    ratio_cap = limits.max_ratio * max(info.compress_size, 1)
    if len(data) > cap or len(data) > ratio_cap:
        raise _refuse(
            "an archive member inflating beyond the limits (a zip bomb?)",
            info.filename,
            code="zip-too-large",
            large=True,
        )
    return data


def read_mall_zip(
    data: bytes, *, limits: ZipLimits | None = None, default_floor: str = "F1"
) -> dict[str, dict[str, bytes]]:
    """The floors of a zipped mall site: ``{floor: {file name: bytes}}`` (module doc)."""
    limits = limits or ZipLimits()
    try:
        zf = zipfile.ZipFile(BytesIO(data))
    except (zipfile.BadZipFile, ValueError) as exc:
        raise InvalidInput(
            f"not a readable zip archive: {exc}", field="body", code="invalid-zip"
        ) from exc
    floors: dict[str, dict[str, bytes]] = {}
    with zf:
        infos = zf.infolist()
        if len(infos) > limits.max_members:
            raise _refuse(
                f"more than {limits.max_members} archive members",
                infos[-1].filename,
                code="zip-too-large",
                large=True,
            )
        budget = limits.max_total_bytes
        for info in infos:
            where = _floor_of(info.filename, default_floor)
            if where is None or info.is_dir():
                continue
            floor, file = where
            if problem := name_problem(floor, "floor"):
                raise _refuse(problem, info.filename, code="invalid-name")
            files = floors.setdefault(floor, {})
            if file in files:
                raise _refuse("a floor given twice", info.filename, code="duplicate-floor")
            if len(floors) > limits.max_floors:
                raise _refuse(
                    f"more than {limits.max_floors} floors",
                    info.filename,
                    code="zip-too-large",
                    large=True,
                )
            try:
                files[file] = _read(zf, info, limits, budget)
            except (zipfile.BadZipFile, zlib.error, OSError, EOFError) as exc:  # corrupt data
                raise _refuse(
                    f"an unreadable archive member ({exc})", info.filename, code="invalid-zip"
                ) from exc
            budget -= len(files[file])
    if not any("geojson_map.json" in f for f in floors.values()):
        raise InvalidInput(
            "the archive holds no geojson_map.json (a mall floor folder, or a site folder of them)",
            field="body",
            code="invalid-zip",
        )
    return {f: v for f, v in floors.items() if "geojson_map.json" in v}


def load_mall_zip(floors: Mapping[str, Mapping[str, bytes]], *, building_name: str) -> ImportResult:
    """The floors of :func:`read_mall_zip` as one building (:func:`~oil.floorplan.mall.
    load_mall_site` on a private copy whose file names are made here)."""
    from oil.floorplan.mall import load_mall_site

    with tempfile.TemporaryDirectory(prefix="oil-mall-") as tmp:
        site = Path(tmp) / "site"
        for floor, files in floors.items():
            d = site / floor  # a checked floor name: one path segment, no "..", no "/"
            d.mkdir(parents=True)
            for name in FILES:
                if name in files:
                    (d / name).write_bytes(files[name])
        res = load_mall_site(site)
    b = res.building
    meta = {**b.metadata, "source": "zip"}
    return ImportResult(
        building=dataclasses.replace(b, name=building_name, metadata=meta), report=res.report
    )

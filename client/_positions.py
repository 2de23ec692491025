"""Who the token is, its devices, and the position reports a device makes (opt-in).

Positions are personal data: the server stores a device's reports only once its owner
opted the device in (:meth:`client.OilClient.set_positions_consent`), keeps them for its
retention limit, and deletes them on request (:meth:`client.OilClient.delete_positions`).
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Literal

from client._models import JSONObject, _ts, iso

PositionSource = Literal["wifi", "matched"]


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """A device as the server knows it (``id`` is the server's, ``client_id`` its own).

    Parameters
    ----------
    id : int
        The server's id of the device.
    client_id : str
        The device's own stable id.
    model : str
        Its device model (what calibration is per).
    positions_consent : bool
        Whether it agreed to report its positions.

    Examples
    --------
    >>> DeviceInfo.from_json({"id": 3, "client_id": "phone-1", "model": "Pixel 7",
    ...                       "positions_consent": True})
    DeviceInfo(id=3, client_id='phone-1', model='Pixel 7', positions_consent=True)
    """

    id: int
    client_id: str
    model: str
    positions_consent: bool

    @classmethod
    def from_json(cls, data: JSONObject) -> DeviceInfo:
        d: Any = data
        return cls(
            id=int(d["id"]),
            client_id=str(d["client_id"]),
            model=str(d["model"]),
            positions_consent=bool(d["positions_consent"]),
        )


@dataclass(frozen=True, slots=True)
class Me:
    """The token's user (``GET /v1/me``): id, name, role and devices.

    Parameters
    ----------
    id : int
        The user's id.
    name : str
        The user's name.
    role : {"admin", "user"}
        What the token may do.
    devices : tuple of DeviceInfo
        The user's registered devices.

    Examples
    --------
    >>> me = Me.from_json({"id": 1, "name": "ana", "role": "user", "devices": [
    ...     {"id": 3, "client_id": "phone-1", "model": "Pixel 7", "positions_consent": False}]})
    >>> me.is_admin, [d.client_id for d in me.devices]
    (False, ['phone-1'])
    """

    id: int
    name: str
    role: Literal["admin", "user"]
    devices: tuple[DeviceInfo, ...]

    @property
    def is_admin(self) -> bool:
        return self.role == "admin"

    @classmethod
    def from_json(cls, data: JSONObject) -> Me:
        d: Any = data
        return cls(
            id=int(d["id"]),
            name=str(d["name"]),
            role="admin" if d["role"] == "admin" else "user",
            devices=tuple(DeviceInfo.from_json(x) for x in d.get("devices", ())),
        )


@dataclass(frozen=True, slots=True)
class Position:
    """One location estimate of this device, as reported to the server.

    ``x``/``y`` in metres in the building's local frame; ``uncertainty_m`` a radius in
    metres; ``source`` ``"wifi"`` (the localizer) or ``"matched"`` (the trajectory
    matcher, whose positions a track shows in preference).

    Parameters
    ----------
    building, floor : str
        Where the device is.
    x, y : float
        Its position (m, building-local frame).
    time : datetime
        When (naive: UTC).
    space : str or None, default=None
        The space it is in, if known.
    probability : float or None, default=None
        The localizer's probability of that space.
    uncertainty_m : float or None, default=None
        Radius of uncertainty (m).
    source : {"wifi", "matched"}, default="wifi"
        What produced it.
    id : uuid.UUID or None, default=None
        The device's id of the report (assigned when first sent if None).

    Examples
    --------
    >>> p = Position("32", "9", 12.5, 3.0, datetime(2026, 1, 2, 9, 30), space="32-G918")
    >>> j = p.to_json()
    >>> j["time"], j["source"], j["space"], "probability" in j
    ('2026-01-02T09:30:00Z', 'wifi', '32-G918', False)
    """

    building: str
    floor: str
    x: float
    y: float
    time: datetime
    space: str | None = None
    probability: float | None = None
    uncertainty_m: float | None = None
    source: PositionSource = "wifi"
    #: This device's own id of the report (a repeat is a replay on the server); assigned
    #: when it is first sent if None.
    id: uuid.UUID | None = None

    def to_json(self) -> dict[str, object]:
        out: dict[str, object] = {
            "building": self.building,
            "floor": self.floor,
            "x": float(self.x),
            "y": float(self.y),
            "time": iso(self.time),
            "source": self.source,
        }
        if self.space is not None:
            out["space"] = self.space
        if self.probability is not None:
            out["probability"] = float(self.probability)
        if self.uncertainty_m is not None:
            out["uncertainty_m"] = float(self.uncertainty_m)
        if self.id is not None:
            out["id"] = str(self.id)
        return out

    @classmethod
    def from_json(cls, data: JSONObject, *, building: str, floor: str) -> Position:
        """A position of ``GET .../positions`` (which names building and floor once)."""
        d: Any = data
        return cls(
            building=building,
            floor=floor,
            x=float(d["x"]),
            y=float(d["y"]),
            time=_ts(d["time"]),
            space=d.get("space"),
            probability=d.get("probability"),
            uncertainty_m=d.get("uncertainty_m"),
            source="matched" if d.get("source") == "matched" else "wifi",
        )

"""OIL client SDK: talk to an OIL server, and localize on the device.

>>> from client import OilClient, OilDevice                          # doctest: +SKIP
>>> with OilClient(base_url="http://127.0.0.1:8000", token=TOKEN) as oil:  # doctest: +SKIP
...     device = OilDevice(oil, cache="~/.cache/oil-demo")
...     device.prefetch(scan)               # the floors this scan hears (§2.3.1)
...     device.localize(scan).space         # on the device, no network

:class:`OilClient` makes the remote calls (one request funnel: retries, backoff, 304,
errors); :class:`OilDevice` owns the cache, prefetch, the localizer, prompting and
tracking (:meth:`OilDevice.track`, the route-network HMM online, fused with WiFi) and the
outbox: binds and scans made offline are kept on the device and delivered exactly once
(:meth:`OilDevice.submit_bind`, :meth:`OilDevice.flush`). The client never imports the
server; it runs on a device with the base ``pip install oil``.
"""

from client._cache import CacheEntry, DeviceCache
from client._cells import CellFingerprintSet, Survey
from client._client import OilClient
from client._device import Delivery, OilDevice, PrefetchReport
from client._exceptions import (
    APIError,
    AuthenticationError,
    BadRequestError,
    ConflictError,
    LocalStorageError,
    NoResponseError,
    NotFoundError,
    OilError,
    PayloadTooLargeError,
    PermissionDeniedError,
    ServerError,
    TokenExpiredError,
    TooManyRequestsError,
    UnprocessableEntityError,
    UnreadableResponseError,
    UnsupportedMediaTypeError,
)
from client._localizer import DeviceLocalizer, LocalizeResult
from client._models import (
    Bind,
    Building,
    Calibration,
    Coverage,
    Fetched,
    FingerprintSet,
    FingerprintSpace,
    Floor,
    ImportReport,
    Nearby,
    NearbyFloor,
    NearbySpace,
    Reading,
    ReferenceScanSet,
    RSSITransform,
    Scan,
    Space,
    UncertaintyRegion,
    ValidationIssue,
)
from client._outbox import Outbox, OutboxEntry
from client._positions import DeviceInfo, Me, Position
from client._prompting import DevicePrompter
from client._tracking import DeviceTracker

__all__ = [
    "APIError",
    "AuthenticationError",
    "BadRequestError",
    "Bind",
    "Building",
    "CacheEntry",
    "Calibration",
    "CellFingerprintSet",
    "ConflictError",
    "Coverage",
    "Delivery",
    "DeviceCache",
    "DeviceInfo",
    "DeviceLocalizer",
    "DevicePrompter",
    "DeviceTracker",
    "Fetched",
    "FingerprintSet",
    "FingerprintSpace",
    "Floor",
    "ImportReport",
    "LocalStorageError",
    "LocalizeResult",
    "Me",
    "Nearby",
    "NearbyFloor",
    "NearbySpace",
    "NoResponseError",
    "NotFoundError",
    "OilClient",
    "OilDevice",
    "OilError",
    "Outbox",
    "OutboxEntry",
    "PayloadTooLargeError",
    "PermissionDeniedError",
    "Position",
    "PrefetchReport",
    "RSSITransform",
    "Reading",
    "ReferenceScanSet",
    "Scan",
    "ServerError",
    "Space",
    "Survey",
    "TokenExpiredError",
    "TooManyRequestsError",
    "UncertaintyRegion",
    "UnprocessableEntityError",
    "UnreadableResponseError",
    "UnsupportedMediaTypeError",
    "ValidationIssue",
]

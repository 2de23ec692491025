"""OIL client SDK v1: upload scans and binds, read buildings, floors and spaces.

>>> from client import OilClient                                     # doctest: +SKIP
>>> with OilClient(base_url="http://127.0.0.1:8000", token=TOKEN) as oil:
...     oil.bind("32-G825", start, end, scans=[Scan(t, (Reading("aa:bb:cc:dd:ee:ff", -60),))])

The client never imports the server; it runs on a device with only httpx installed.
"""

from client._cache import CacheEntry, FingerprintCache
from client._client import OilClient
from client._exceptions import (
    APIError,
    AuthenticationError,
    BadRequestError,
    ConflictError,
    NotFoundError,
    OilError,
    PayloadTooLargeError,
    PermissionDeniedError,
    ServerError,
    TransportError,
    UnsupportedMediaTypeError,
    ValidationError,
)
from client._localizer import DeviceLocalizer, LocalizeResult, UncertaintyRegion
from client._models import (
    Bind,
    Building,
    Calibration,
    Floor,
    ImportReport,
    Reading,
    RSSITransform,
    Scan,
    Space,
    ValidationIssue,
)
from client._prefetch import PrefetchReport
from client._prompting import DevicePrompter

__all__ = [
    "APIError",
    "AuthenticationError",
    "BadRequestError",
    "Bind",
    "Building",
    "CacheEntry",
    "Calibration",
    "ConflictError",
    "DeviceLocalizer",
    "DevicePrompter",
    "FingerprintCache",
    "Floor",
    "ImportReport",
    "LocalizeResult",
    "NotFoundError",
    "OilClient",
    "OilError",
    "PayloadTooLargeError",
    "PermissionDeniedError",
    "PrefetchReport",
    "RSSITransform",
    "Reading",
    "Scan",
    "ServerError",
    "Space",
    "TransportError",
    "UncertaintyRegion",
    "UnsupportedMediaTypeError",
    "ValidationError",
    "ValidationIssue",
]

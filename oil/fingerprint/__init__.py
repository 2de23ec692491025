"""Per-space, per-AP RSSI fingerprints: estimators (hist, Gaussian, KDE + m-estimate),
the incremental :class:`FingerprintDB` and its versioned wire form."""

from oil.fingerprint.database import FingerprintArrays, FingerprintDB, SpaceFingerprint
from oil.fingerprint.estimators import (
    ESTIMATORS,
    EstimatorConfig,
    RSSIGrid,
    detection_probability,
    estimate_pmf,
    gaussian_pmf,
    histogram_pmf,
    kde_pmf,
    log_pmf,
    m_estimate,
)
from oil.fingerprint.wire import from_wire, merge_wire, to_wire

__all__ = [
    "ESTIMATORS",
    "EstimatorConfig",
    "FingerprintArrays",
    "FingerprintDB",
    "RSSIGrid",
    "SpaceFingerprint",
    "detection_probability",
    "estimate_pmf",
    "from_wire",
    "gaussian_pmf",
    "histogram_pmf",
    "kde_pmf",
    "log_pmf",
    "m_estimate",
    "merge_wire",
    "to_wire",
]

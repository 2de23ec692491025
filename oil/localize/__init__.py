"""On-device localizers over fingerprints (naive Bayes, Eqs. 2.4, 4.2, 4.3; OIL's hierarchical
localizer; and, where reference scans are kept, ``HybridLocalizer``: naive Bayes fused with a
per-floor scan k-NN), device calibration (Eq. 4.4), detection divergence (Eqs. 4.5-4.6) and
the uncertainty radius (:mod:`oil.localize.uncertainty`).

Typical client use::

    from oil.fingerprint import from_wire
    from oil.localize import HierarchicalLocalizer

    loc = HierarchicalLocalizer().fit(from_wire(doc))
    result = loc.localize({"aa:bb:cc:dd:ee:ff": -61.0, ...})
    result.best, result.position, result.unknown, result.reason, result.radius(0.95)
"""

from oil.localize.calibration import (
    DeviceCalibration,
    LinearCalibration,
    fit_linear_calibration,
    fit_pairwise,
)
from oil.localize.divergence import bernoulli_kl, detection_rates, device_divergence
from oil.localize.hierarchical import HierarchicalLocalizer
from oil.localize.hybrid import HybridLocalizer, ReferenceScans, ScanKNN
from oil.localize.naive_bayes import FEATURES, Localization, NaiveBayesLocalizer
from oil.localize.uncertainty import RadiusModel, fit_radius_model

__all__ = [
    "FEATURES",
    "DeviceCalibration",
    "HierarchicalLocalizer",
    "HybridLocalizer",
    "LinearCalibration",
    "Localization",
    "NaiveBayesLocalizer",
    "RadiusModel",
    "ReferenceScans",
    "ScanKNN",
    "bernoulli_kl",
    "detection_rates",
    "device_divergence",
    "fit_linear_calibration",
    "fit_pairwise",
    "fit_radius_model",
]

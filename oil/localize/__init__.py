"""On-device localizers over fingerprints (naive Bayes, Eqs. 2.4, 4.2, 4.3), device
calibration (Eq. 4.4) and detection divergence (Eqs. 4.5-4.6)."""

from oil.localize.naive_bayes import FEATURES, Localization, NaiveBayesLocalizer

__all__ = ["FEATURES", "Localization", "NaiveBayesLocalizer"]

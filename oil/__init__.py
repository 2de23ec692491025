"""OIL: Organic Indoor Location — the science layer (pure, typed, vectorised; no HTTP or SQL)."""

__version__ = "0.1.0"

"""HTTP layer: routers (one per resource), dependencies and request/response schemas."""

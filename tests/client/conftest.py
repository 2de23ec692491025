"""Client tests run the real SDK against the real app, through the test client's
transport (no network, no port)."""

from __future__ import annotations

from collections.abc import Callable

import pytest


@pytest.fixture
def oil_client(app_client) -> Callable[..., object]:
    """``oil_client(token, **kwargs) -> client.OilClient`` talking to ``app``."""
    from client import OilClient

    made = []

    def _make(token: str, **kwargs) -> OilClient:
        c = OilClient(
            base_url="http://testserver", token=token, transport=app_client._transport, **kwargs
        )
        made.append(c)
        return c

    yield _make

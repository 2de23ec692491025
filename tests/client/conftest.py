"""Client tests run the real SDK against the real app, through the test client's
transport (no network, no port)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import httpx
import pytest

from client import OilClient


@pytest.fixture
def oil_client(app_client) -> Iterator[Callable[..., OilClient]]:
    """``oil_client(token, **kwargs) -> client.OilClient`` talking to ``app``."""
    made: list[OilClient] = []

    def _make(token: str, **kwargs) -> OilClient:
        c = OilClient(
            base_url="http://testserver", token=token, transport=app_client._transport, **kwargs
        )
        made.append(c)
        return c

    yield _make
    for c in made:
        c.close()


def offline_client(token: str = "t", **kwargs) -> OilClient:
    """A client whose network is down (every request: connection refused), no retries."""

    def down(request: httpx.Request) -> httpx.Response:
        raise httpx.ConnectError("network is down", request=request)

    return OilClient(
        base_url="http://testserver",
        token=token,
        transport=httpx.MockTransport(down),
        max_retries=0,
        **kwargs,
    )

"""Cell fingerprints served with the path-loss prior (``OIL_CELLS_PRIOR=path_loss``) equal
the in-process fit on the same walks, in both wire forms (SQLite and PostgreSQL)."""

from __future__ import annotations

import numpy as np
import pytest

from oil.fingerprint.cells import CellFingerprints, area_cells, fit_cell_fingerprints, place_scans
from oil.matching.emission import EmissionParams, fit_emission
from oil.routes.build import build_route_network
from server.settings import CellSettings
from tests.server.api.routes.test_surveys import (
    WAY_T,
    WAY_XY,
    assert_same,
    built,
    get_cells,
    survey_body,
    walk_scans,
)

__all__ = ["post_survey"]  # a fixture
from tests.server.api.routes.test_surveys import post_survey  # noqa: E402


@pytest.fixture
def settings(settings):
    return settings.model_copy(update={"cells": CellSettings(prior="path_loss")})


def test_the_path_loss_prior_is_served_as_fitted_in_process(
    imported, post_survey, app, app_client, auth, user_token, tiny_building
):
    for seed in (1, 2, 3, 4):
        assert post_survey(survey_body(seed)).status_code == 201
    built(app)
    doc = get_cells(app_client, auth, user_token).json()
    compact = get_cells(app_client, auth, user_token, compact=True).json()
    cells = area_cells(build_route_network(tiny_building), tiny_building.floors[0], spacing=1.5,
                       radius=6.0)  # fmt: skip
    walks = [(walk_scans(s), WAY_T, WAY_XY) for s in (1, 2, 3, 4)]
    fp = fit_cell_fingerprints(cells, place_scans(walks, min_readings=5), bandwidth=1.5,
                               prior_weight=0.5, prior="path_loss")  # fmt: skip
    assert fp.path_loss is not None and fp.path_loss.fitted.all()
    assert doc["path_loss"] == compact["path_loss"] == fp.path_loss.to_wire()
    for served in (CellFingerprints.from_wire(doc), CellFingerprints.from_wire(compact)):
        assert served.path_loss is not None
        assert_same(served, CellFingerprints.from_wire(fp.to_wire()))
    plain = fit_cell_fingerprints(cells, place_scans(walks, min_readings=5), bandwidth=1.5,
                                  prior_weight=0.05)  # fmt: skip
    assert not np.allclose(fp.mu, plain.mu, atol=0.5)  # the prior is not the floor mean
    emission = EmissionParams.from_wire(doc["emission"])
    assert emission == fit_emission(cells, walks, bandwidth=1.5, prior_weight=0.5,
                                    prior="path_loss")  # fmt: skip

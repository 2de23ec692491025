import click
import pytest

from cli.motion import _feature_config


def test_feature_overrides_parse_by_field_type():
    cfg = _feature_config(
        "extended", ("log_binned=rel_tilt,tilt_change", "rest_change=false", "rest_std=0.2")
    )
    assert cfg.log_binned == ("rel_tilt", "tilt_change")
    assert cfg.rest_change is False and cfg.rest_std == 0.2
    assert _feature_config("thesis", ()).feature_set == "thesis"


@pytest.mark.parametrize("bad", ["nosuch=1", "rest_change", "rest_change=maybe", "rest_std=x"])
def test_feature_overrides_reject_bad_input(bad):
    with pytest.raises(click.UsageError):
        _feature_config("extended", (bad,))

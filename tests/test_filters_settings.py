"""FilterSettings is written out field by field; these checks keep it equal to what the
criteria registry declares, so that neither can change without the other."""

import dataclasses
import typing

import pytest

from demon_data.pairs.presets import CANDIDATE_SETTINGS, PRESETS, FilterSettings, declared_settings
from demon_data.pairs.registry import CRITERIA


def test_the_fields_are_the_declared_settings_in_order():
    declared = [s.name for s in CANDIDATE_SETTINGS] + [s.name for c in CRITERIA for s in c.settings]
    assert [f.name for f in dataclasses.fields(FilterSettings)] == declared
    assert FilterSettings.CRITERIA == CRITERIA


@pytest.mark.parametrize("setting", declared_settings(CRITERIA), ids=lambda s: s.name)
def test_each_field_has_its_settings_kind_default_and_option(setting):
    field = {f.name: f for f in dataclasses.fields(FilterSettings)}[setting.name]
    assert typing.get_type_hints(FilterSettings)[setting.name] == setting.kind
    assert field.default == setting.default
    assert dict(field.metadata) == ({} if setting.help is None else {"help": setting.help, **setting.limits})


def test_each_preset_takes_the_declared_values():
    for setting in declared_settings(CRITERIA):
        assert getattr(PRESETS["paper"], setting.name) == setting.default
        assert getattr(PRESETS["released-code"], setting.name) == setting.presets.get(
            "released-code", "released-code" if setting.name == "preset" else setting.default)


def test_a_setting_declared_twice_is_refused():
    with pytest.raises(ValueError, match="settings declared twice: max_baseline, min_baseline"):
        declared_settings(CRITERIA + CRITERIA[:1])


def test_an_option_left_out_keeps_the_preset_and_off_is_none():
    """None means one thing: off. An option not given is absent from the changes."""
    import argparse

    from demon_data.commands.generated_options import add_settings_options, given_settings
    from demon_data.pairs.presets import OFF, settings_for

    parser = argparse.ArgumentParser()
    add_settings_options(parser, FilterSettings, preset=True)
    given = given_settings(parser.parse_args(["--min-visibility", "off", "--window", "12"]), FilterSettings)
    assert given == {"min_visibility": None, "window": 12} and OFF is None
    settings = settings_for("released-code", **given)
    assert settings.min_visibility is None and settings.window == 12
    assert settings.depth_ratio == PRESETS["released-code"].depth_ratio == 0.9
    assert given_settings(parser.parse_args([]), FilterSettings) == {}
    assert settings_for("paper", max_rotation=OFF).max_rotation is None


def test_a_threshold_given_as_text_is_refused():
    with pytest.raises(ValueError, match="shutter_readout must be a number or OFF"):
        PRESETS["paper"].replace(shutter_readout="off")

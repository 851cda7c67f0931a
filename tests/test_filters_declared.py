"""A criterion declared outside the engine (docs/pair-criteria.md): one declaration plus its
function gives an option with its --help text, a preset value, a rejection counted in the
summary table and a score stored with every pair, and nothing else is edited."""

import argparse
import dataclasses

import numpy as np
import pytest

from demon_data.commands.generated_options import add_settings_options
from demon_data.pairs import alignment
from demon_data.pairs.declaration import IMAGES, Criterion, Setting
from demon_data.pairs.engine import SequenceFilter
from demon_data.pairs.presets import OFF, FilterSettings, presets
from demon_data.pairs.registry import CRITERIA
from demon_data.pairs.summary import rejection_table
from demon_data.sources import sun3d
from demon_data.synth import video as synthetic

DARK_FRAMES = range(6, 12)  # exposed at a quarter of the light


def key_brightness(candidates, settings):
    """Mean grey value of the key image (view 1) on [0, 1], over the measured pixels."""
    brightness = alignment.grey(candidates.image1).mean((1, 2))
    limit = settings.min_key_brightness
    return {"key_brightness": brightness}, None if limit is None else brightness >= limit


DARK = Criterion("dark key image", IMAGES, key_brightness, settings=(
    Setting("min_key_brightness", float | None, None, "mean grey value of the key image on [0,1] (default off)",
            presets={"released-code": 0.1}),))


@dataclasses.dataclass(frozen=True)
class DarkSettings(FilterSettings):
    CRITERIA = CRITERIA + (DARK,)
    min_key_brightness: float | None = DARK.settings[0].dataclass_field()


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    root = tmp_path_factory.mktemp("sun3d")
    K, images, depths, R, t = synthetic.video_with_faults(18, (80, 60))
    for index in DARK_FRAMES:
        images[index] = (images[index] // 4).astype(np.uint8)
    sun3d.write_sequence(str(root), "room/dim", images, depths, K, R, t)
    return sun3d.read_sequence(str(root), "room/dim")


def test_the_declared_criterion_is_an_option_with_its_help_and_preset_value():
    parser = argparse.ArgumentParser()
    add_settings_options(parser, DarkSettings, preset=True)
    assert "--min-key-brightness" in parser.format_help() and "mean grey value of the key image" in parser.format_help()
    assert parser.parse_args(["--min-key-brightness", "0.2"]).min_key_brightness == 0.2
    assert parser.parse_args(["--min-key-brightness", "off"]).min_key_brightness == OFF
    with pytest.raises(SystemExit):
        parser.parse_args(["--min-key-brightness", "-1"])
    assert presets(DarkSettings)["released-code"].min_key_brightness == 0.1
    assert presets(DarkSettings)["paper"].min_key_brightness is None


def test_the_declared_criterion_rejects_counts_and_scores(sequence):
    settings = presets(DarkSettings)["paper"].replace(stride=1, window=6, max_partners=10_000, check_stride=1,
                                                       max_pose_correction=OFF, min_key_brightness=0.2)
    engine = SequenceFilter(sequence, settings, np.random.SeedSequence(0), record=True)
    result = engine.run()
    dark = [(i, j) for i, j, reason in engine.decisions if reason == "dark key image"]
    assert dark and {i for i, _ in dark} <= set(DARK_FRAMES)
    assert result.counters["rejected: dark key image"] == len(dark)
    assert "rejected: dark key image" in rejection_table(result.counters)
    assert result.pairs and all(pair.i not in DARK_FRAMES for pair in result.pairs)
    for pair in result.pairs[:5]:
        image = result.frames.get(pair.i).image.astype(np.float64) / 255  # by hand: ITU-R 601 luma
        expected = (image @ np.array([0.299, 0.587, 0.114])).mean()
        assert pair.scores["key_brightness"] == pytest.approx(expected, abs=1e-5)
    # Off (its preset default), the criterion is not run and scores nothing.
    off = SequenceFilter(sequence, settings.replace(min_key_brightness=OFF), np.random.SeedSequence(0)).run()
    assert "rejected: dark key image" not in off.counters and "key_brightness" not in off.pairs[0].scores
    assert {(p.i, p.j) for p in result.pairs} < {(p.i, p.j) for p in off.pairs}

"""What annotate writes for each real scene of ../shared/realscenes, check-annotations and render-blendswap
accept, and pairs come out (tiny renders; each scene skips when its folder is absent)."""

import shutil
from pathlib import Path

import pytest

pytest.importorskip("bpy")

from demon_data.cli import main  # noqa: E402
from demon_data.shards.reader import iter_pair_samples  # noqa: E402

REAL = Path(__file__).resolve().parents[1] / ".." / "shared" / "realscenes"
SCENES = ["cornell_open/cornell_box.blend", "engineer_sleep/bedroom.blend", "garage/garage.blend",
          "godot_room/room.blend", "hall/hall_empty.blend"]
pytestmark = [pytest.mark.blender, pytest.mark.slow]


@pytest.mark.parametrize("scene", SCENES)
def test_annotate_check_and_render_round_trip(scene, tmp_path, capsys):
    path = REAL / scene
    if not path.is_file():
        pytest.skip(f"real scene not found at {path}")
    annotations = tmp_path / "annotations"
    out = annotations / f"{path.stem}.json"
    assert main(["annotate", str(path), "--out", str(out), "--preview-pairs", "1", "--samples", "1"]) == 0
    printed = capsys.readouterr().out
    assert "1 of 1 preview pairs sampled" in printed, printed
    assert main(["check-annotations", str(annotations), "--scenes", str(path.parent), "--no-previews", "--pairs", "1",
                 "--quiet"]) == 0, capsys.readouterr().out
    shards = tmp_path / "shards"
    assert main(["render-blendswap", "--scenes", str(path.parent), "--annotations", str(annotations), "--n", "1",
                 "--size", "32x24", "--samples", "1", "--no-auto-exposure", "--no-denoise", "--max-clipped", "1",
                 "--min-gradient", "0", "--workers", "0", "--quiet", "--out", str(shards)]) == 0
    assert len(list(iter_pair_samples(str(shards)))) == 1
    shutil.rmtree(shards)

"""Rendered pairs agree with their own ground truth: image 2 warped into view 1 is image 1."""

import numpy as np
import pytest
import torch

from demon_data import geometry
from demon_data.cli import build_parser
from demon_data.commands.render_scenes11 import job_params
from demon_data.sample import Sample
from demon_data.shards.reader import decode_member

pytest.importorskip("bpy")
pytestmark = pytest.mark.blender


def _params(*options):
    args = build_parser().parse_args(["render-scenes11", "--n", "4", "--out", "unused", *options])
    return job_params(args)


def _decode(record) -> Sample:
    """A record written as format 1, read as its pair."""
    return Sample.from_decoded({k: (v if k == "__key__" else decode_member(k, v)) for k, v in record.items()}).pair(2)


def _torch(array):
    return torch.as_tensor(np.asarray(array, dtype=np.float64))[None]


def _smooth(depth):
    """Pixels whose 4 neighbours have depth within 10 % (no occluding edge through them)."""
    d = torch.nan_to_num(depth, posinf=1e6)
    ok = torch.isfinite(depth) & (depth > 0)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        shifted = torch.roll(d, (dy, dx), (1, 2))
        ok &= (shifted - d).abs() < 0.1 * d
    ok[:, [0, -1], :] = False
    ok[:, :, [0, -1]] = False
    return ok


#: Lambertian surfaces, textures coarse enough not to alias at 64 x 48, enough samples that
#: path-tracing noise stays well under the threshold.
CLEAN = ("--size", "64x48", "--samples", "64", "--depth2", "--specular-max", "0", "--roughness-min", "1",
         "--texture-scale-max", "1.5", "--seed", "5")


def _warp_error(sample: Sample) -> tuple[float, float]:
    """Mean |image 1 - image 2 warped| over the pixels seen in view 2 (inside image 2, not
    occluded there: view 2's depth) away from depth edges in both views, and their share."""
    k, r, t = _torch(sample.views[0].K), _torch(sample.motion().R), _torch(sample.motion().t)
    depth1, depth2 = _torch(sample.views[0].depth), _torch(sample.views[1].depth)
    image1 = _torch(sample.views[0].image).permute(0, 3, 1, 2) / 255
    image2 = _torch(sample.views[1].image).permute(0, 3, 1, 2) / 255
    flow = geometry.depth_to_flow(depth1, k, r, t)
    visible = geometry.visibility_mask(depth1, k, r, t, depth2.shape[-2:], margin=1.0, depth2=depth2)
    warped_smooth = geometry.warp(_smooth(depth2).to(torch.float64)[:, None], flow)[:, 0] > 0.999
    mask = visible & _smooth(depth1) & warped_smooth
    difference = (image1 - geometry.warp(image2, flow)).abs().mean(1)[mask]
    return float(difference.mean()), float(mask.float().mean())


@pytest.mark.slow
def test_image2_warped_with_ground_truth_matches_image1():
    from demon_data.jobs.scenes11 import scenes11_unit

    result = scenes11_unit(_params(*CLEAN, "--pairs-per-scene", "2"), 0)
    assert len(result.records) == 2
    errors = []
    for record in result.records:
        error, share = _warp_error(_decode(record))
        assert share > 0.2
        errors.append(error)
    assert max(errors) < 0.03, errors


@pytest.mark.slow
def test_every_source_view_of_four_warps_into_the_key_view():
    from demon_data.jobs.scenes11 import scenes11_unit
    from demon_data.sample import Sample

    result = scenes11_unit(_params(*CLEAN, "--pairs-per-scene", "2", "--views", "4"), 0)
    assert len(result.records) == 2 and result.counters["samples"] == 2
    errors = []
    for record in result.records:
        sample = Sample.from_decoded({k: (v if k == "__key__" else decode_member(k, v))
                                     for k, v in record.items()})
        assert len(sample.views) == 4 and sample.keyview == 1
        for pair in sample.pairs():
            error, share = _warp_error(pair)
            assert share > 0.2, pair.key
            errors.append(error)
            assert pair.scores["visible"] >= 0.5 - 0.05, pair.key
    assert max(errors) < 0.03, errors

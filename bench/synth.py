"""Synth throughput against the previous ray caster, and verify throughput, on this machine.

    .venv/bin/python bench/synth.py [--n 16] [--size 256x192]

Pairs per CPU second (process time: the machine may be shared) of `demon-data synth` in one
process, with the current ray caster against the previous one (kept below, as it was: every
ray against every object in float64 torch tensors), taking turns in the same run; the ray
casting of a pair alone (depth 1 and both images) likewise, and the largest differences
between the two casters' depth, normals and images. Also pairs/s of a pool of one worker per
core against one process, and samples/s of `demon-data verify` against a plain webdataset pass
that only decodes (the baseline for verification's own cost).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demon_data.cli import OneLineErrorParser  # noqa: E402
from demon_data.commands.common import count  # noqa: E402
from demon_data.errors import exit_on_bad_input  # noqa: E402
from demon_data.geometry import camera_center, pixel_rays  # noqa: E402
from demon_data.setting_fields import parse_size  # noqa: E402

# The previous ray caster: every ray against every object, float64 [rays, objects, 3] tensors.
_CHUNK = 1 << 16
_EPS = 1e-9


def _t(array, like=None):
    return torch.as_tensor(np.asarray(array), dtype=torch.float64 if like is None else like.dtype)


def _closest(current, distance, normal, surface):
    better = distance < current[0]
    return (torch.where(better, distance, current[0]), torch.where(better[:, None], normal, current[1]),
            torch.where(better, surface, current[2]))


def _ground(origins, directions):
    s = torch.where(directions[:, 2] < -_EPS, -origins[:, 2] / directions[:, 2], torch.full_like(origins[:, 2], np.inf))
    s = torch.where((s > _EPS) & (origins[:, 2] > 0), s, torch.full_like(s, np.inf))
    normal = torch.zeros_like(origins)
    normal[:, 2] = 1
    return s, normal, torch.zeros_like(s, dtype=torch.long)


def _spheres(origins, directions, centres, radii, first_row):
    if len(radii) == 0:
        return None
    oc = origins[:, None, :] - centres[None]
    a = (directions * directions).sum(-1, keepdim=True)
    b = 2 * (oc * directions[:, None, :]).sum(-1)
    c = (oc * oc).sum(-1) - radii[None] ** 2
    disc = b * b - 4 * a * c
    root = torch.sqrt(disc.clamp_min(0))
    near, far = (-b - root) / (2 * a), (-b + root) / (2 * a)
    s = torch.where(near > _EPS, near, far)
    s = torch.where((disc >= 0) & (s > _EPS), s, torch.full_like(s, np.inf))
    s, index = s.min(1)
    points = origins + s[:, None] * directions
    return s, (points - centres[index]) / radii[index, None], index + first_row


def _boxes(origins, directions, centres, half_sizes, yaws, first_row):
    if len(yaws) == 0:
        return None
    cos, sin = torch.cos(yaws), torch.sin(yaws)
    zero, one = torch.zeros_like(cos), torch.ones_like(cos)
    to_box = torch.stack([torch.stack([cos, sin, zero], -1), torch.stack([-sin, cos, zero], -1),
                          torch.stack([zero, zero, one], -1)], -2)
    local_origin = torch.einsum("bij,nbj->nbi", to_box, origins[:, None, :] - centres[None])
    local_direction = torch.einsum("bij,nj->nbi", to_box, directions)
    safe = torch.where(local_direction.abs() < 1e-30, torch.full_like(local_direction, 1e-30), local_direction)
    t1 = (-half_sizes[None] - local_origin) / safe
    t2 = (half_sizes[None] - local_origin) / safe
    t_near, axis = torch.minimum(t1, t2).max(-1)
    t_far = torch.maximum(t1, t2).min(-1).values
    s = torch.where((t_far >= t_near) & (t_near > _EPS), t_near, torch.full_like(t_near, np.inf))
    s, index = s.min(1)
    picked_axis = axis.gather(1, index[:, None])[:, 0]
    rows = torch.arange(len(s))
    sign = -torch.sign(local_direction[rows, index, picked_axis])
    local_normal = torch.zeros(len(s), 3, dtype=origins.dtype)
    local_normal[rows, picked_axis] = sign
    return s, torch.einsum("nji,nj->ni", to_box[index], local_normal), index + first_row


def previous_cast(scene, origins, directions):
    """(distance, normal, surface) of the first hits, as the previous caster found them."""
    hits = _ground(origins, directions)
    box_count = len(scene.box_yaws)
    for found in (
        _boxes(origins, directions, *(_t(a, origins) for a in (scene.box_centres, scene.box_half_sizes, scene.box_yaws)), 1),
        _spheres(origins, directions, _t(scene.sphere_centres, origins), _t(scene.sphere_radii, origins), 1 + box_count),
    ):
        if found is not None:
            hits = _closest(hits, *found)
    return hits[0], hits[1], torch.where(torch.isinf(hits[0]), torch.full_like(hits[2], -1), hits[2])


def _previous_shade(scene, origins, directions, hits):
    distance, normal, surface_row = hits
    texture = scene.texture
    row = surface_row.clamp_min(0)
    points = origins + torch.nan_to_num(distance, posinf=0.0)[:, None] * directions
    waves, phases = _t(texture.waves, origins)[row], _t(texture.phases, origins)[row]
    pattern = 0.5 + 0.25 * torch.sin(torch.einsum("nkj,nj->nk", waves, points) + phases).sum(-1)
    colour_a, colour_b = _t(texture.colour_a, origins)[row], _t(texture.colour_b, origins)[row]
    albedo = colour_a + (colour_b - colour_a) * pattern[:, None]
    light = scene.ambient + (1 - scene.ambient) * (normal @ _t(scene.sun, origins)).clamp_min(0)
    up = (directions[:, 2] / directions.norm(dim=-1)).clamp_min(0).sqrt()[:, None]
    horizon, zenith = _t(scene.sky_horizon, origins), _t(scene.sky_zenith, origins)
    sky = horizon + (zenith - horizon) * up
    return torch.where((surface_row >= 0)[:, None], albedo * light[:, None], sky).clamp(0, 1)


def _previous_camera_rays(r, t, k, height, width):
    directions = pixel_rays(_t(k)[None], height, width)[0].reshape(-1, 3) @ _t(r)
    return camera_center(_t(r), _t(t)).expand_as(directions), directions


def _chunks(function, origins, directions):
    parts = [function(origins[i: i + _CHUNK], directions[i: i + _CHUNK]) for i in range(0, len(origins), _CHUNK)]
    return [torch.cat(items) for items in zip(*parts)]


def previous_render_depth(scene, r, t, k, size):
    """Depth ``[H, W]`` and camera-frame normals ``[H, W, 3]``, as the previous caster made them."""
    width, height = size
    origins, directions = _previous_camera_rays(r, t, k, height, width)
    depth, normal = _chunks(lambda o, d: previous_cast(scene, o, d)[:2], origins, directions)
    normal = torch.where(torch.isinf(depth)[:, None], torch.zeros_like(normal), normal @ _t(r).T)
    return depth.reshape(height, width).numpy(), normal.reshape(height, width, 3).numpy()


def previous_render_image(scene, r, t, k, size, supersample=2):
    """An ``[H, W, 3]`` uint8 image, as the previous caster made it (float32 rays)."""
    width, height = size
    k_fine = np.asarray(k, np.float64).copy()
    k_fine[:2] *= supersample
    origins, directions = (a.float() for a in _previous_camera_rays(r, t, k_fine, height * supersample,
                                                                      width * supersample))
    (colour,) = _chunks(lambda o, d: (_previous_shade(scene, o, d, previous_cast(scene, o, d)),), origins, directions)
    colour = colour.reshape(height, supersample, width, supersample, 3).mean((1, 3))
    return np.round(colour.numpy() * 255).astype(np.uint8)


@contextlib.contextmanager
def previous_caster():
    """`demon-data synth` with the previous ray caster, in this process: camera previews
    (``jobs/synth.py``) and the pairs (its renderer, ``jobs/raycasters.py``)."""
    from demon_data.jobs import raycasters, synth

    current = synth.render_depth, raycasters.render_depth, raycasters.render_image
    synth.render_depth = raycasters.render_depth = previous_render_depth
    raycasters.render_image = previous_render_image
    try:
        yield
    finally:
        synth.render_depth, raycasters.render_depth, raycasters.render_image = current


def sample_pairs(count: int):
    """``count`` (scene, pose) proposals of the synth job's scene and camera samplers."""
    from demon_data.synth.cameras import SynthCameraOptions, propose_pair
    from demon_data.synth.scene import sample_scene

    pairs = []
    for seed in range(count):
        rng = np.random.default_rng(seed)
        scene = sample_scene(rng)
        pairs.append((scene, propose_pair(rng, scene, SynthCameraOptions())))
    return pairs


def differences(pairs, size) -> dict:
    """The largest differences between the two casters over both views of ``pairs``."""
    from demon_data.geometry import np as gn
    from demon_data.synth.raycast import render_depth, render_image

    k = gn.demon_intrinsics(*size)
    worst = {"depth_relative": 0.0, "normal": 0.0, "image_levels": 0, "sky_mismatches": 0}
    for scene, (r1, t1, r2, t2) in pairs:
        for r, t in ((r1, t1), (r2, t2)):
            (depth, normal), (old_depth, old_normal) = render_depth(scene, r, t, k, size), \
                previous_render_depth(scene, r, t, k, size)
            finite = np.isfinite(old_depth)
            worst["sky_mismatches"] += int((np.isfinite(depth) != finite).sum())
            relative = np.abs(depth[finite] - old_depth[finite]) / old_depth[finite]
            worst["depth_relative"] = max(worst["depth_relative"], float(relative.max(initial=0)))
            worst["normal"] = max(worst["normal"], float(np.abs(normal - old_normal).max()))
            image = render_image(scene, r, t, k, size).astype(int)
            levels = np.abs(image - previous_render_image(scene, r, t, k, size)).max()
            worst["image_levels"] = max(worst["image_levels"], int(levels))
    return worst


def _cpu(function) -> float:
    start = time.process_time()
    function()
    return time.process_time() - start


def _timed(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def _cast_pair(scene, pose, size, depth, image):
    from demon_data.geometry import np as gn

    k = gn.demon_intrinsics(*size)
    depth(scene, pose[0], pose[1], k, size)
    image(scene, pose[0], pose[1], k, size)
    image(scene, pose[2], pose[3], k, size)


def caster_rows(n: int, size, rounds: int = 2) -> list[dict]:
    """Pairs per CPU second of the command and of ray casting alone, new against previous,
    the two taking turns (``rounds`` times each) in this process."""
    from demon_data.cli import main
    from demon_data.synth.raycast import render_depth, render_image

    torch.set_num_threads(1)  # as the command's workers run
    label = f"{size[0]}x{size[1]}"
    pairs = sample_pairs(max(2, n // 4))
    cpu = {"command": [0.0, 0.0], "cast": [0.0, 0.0]}
    with tempfile.TemporaryDirectory() as directory:
        # Untimed: the first run imports the writers' modules and starts their encoders.
        main(["synth", "--n", "1", "--size", label, "--workers", "0", "--quiet", "--out", f"{directory}/warm-up"])
        for turn in range(2 * rounds):
            previous = turn % 2 == 1
            out = f"{directory}/{turn}"
            command = ["synth", "--n", str(n), "--seed", "1", "--size", label, "--workers", "0", "--quiet", "--out", out]
            with previous_caster() if previous else contextlib.nullcontext():
                cpu["command"][previous] += _cpu(lambda: main(command))
            depth, image = (previous_render_depth, previous_render_image) if previous else (render_depth, render_image)
            cpu["cast"][previous] += _cpu(lambda: [_cast_pair(s, p, size, depth, image) for s, p in pairs])
    return [
        {"stage": f"synth {label}, pairs per CPU second, 1 process (vs the previous ray caster, same run)",
         "ours": rounds * n / cpu["command"][0], "baseline": rounds * n / cpu["command"][1]},
        {"stage": f"synth {label} ray casting (depth 1, both images), pairs per CPU second (vs the previous caster)",
         "ours": rounds * len(pairs) / cpu["cast"][0], "baseline": rounds * len(pairs) / cpu["cast"][1]},
    ]


def measure(quick: bool = True, n: int | None = None, size: str = "256x192") -> list[dict]:
    """Rows of (stage, ours, baseline) for the benchmark table."""
    import webdataset as wds

    from demon_data.cli import main
    from demon_data.inspection.verify import verify
    from demon_data.shards.reader import decode_member, resolve_shards

    n = n or (8 if quick else 24)
    width, height = (int(v) for v in size.split("x"))
    rows = caster_rows(n, (width, height))
    cores = len(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory() as directory:
        common = ["synth", "--n", str(4 * n), "--seed", "1", "--size", size, "--quiet"]
        inline = _timed(lambda: main(common + ["--out", f"{directory}/inline", "--workers", "0"]))
        pool = _timed(lambda: main(common + ["--out", f"{directory}/pool", "--workers", str(cores)]))
        files = resolve_shards(f"{directory}/pool")
        plain = _timed(lambda: sum(1 for _ in wds.WebDataset(files, shardshuffle=False).decode(decode_member)))
        checked = _timed(lambda: verify(f"{directory}/pool", progress=False))
    return rows + [
        {"stage": f"synth {size}, pairs/s ({cores} workers vs 1 process)", "ours": 4 * n / pool, "baseline": 4 * n / inline},
        {"stage": "verify, samples/s (vs plain webdataset decode)", "ours": 4 * n / checked, "baseline": 4 * n / plain},
    ]


def print_table(rows: list[dict]) -> None:
    width = max(len(row["stage"]) for row in rows) + 2
    print(f"{'stage':<{width}}{'ours':>10}{'baseline':>10}{'ratio':>8}")
    for row in rows:
        print(f"{row['stage']:<{width}}{row['ours']:>10.2f}{row['baseline']:>10.2f}{row['ours'] / row['baseline']:>8.2f}")


if __name__ == "__main__":
    parser = OneLineErrorParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=count, default=16, help="pairs per turn of each caster (default 16)")
    parser.add_argument("--size", type=parse_size, default=(256, 192), help="WxH (4:3; default 256x192)")
    arguments = parser.parse_args()
    with exit_on_bad_input(Path(__file__).name):
        print_table(measure(quick=False, n=arguments.n, size="x".join(map(str, arguments.size))))
        print("largest differences, current vs previous caster, both views of 8 pairs:",
              differences(sample_pairs(8), arguments.size))

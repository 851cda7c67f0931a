"""``demon-data synth``: procedural pairs ray-cast exactly, no Blender needed."""

from __future__ import annotations

from ..jobs.params import SOURCE_SEPARATION
from . import common


def register(subparsers):
    parser = subparsers.add_parser(
        "synth",
        help="procedural pairs (boxes, spheres, ground plane) ray-cast exactly, without Blender",
        description="Write N procedural pairs with exact depth and motion: textured boxes and spheres on a "
        "ground plane, ray-cast in torch, at DeMoN's intrinsics, with camera motion like Scenes11's.",
    )
    parser.add_argument("--n", type=common.count, required=True, help="number of samples (pairs, or N-view samples with --views)")
    parser.add_argument("--seed", type=common.non_negative, default=0, help="random seed; the same seed gives the same shards")
    common.add_size_argument(parser)
    parser.add_argument("--pairs-per-scene", type=common.count, default=4, metavar="P",
                        help="samples rendered per scene (default 4)")
    common.add_views_argument(parser, "the key camera as for a pair; each source camera drawn like a pair's "
                              "camera 2 relative to it, with at least 50 %% of the key view visible in it "
                              "(occlusion-tested), and source cameras apart by at least "
                              f"{SOURCE_SEPARATION} x the shorter of their baselines to the key camera")
    parser.add_argument("--supersample", type=common.count, default=2, metavar="S", help="S x S rays per image pixel (default 2)")
    common.add_depth_all_arguments(parser)
    parser.add_argument("--normals", action="store_true",
                        help="also store exact camera-space normals of view 1 (of every view with --depth-all)")
    common.add_output_arguments(parser, samples_per_shard=256)
    common.add_executor_arguments(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..jobs import synth

    params = synth.SynthParams(seed=args.seed, n=args.n, pairs_per_scene=args.pairs_per_scene, size=args.size,
                               supersample=args.supersample, depth_all=args.depth_all, normals=args.normals,
                               views=args.views, codec=args.codec)
    job = synth.job(params, common.units_per_shard(args.samples_per_shard, args.pairs_per_scene))
    report = common.run_with_executor(job, args)
    return 1 if report.failed_units else 0

"""``demon-data stats``: counts, motion and depth statistics comparable to the paper's Table 1."""

from __future__ import annotations

from pathlib import Path

from ..paper import table1_row

#: The statistics printed per source view of N-view samples.
PER_VIEW_COLUMNS = ("rotation_deg", "triangulation_deg", "baseline", "visible_fraction")


def register(subparsers):
    parser = subparsers.add_parser(
        "stats",
        help="sample counts, baseline, rotation and triangulation angles, visibility, depth range",
        description="Compute per-pair statistics (baseline, rotation angle, median triangulation angle, "
        "visible fraction, sky and valid-depth fractions, depth range), print mean and sd next to the "
        "paper's Table 1, and write stats.json and a histogram PNG. An N-view sample counts as its key "
        "view paired with each source view; stats.json also summarises each source view (by its member "
        "number) against the key view, printed where samples have more than one source view.",
    )
    parser.add_argument("shards", help="shard directory (with manifest.json), brace pattern or glob")
    parser.add_argument("--out", type=Path, default=None,
                        help="stats.json path (default: stats.json in the shard directory, or ./stats.json)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from ..inspection.stats import dataset_statistics, plot_histograms
    from ..shards.manifest import write_json_atomically
    from ..shards.reader import manifest_of, resolve_shards

    shards = resolve_shards(args.shards)  # a bad spec is a one-line error before the progress bar
    manifest = manifest_of(args.shards)
    total = None if manifest is None else sum(shard["samples"] for shard in manifest["shards"])
    with tqdm(total=total, unit="sample", desc="stats", disable=args.quiet) as bar:
        result, rows = dataset_statistics(shards, bar)
    sources = result["sources"]
    out = args.out or (Path(args.shards) / "stats.json" if Path(args.shards).is_dir() else Path("stats.json"))
    write_json_atomically(out, result)
    plot = out.with_suffix(".png")
    plot_histograms(rows, plot)
    _print(result, sources)
    print(f"wrote {out} and {plot}")
    return 0


def _print(result, sources):
    print(f"{result['samples']} samples; sources: " + ", ".join(f"{name} {count}" for name, count in sources.items())
          + "; sizes: " + ", ".join(f"{size} {count}" for size, count in result["sizes"].items()))
    print(f"{'statistic':<22}{'mean':>10}{'sd':>10}{'min':>10}{'median':>10}{'max':>10}")
    for name, values in result["statistics"].items():
        print(f"{name:<22}" + "".join(f"{values[key]:>10.3f}" for key in ("mean", "sd", "min", "median", "max")))
    if len(result["per_source_view"]) > 1:
        print("per source view (against the key view), mean:")
        print(f"{'view':<6}{'pairs':>7}" + "".join(f"{name:>19}" for name in PER_VIEW_COLUMNS))
        for number, summary in sorted(result["per_source_view"].items(), key=lambda item: int(item[0])):
            count = max((values["count"] for values in summary.values()), default=0)
            print(f"{number:<6}{count:>7}" + "".join(
                f"{summary[name]['mean']:>19.3f}" if name in summary else f"{'-':>19}" for name in PER_VIEW_COLUMNS))
    for row in filter(None, map(table1_row, sources)):
        print(row)

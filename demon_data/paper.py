"""The published figures our sets and scores are printed beside, from Ummenhofer et al.,
"DeMoN: Depth and Motion Network for Learning Monocular Stereo", CVPR 2017: Table 1 of its
supplementary (the training sets' motion, read by ``stats`` and ``card``) and Table 2, left
(the test errors, read by ``demon_model.evaluate``).
"""

from __future__ import annotations

#: Table 1 of the paper's supplementary: rotation and triangulation angle (mean, sd), degrees.
TABLE1 = {
    "sun3d": ((10.6, 7.5), (5.2, 4.6)),
    "rgbd": ((10.4, 8.3), (6.8, 4.5)),
    "scenes11": ((3.3, 2.1), (5.3, 4.4)),
    "mvs": ((34.3, 24.7), (28.9, 17.5)),
    "blendswap": ((23.1, 17.1), (20.1, 13.6)),
}
#: Our source names where Table 1 (and DeMoN's h5 files) name the dataset otherwise.
TABLE1_NAMES = {"tum": "rgbd", "colmap": "mvs"}


def table1_row(source: str) -> str | None:
    """Table 1's line for the samples of ``source``, or None where it has none."""
    name = TABLE1_NAMES.get(source, source)
    if name not in TABLE1:
        return None
    (rotation, rotation_sd), (angle, angle_sd) = TABLE1[name]
    return f"paper, {name}: rotation {rotation} (sd {rotation_sd}) deg, triangulation angle {angle} (sd {angle_sd}) deg"


#: Table 2 (left): L1-inv, sc-inv, L1-rel, rotation and translation-direction errors (degrees)
#: per test set, under the paper's protocol: depth only at pixels visible in both images, no
#: scaling (the released code's default scores every valid pixel; docs/evaluation.md);
#: ``None``: not reported.
TABLE2_METRICS = ("l1_inv", "sc_inv", "l1_rel", "rot", "tran")
TABLE2_CITATION = "Ummenhofer et al., DeMoN, CVPR 2017, Table 2"
TABLE2 = {
    "MVS": {"DeMoN": (0.047, 0.202, 0.305, 5.156, 14.447), "Base-Oracle": (0.019, 0.197, 0.105, 0.0, 0.0),
            "Base-SIFT": (0.056, 0.309, 0.361, 21.180, 60.516)},
    "Scenes11": {"DeMoN": (0.019, 0.315, 0.248, 0.809, 8.918), "Base-Oracle": (0.023, 0.618, 0.349, 0.0, 0.0),
                 "Base-SIFT": (0.051, 0.900, 1.027, 6.179, 56.650)},
    "RGB-D": {"DeMoN": (0.028, 0.130, 0.212, 2.641, 20.585), "Base-Oracle": (0.026, 0.398, 0.336, 0.0, 0.0),
              "Base-SIFT": (0.050, 0.577, 0.703, 12.010, 56.021)},
    "SUN3D": {"DeMoN": (0.019, 0.114, 0.172, 1.801, 18.811), "Base-Oracle": (0.020, 0.241, 0.220, 0.0, 0.0),
              "Base-SIFT": (0.029, 0.290, 0.286, 7.702, 41.825)},
}
#: A sample's source (ours, or an imported DeMoN test file's name) -> Table 2's test set.
TABLE2_SETS = {"mvs": "MVS", "scenes11": "Scenes11", "tum": "RGB-D", "rgbd": "RGB-D", "sun3d": "SUN3D"}


def table2_set(source: str) -> str | None:
    """Table 2's test set a source belongs to (``rgbd_test`` -> ``RGB-D``), None if none."""
    return TABLE2_SETS.get(source.split("_")[0].split("-")[0].lower())


def table2_rows(source: str) -> dict[str, dict[str, float | None]]:
    """``{"DeMoN (paper)": {metric: value}, ...}`` for the source's Table 2 test set (empty if none)."""
    name = table2_set(source)
    if name is None:
        return {}
    return {f"{method} (paper)": dict(zip(TABLE2_METRICS, values)) for method, values in TABLE2[name].items()}

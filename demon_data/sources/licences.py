"""Under which terms each source's data may be used, and how to cite it: one :class:`Licence`
per dataset, a field of each video source's registration (:mod:`.registry`) and of each
writer's (:mod:`demon_data.writers`), read by ``demon-data card``.

A sample made from a dataset (filtered, resampled, re-rendered) is a derivative of it: it
takes the licence of its inputs, and a shared set must keep their terms and citations. Where
a dataset's authors state no licence, the text says so rather than guess one.
"""

from __future__ import annotations

from dataclasses import dataclass

#: What every derived set carries: it is bound by the terms of what it was made from.
DERIVED = "samples made from this data take its licence: keep its terms and cite it"


@dataclass(frozen=True)
class Licence:
    dataset: str  # the dataset's name as its authors write it
    terms: str  # the licence, or the terms its authors state
    url: str  # where the terms are stated
    citation: str  # the paper to cite
    #: Scenes are made from a seed (synth, Scenes11): a scene is identified by seed and name.
    generated: bool = False

    def as_dict(self) -> dict:
        return {"dataset": self.dataset, "terms": self.terms, "url": self.url, "citation": self.citation}


SUN3D = Licence(
    "SUN3D", "no licence stated by its authors; distributed for research (DeMoN's files made from it: "
    "\"for research purposes only\")", "https://sun3d.cs.princeton.edu/",
    "J. Xiao, A. Owens, A. Torralba, \"SUN3D: A Database of Big Spaces Reconstructed Using SfM and Object "
    "Labels\", ICCV 2013")
TUM_RGBD = Licence(
    "TUM RGB-D", "Creative Commons Attribution 4.0 (CC BY 4.0)", "https://cvg.cit.tum.de/data/datasets/rgbd-dataset",
    "J. Sturm, N. Engelhard, F. Endres, W. Burgard, D. Cremers, \"A Benchmark for the Evaluation of RGB-D SLAM "
    "Systems\", IROS 2012")
SEVEN_SCENES = Licence(
    "7-Scenes (Microsoft Research) / 3DMatch", "7-Scenes: the terms on Microsoft Research's download page "
    "(the files state none; read them there before publishing); 3DMatch repackages 7-Scenes, SUN3D and other scans under their own terms",
    "https://www.microsoft.com/en-us/research/project/rgb-d-dataset-7-scenes/",
    "J. Shotton, B. Glocker, C. Zach, S. Izadi, A. Criminisi, A. Fitzgibbon, \"Scene Coordinate Regression "
    "Forests for Camera Relocalization in RGB-D Images\", CVPR 2013; 3DMatch: A. Zeng et al., CVPR 2017")
SCANNET = Licence(
    "ScanNet", "ScanNet Terms of Use: non-commercial research and education only, shared only with people who "
    "agreed to the same terms", "http://www.scan-net.org/",
    "A. Dai, A. X. Chang, M. Savva, M. Halber, T. Funkhouser, M. Niessner, \"ScanNet: Richly-annotated 3D "
    "Reconstructions of Indoor Scenes\", CVPR 2017")
NYU_V2 = Licence(
    "NYU Depth Dataset V2", "no licence stated by its authors; distributed for research",
    "https://cs.nyu.edu/~fergus/datasets/nyu_depth_v2.html",
    "N. Silberman, D. Hoiem, P. Kohli, R. Fergus, \"Indoor Segmentation and Support Inference from RGBD "
    "Images\", ECCV 2012")
DEMON_H5 = Licence(
    "DeMoN's released h5 files (lmb-freiburg/demon)", "\"provided for research purposes only\" (its download "
    "script); each file also takes the terms of the dataset it was made from: SUN3D, TUM RGB-D, MVE's Citywall "
    "and Achteck-Turm, ShapeNet (Scenes11), NYU v2", "https://github.com/lmb-freiburg/demon",
    "B. Ummenhofer, H. Zhou, J. Uhrig, N. Mayer, E. Ilg, A. Dosovitskiy, T. Brox, \"DeMoN: Depth and Motion "
    "Network for Learning Monocular Stereo\", CVPR 2017, and the dataset of each file")
COLMAP = Licence(
    "your COLMAP reconstructions", "the licence of the photographs you reconstructed", "",
    "J. L. Schoenberger, J.-M. Frahm, \"Structure-from-Motion Revisited\", CVPR 2016, and the images' authors")
SYNTH = Licence(
    "demon-data synth (procedural, no external assets)", "made by this package from a seed; no third-party "
    "content", "", "this package", generated=True)
SCENES11 = Licence(
    "Scenes11-style renders (demon-data render-scenes11)", "the licence of the assets rendered: the shapes and "
    "textures given to --assets and --textures (ShapeNet's terms where ShapeNet models are used), else "
    "procedural shapes made by this package", "",
    "DeMoN (CVPR 2017) for the recipe; ShapeNet: A. X. Chang et al., arXiv:1512.03012, where its models are "
    "rendered", generated=True)
BLENDSWAP = Licence(
    "renders of your .blend scenes (demon-data render-blendswap)", "the licence of each .blend scene rendered "
    "(Blendswap scenes carry their own Creative Commons licence each: keep it and credit its author)",
    "https://www.blendswap.com/", "the authors of the .blend scenes")

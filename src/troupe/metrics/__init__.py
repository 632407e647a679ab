"""The field's dance metrics, on world joint positions (..., t, 24, 3) in metres at a stated fps.

Per dancer: kinetic and geometric features (FID_k, FID_g, Div_k, Div_g), beat alignment (FACT,
Bailando, GCD's MMC), PFC, foot skate. Per group: GMR, GMC, TIF. Joint positions from SMPL parameters come
from :func:`troupe.skeleton.smpl_to_joints`. Every function is pure: inputs are never modified.
Each module's docstring gives the exact definition and every choice made. Beside the field's metrics,
:mod:`troupe.metrics.motion` has the statistics a choreographer looks at (planted-foot skate, steps,
turns, knees, flight, travel) with the definitions the project's issues measure by.

May import: the top-level modules, :mod:`troupe.music`, :mod:`troupe.data` and
:mod:`troupe.outputs` (:mod:`troupe.metrics.evaluate` reads dance files and datasets).
"""

from troupe.metrics.beat import beat_align_bailando, beat_align_fact, beat_align_gcd
from troupe.metrics.collisions import BONE_RADII, intersecting_pairs, segment_distance, tif
from troupe.metrics.foot import foot_skate, pfc
from troupe.metrics.frechet import diversity, fid, frechet_distance, normalise_by_reference
from troupe.metrics.geometric import geometric_features, geometric_relations
from troupe.metrics.group import gmc, gmc_from_features, gmr, pair_correlation, subset_gmr
from troupe.metrics.kinetic import (
    frame_kinetic_features,
    group_kinetic_features,
    kinetic_energy_per_frame,
    kinetic_features,
)

__all__ = [
    "BONE_RADII", "beat_align_bailando", "beat_align_fact", "beat_align_gcd", "diversity", "fid", "foot_skate",
    "frame_kinetic_features", "frechet_distance", "geometric_features", "geometric_relations", "gmc",
    "gmc_from_features", "gmr",
    "group_kinetic_features", "intersecting_pairs", "kinetic_energy_per_frame", "kinetic_features",
    "normalise_by_reference", "pair_correlation", "pfc", "segment_distance", "subset_gmr", "tif",
]

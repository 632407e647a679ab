"""``troupe evaluate``: the field's metrics for generated group dances against a reference dataset.

The generated set is a folder of choreography ``.npz`` files (:class:`troupe.outputs.choreography.Choreography`),
one such file, or a dataset folder in the AIOZ-GDance layout (then one of its splits is the generated set). The
reference is a split (by default the test split) of a dataset. Every metric of :mod:`troupe.metrics` is computed and reported in
the layout of the PDVAE paper's Table 1; the reference's train split scored against its test split
is reported too, as the floor: what real data of the same kind scores.

Per dancer: kinetic and geometric features (FID_k, FID_g, Div_k = GenDiv, Div_g), beat alignment
(MMC = GCD's variant, BAS = Bailando's, BAS_fact = FACT's), PFC and foot skate. Per group: GMR, GMC and TIF.
Scores of a group are means over its dancers; set scores are means over groups (groups where a
score is undefined, e.g. GMC of a single dancer or BAS without music, are left out).

The result's notes say where a figure means little: a Frechet distance (FID_k, FID_g, GMR) from
too few samples for its feature dimensions (:func:`sample_notes`), a metric left out and why, and
generated dances much shorter or longer than the reference's (:func:`length_note`).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
from tqdm import tqdm

from troupe import __version__
from troupe import metrics as M
from troupe.data import gdance
from troupe.errors import TroupeError
from troupe.metrics.frechet import MIN_SAMPLES
from troupe.music import feature_cache
from troupe.outputs.choreography import Choreography, file_sha256

#: Table columns: (result key, heading, which way is better).
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("fid_k", "FID_k", "low"), ("fid_g", "FID_g", "low"), ("div_k", "Div_k", "real"), ("div_g", "Div_g", "real"),
    ("mmc", "MMC", "high"), ("bas", "BAS", "high"), ("pfc", "PFC", "low"), ("skate", "Skate", "low"),
    ("gmr", "GMR", "low"),
    ("gmc", "GMC", "high"), ("tif", "TIF", "low"),
)
#: Per-group scores, averaged over groups.
GROUP_SCORES: tuple[str, ...] = ("mmc", "bas", "bas_fact", "pfc", "skate", "gmc", "tif")
MIN_FRAMES = 3
#: Metrics over a set's samples: (result key, :class:`SetFeatures` field or None for Div's, which
#: needs only :data:`~troupe.metrics.frechet.MIN_SAMPLES` generated ones, what one sample is).
SET_METRICS: tuple[tuple[str, str | None, str], ...] = (
    ("fid_k", "kinetic", "dancers"), ("fid_g", "geometric", "dancers"), ("div_k", None, "dancers"),
    ("div_g", None, "dancers"), ("gmr", "group", "groups"),
)
#: Why a per-group score is undefined in a group (NaN), for the notes.
UNDEFINED_BECAUSE: dict[str, str] = {
    "mmc": "its music is unknown or no motion beat was found", "bas": "its music is unknown",
    "bas_fact": "its music is unknown or no motion beat was found",
    "skate": "no dancer's foot comes within the contact height of the floor", "gmc": "it has a single dancer",
}
#: Generated dances this many times shorter or longer on average than the reference's are noted.
LENGTH_RATIO = 2.0
HEADINGS: dict[str, str] = {key: heading for key, heading, _ in COLUMNS} | {"bas_fact": "BAS_fact"}


@dataclass(frozen=True)
class Group:
    """One group dance to evaluate: joints (n, t, 24, 3) metres at ``fps``; music beat frames (b,)
    or None when its music is unknown."""

    name: str
    joints: np.ndarray
    fps: int
    beat_frames: np.ndarray | None


@dataclass
class SetFeatures:
    """Features of a set: per dancer kinetic (d, 72) and geometric (d, 32), per group (g, 72), and
    the per-group scores of :data:`GROUP_SCORES` (NaN where undefined)."""

    kinetic: np.ndarray
    geometric: np.ndarray
    group: np.ndarray
    scores: dict[str, np.ndarray]
    groups: int
    dancers: int
    frames: int
    fps: int


@dataclass
class Evaluation:
    """Result of :func:`evaluate`: metrics of the generated set and of the floor (None if skipped)."""

    metrics: dict[str, float]
    floor: dict[str, float] | None
    info: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------- loading
def is_dataset(path: Path) -> bool:
    """Whether ``path`` is a dataset folder in the AIOZ-GDance layout."""
    return (Path(path) / "motions_smpl").is_dir()


@contextlib.contextmanager
def single_torch_thread() -> Iterator[None]:
    """Run torch on one intra-op thread inside the block, then restore the setting.

    Forward kinematics of one group is a few thousand tiny matrix products: extra torch threads
    gain nothing there, and on a busy machine they spin-wait (measured 25x slower on 2 cores).
    """
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def sequence_groups(seqs) -> list[Group]:
    """Loaded dataset sequences (:class:`troupe.data.gdance` sequences) as groups with their music beats."""
    with single_torch_thread():
        return [Group(s.name, s.joints(), s.fps, s.music.beat_frames) for s in seqs]


def dataset_groups(root: Path, split: str, progress: bool = True) -> list[Group]:
    """The groups of a dataset split, with their music beats (via :func:`troupe.data.gdance.load_split`)."""
    return sequence_groups(gdance.load_split(root, split, min_frames=MIN_FRAMES, progress=progress))


def _resolve_music(chor: Choreography, path: Path, reference: Path, notes: list[str]) -> Path | None:
    """The audio file a choreography names in its metadata: as given, beside the file, or in the
    reference's music folder; one whose sha256 differs from the recorded one is not used."""
    name = str(chor.meta.get("music") or "")
    if not name:
        return None
    for candidate in dict.fromkeys((Path(name), path.parent / name, reference / "music" / Path(name).name)):
        if candidate.is_file():
            sha = str(chor.meta.get("music_sha256") or "")
            if not sha or file_sha256(candidate) == sha:
                return candidate
            notes.append(f"{path.name}: {candidate} is not the music it was made for (sha256 differs); not used")
    return None


def _beats_for(chor: Choreography, path: Path, reference: Path, notes: list[str]) -> np.ndarray | None:
    """Music beats of a generated file: its own music, else the reference sequence of the same name."""
    music = _resolve_music(chor, path, reference, notes)
    if music is None:
        try:
            music = gdance.find_music(reference, path.stem)
        except TroupeError:
            notes.append(f"{path.name}: music {chor.meta.get('music') or '(none)'!s} not found and no reference "
                         f"sequence named {path.stem}; beat alignment skipped for it")
            return None
    try:
        return feature_cache.cached_music_features(music, fps=chor.fps).beat_frames
    except TroupeError as exc:
        notes.append(f"{path.name}: {exc}; beat alignment skipped for it")
        return None


def choreography_groups(files: list[Path], reference: Path, notes: list[str]) -> Iterator[Group]:
    """Groups read one by one from choreography files (so a large set is never all in memory)."""
    for path in files:
        chor = Choreography.load(path)
        if chor.num_frames < MIN_FRAMES:
            notes.append(f"{path.name}: only {chor.num_frames} frames; skipped")
            continue
        yield Group(path.stem, chor.joints, chor.fps, _beats_for(chor, path, reference, notes))


# ----------------------------------------------------------------------------- features
def group_scores(group: Group, frame_features: np.ndarray) -> dict[str, float]:
    """Per-group scores (:data:`GROUP_SCORES`) of one group, NaN where undefined; ``frame_features``
    are its dancers' per-frame kinetic features (n, t - 1, 72) for GMC."""
    j, fps = group.joints, group.fps
    beats = group.beat_frames
    if beats is None:
        beat_scores = dict.fromkeys(("mmc", "bas", "bas_fact"), float("nan"))
    else:
        beat_scores = {"mmc": float(np.mean(M.beat_align_gcd(j, beats, fps))),
                       "bas": float(np.mean(M.beat_align_bailando(j, beats, fps))),
                       "bas_fact": float(np.mean(M.beat_align_fact(j, beats, fps)))}
    skate = M.foot_skate(j, fps)
    return {**beat_scores, "pfc": float(np.mean(M.pfc(j, fps))),
            "skate": float(np.nanmean(skate)) if np.isfinite(skate).any() else float("nan"), "gmc": M.gmc_from_features(frame_features, fps),
            "tif": M.tif(j)}


def set_features(groups: Iterable[Group], total: int | None = None, published_bug: bool = False,
                 scores: bool = True, desc: str = "evaluating", progress: bool = True) -> SetFeatures:
    """Features (and, if ``scores``, per-group scores) of every group of a set, with a progress bar."""
    kinetic, geometric, group_feats, rows = [], [], [], []
    frames, fps_seen = 0, set()
    for group in tqdm(groups, total=total, desc=desc, unit="group", disable=not progress):
        j = np.asarray(group.joints, dtype=np.float64)
        fps_seen.add(group.fps)
        if len(fps_seen) > 1:
            raise TroupeError(f"{group.name} is at {group.fps} fps but other groups of the set at "
                              f"{min(fps_seen - {group.fps})} fps; resample them to one rate first")
        per_frame = M.kinetic_energy_per_frame(j, group.fps, published_bug=published_bug)  # (n, t-1, 24, 3)
        kinetic.append(M.kinetic.mean_features(per_frame))
        geometric.append(M.geometric_features(j, group.fps, published_bug))
        group_feats.append(M.group_kinetic_features(j, group.fps, published_bug))
        if scores:
            rows.append(group_scores(Group(group.name, j, group.fps, group.beat_frames),
                                     M.kinetic.log_frame_features(per_frame)))
        frames += j.shape[1]
    if not group_feats:
        raise TroupeError(f"{desc}: no group to evaluate")
    return SetFeatures(
        kinetic=np.concatenate(kinetic), geometric=np.concatenate(geometric), group=np.stack(group_feats),
        scores={k: np.array([r[k] for r in rows]) for k in GROUP_SCORES} if scores else {},
        groups=len(group_feats), dancers=sum(k.shape[0] for k in kinetic), frames=frames, fps=fps_seen.pop(),
    )


def _count(n: int, unit: str) -> str:
    return f"{n} {unit[:-1] if n == 1 else unit}"


def sample_notes(label: str, feats: SetFeatures, generated: bool = True) -> list[str]:
    """Notes on the set metrics (:data:`SET_METRICS`) that a set ``label`` is too small for.

    Fewer than :data:`~troupe.metrics.frechet.MIN_SAMPLES` samples: the metric is left out (NaN).
    At most c samples in c feature dimensions: the covariance (rank at most n - 1) is singular, and
    the Frechet distance then depends on the number of samples as much as on the dances; a generated
    set can even score below the floor. Div is a mean over the generated set's pairs only, so only a generated
    set (``generated``) is checked for it.
    """
    notes = []
    for unit, n in (("dancers", feats.dancers), ("groups", feats.groups)):
        keys = [(k, attr) for k, attr, u in SET_METRICS if u == unit and (attr is not None or generated)]
        left_out = [HEADINGS[k] for k, _ in keys if n < MIN_SAMPLES]
        dims = {HEADINGS[k]: getattr(feats, attr).shape[1] for k, attr in keys
                if attr is not None and MIN_SAMPLES <= n <= getattr(feats, attr).shape[1]}
        of = f" of {_count(feats.groups, 'groups')}" if unit == "dancers" else ""
        if left_out:
            notes.append(f"{' and '.join(left_out)} left out (-): the {label} has {_count(n, unit)}{of}, and "
                         f"{'a Frechet distance or a diversity' if unit == 'dancers' else 'a Frechet distance'} "
                         f"needs at least {MIN_SAMPLES}")
        if dims:
            names = " and ".join(dims)
            notes.append(f"{names} {'mean' if len(dims) > 1 else 'means'} little: the {label} has {_count(n, unit)}"
                         f"{of} for {' and '.join(map(str, dims.values()))} feature dimensions, so its covariance has "
                         f"rank at most {n - 1} and the distance reflects how few they are as much as the dances; "
                         f"{max(dims.values()) + 1} {unit} or more are needed")
    return notes


def score_notes(label: str, feats: SetFeatures) -> list[str]:
    """Notes on the per-group scores (:data:`GROUP_SCORES`) undefined in every group of a set ``label``
    (the metric is left out) or, for GMC, in some of them (its mean is over the others)."""
    notes = []
    for key, values in feats.scores.items():
        undefined = int(np.count_nonzero(~np.isfinite(values)))
        why = UNDEFINED_BECAUSE.get(key, "it is undefined there")
        if undefined == len(values):
            notes.append(f"{HEADINGS[key]} left out (-): undefined in every group of the {label} "
                         f"({why.replace('its ', 'their ').replace('it has', 'each has')})")
        elif undefined and key == "gmc":
            notes.append(f"GMC is the mean of {len(values) - undefined} of the {label}'s {feats.groups} groups: "
                         f"{_count(undefined, 'groups')} with a single dancer left out")
    return notes


def length_note(generated: SetFeatures, reference: SetFeatures) -> str | None:
    """A note when the generated dances last :data:`LENGTH_RATIO` times less or more on average than the
    reference's: the features are means over each dance's frames, so their spread, hence FID_k, FID_g
    and Div, depends on the length too."""
    gen_s = generated.frames / generated.groups / generated.fps
    ref_s = reference.frames / reference.groups / reference.fps
    if 1 / LENGTH_RATIO <= gen_s / ref_s <= LENGTH_RATIO:
        return None
    return (f"the generated dances last {gen_s:.1f} s on average, the reference's {ref_s:.1f} s: features averaged "
            f"over {'fewer' if gen_s < ref_s else 'more'} frames spread {'more' if gen_s < ref_s else 'less'}, "
            f"which moves FID_k, FID_g and Div; generate dances of the reference's length to compare like with like")


def _nanmean(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.mean(x[np.isfinite(x)])) if np.isfinite(x).any() else float("nan")


def compare(generated: SetFeatures, reference: SetFeatures) -> dict[str, float]:
    """All metrics of a generated set against a reference set (both from :func:`set_features`)."""
    if generated.fps != reference.fps:
        raise TroupeError(f"the generated dances are at {generated.fps} fps but the reference at {reference.fps}; "
                          "resample one of them first")
    out = {
        "fid_k": M.fid(generated.kinetic, reference.kinetic),
        "fid_g": M.fid(generated.geometric, reference.geometric),
        "div_k": M.diversity(generated.kinetic, reference.kinetic),
        "div_g": M.diversity(generated.geometric, reference.geometric),
        "gmr": M.gmr(generated.group, reference.group),
    }
    out.update({k: _nanmean(v) for k, v in generated.scores.items()})
    return out


def seed_summary(per_seed: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """One method's metrics over several sampling seeds -> ``{"mean": {...}, "sd": {...}}``.

    ``sd`` is the sample standard deviation (ddof 1; 0 for one seed); seeds where a metric is
    undefined (NaN) are left out of its figures.
    """
    if not per_seed:
        raise ValueError("seed_summary needs the metrics of at least one seed")
    out: dict[str, dict[str, float]] = {"mean": {}, "sd": {}}
    for key in per_seed[0]:
        x = np.asarray([m[key] for m in per_seed], dtype=np.float64)
        x = x[np.isfinite(x)]
        out["mean"][key] = float(x.mean()) if len(x) else float("nan")
        out["sd"][key] = float(x.std(ddof=1)) if len(x) > 1 else 0.0 if len(x) else float("nan")
    return out


def seed_wins(per_seed: list[dict[str, float]], other: list[dict[str, float]]) -> dict[str, int]:
    """For every metric of :data:`COLUMNS` with a direction ("low" or "high" is better): in how
    many seeds a method beats another, seed by seed (``other`` of the same length, or of length
    1 for a method that does not depend on the seed). A tie or an undefined value is no win."""
    if len(other) not in (1, len(per_seed)):
        raise ValueError(f"need 1 or {len(per_seed)} seeds of the other method, got {len(other)}")
    rival = other * len(per_seed) if len(other) == 1 else other
    wins = {}
    for key, _, better in COLUMNS:
        if better in ("low", "high") and key in per_seed[0]:
            sign = 1.0 if better == "low" else -1.0
            wins[key] = sum(int(sign * (a[key] - b[key]) < 0) for a, b in zip(per_seed, rival))
    return wins


# ----------------------------------------------------------------------------- the command
def evaluate(generated: str | Path, reference: str | Path, split: str = "test", generated_split: str = "test",
             floor: bool = True, published_bug: bool = False, progress: bool = True) -> Evaluation:
    """Evaluate a folder of choreography files, one such file, or a dataset's ``generated_split``
    against the ``split`` of the reference dataset, and the reference's train split against the same
    as the floor. The result's notes (:func:`sample_notes`, :func:`score_notes`, :func:`length_note`)
    say where a figure means little; the caller shows them.

    Raises TroupeError for a missing path, a generated path that is neither a folder nor a ``.npz``
    file, a folder with no ``.npz`` files that is not a dataset, or a reference that is not a
    dataset in the AIOZ-GDance layout.
    """
    gen_path, ref_path = Path(generated), Path(reference)
    for label, path in (("generated dances", gen_path), ("reference dataset", ref_path)):
        if not path.exists():
            raise TroupeError(f"{label} {path} not found")
    if not (gen_path.is_dir() or gen_path.suffix.lower() == ".npz"):
        raise TroupeError(f"generated dances {gen_path} is neither a folder nor a choreography .npz file")
    if not ref_path.is_dir():
        raise TroupeError(f"reference dataset {ref_path} is not a folder")
    if not is_dataset(ref_path):
        raise TroupeError(f"reference {ref_path} has no motions_smpl folder; give a dataset in the AIOZ-GDance layout")
    notes: list[str] = []
    if is_dataset(gen_path):
        gen_groups: Iterable[Group] = dataset_groups(gen_path, generated_split, progress)
        total, gen_desc = len(gen_groups), f"generated ({generated_split} split)"
    else:
        files = sorted(gen_path.glob("*.npz")) if gen_path.is_dir() else [gen_path]
        if not files:
            raise TroupeError(f"no choreography .npz files in {gen_path} (and it is not a dataset folder)")
        gen_groups, total, gen_desc = choreography_groups(files, ref_path, notes), len(files), "generated"

    ref_feats = set_features(dataset_groups(ref_path, split, progress), published_bug=published_bug, scores=False,
                             desc=f"reference ({split} split)", progress=progress)
    gen_feats = set_features(gen_groups, total, published_bug, desc=gen_desc, progress=progress)
    metrics = compare(gen_feats, ref_feats)
    notes += sample_notes(gen_desc.replace("generated", "generated set", 1), gen_feats)
    notes += sample_notes(f"reference ({split} split)", ref_feats, generated=False)
    notes += score_notes("generated set", gen_feats)
    notes += [n for n in (length_note(gen_feats, ref_feats),) if n]

    floor_metrics = None
    if floor and split == "train":
        notes.append("floor skipped: the reference split is the train split itself")
    elif floor:
        try:
            train = dataset_groups(ref_path, "train", progress)
        except TroupeError as exc:
            notes.append(f"floor skipped: {exc}")
        else:
            floor_feats = set_features(train, published_bug=published_bug, desc="floor (train split)",
                                       progress=progress)
            floor_metrics = compare(floor_feats, ref_feats)
            notes += [f"floor: {n}" for n in sample_notes("train split", floor_feats)]
    info = {
        "troupe_version": __version__, "published_bug": published_bug, "fps": ref_feats.fps,
        "generated": {"path": str(gen_path), "split": generated_split if is_dataset(gen_path) else None,
                      "groups": gen_feats.groups, "dancers": gen_feats.dancers, "frames": gen_feats.frames},
        "reference": {"path": str(ref_path), "split": split, "groups": ref_feats.groups,
                      "dancers": ref_feats.dancers, "frames": ref_feats.frames},
        "floor": None if floor_metrics is None else {"generated": "reference train split", "against": f"{split} split"},
    }
    return Evaluation(metrics, floor_metrics, info, notes)


def _fmt(value: float) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    if abs(value) >= 1000:
        return f"{value:.0f}"
    return f"{value:.2f}" if abs(value) >= 1 else f"{value:.3f}"


def format_table(result: Evaluation) -> str:
    """The metrics as a text table in the layout of the paper's Table 1, with a legend."""
    rows = [("generated", result.metrics)]
    if result.floor is not None:
        rows.append((f"floor (train vs {result.info['reference']['split']})", result.floor))
    label_w = max(len(r[0]) for r in rows) + 2
    arrow = {"low": "(lower)", "high": "(higher)", "real": "(~real)"}
    lines = ["".ljust(label_w) + "".join(f"{h:>9}" for _, h, _ in COLUMNS)]
    lines += [label.ljust(label_w) + "".join(f"{_fmt(m[k]):>9}" for k, _, _ in COLUMNS) for label, m in rows]
    lines.append("better: " + ", ".join(f"{h} {arrow[b]}" for _, h, b in COLUMNS))
    lines.append("Div_k = GenDiv; MMC = GCD's beat alignment, BAS = Bailando's (FACT's is bas_fact in the JSON); "
                 "GMC in [-100, 100], 100 = identical dancers")
    if result.info.get("published_bug"):
        lines.append("computed with --published-bug: kinetic features with the AIST++ acceleration bug, "
                     "geometric features with its 1/120 s frame time")
    return "\n".join(lines)


def to_json(result: Evaluation) -> dict:
    """The result as JSON-ready data (NaN written as null)."""
    def clean(d):
        return None if d is None else {k: (v if math.isfinite(v) else None) for k, v in d.items()}
    return {**result.info, "metrics": clean(result.metrics), "floor_metrics": clean(result.floor),
            "notes": result.notes}

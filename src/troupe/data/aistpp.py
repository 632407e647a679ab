"""Reading AIST++ (single dancers) and AIST-M (a leader and a partner as a group of two).

AIST++ layout (as the AIST++ download and its API lay it out)::

    ROOT/motions/<seq>.pkl           smpl_poses (t, 72) axis-angle (or (t, 24, 3)),
                                     smpl_trans (t, 3) and smpl_scaling (1,): the translation
                                     divided by the scaling is in metres; 60 fps
    ROOT/wavs/<music>.wav            (or ROOT/music/; .wav / .mp3 / .ogg / .flac) named by the
                                     music id inside the sequence name:
                                     gBR_sBM_cAll_d04_mBR0_ch01 -> mBR0
    ROOT/splits/crossmodal_{train,val,test}.txt   the official splits, one name a line
    ROOT/ignore_list.txt             (or ROOT/splits/ignore_list.txt) sequences to leave out

Splits: ``train`` / ``val`` / ``test`` read ``splits/crossmodal_<split>.txt``; any other
name ``X`` reads ``splits/X.txt`` (e.g. ``pose_train``); without a ``splits/`` file
``<split>_split_sequence_names.txt`` in ROOT is read; ``all`` is every motion file.
Sequences on the ignore list are skipped (counted in the log).

AIST-M (partner dancing) is defined here as AIST++ motions plus a pair list
``ROOT/aistm_<split>_pairs.txt``: one pair a line, ``LEADER_SEQ PARTNER_SEQ``
(whitespace-separated, ``#`` starts a comment). A pair is one group of two, the leader
first, named ``LEADER+PARTNER``; both must dance to the same music id. Positions are
kept as recorded; the pair is cropped to the shorter of the two.

Motion is resampled from 60 fps to the model's rate (rotations by slerp, translation
linearly), and each dancer is put on the floor (the lowest foot joint at y = 0 in all
but a few frames, see :func:`troupe.data.gdance.floor_offset`). ``smpl_trans`` is
SMPL's translation, which differs from the pelvis position by the model's rest pelvis
(a constant under 2 cm in x and z); grounding removes its y part, the rest is ignored
as in EDGE.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from troupe import skeleton
from troupe.constants import FPS
from troupe.data import gdance, safe_pickle
from troupe.data.gdance import GroupSequence
from troupe.errors import TroupeError
from troupe.music import feature_cache

#: Frame rate of AIST++ motion files.
AIST_FPS = 60
#: Folders searched, in order, for the music files.
MUSIC_FOLDERS: tuple[str, ...] = ("wavs", "music")
#: The official split files for train / val / test.
OFFICIAL_SPLITS = {"train": "crossmodal_train", "val": "crossmodal_val", "test": "crossmodal_test"}

_MUSIC_ID = re.compile(r"^m[A-Za-z]+\d+$")


def music_id(name: str) -> str:
    """The music id inside an AIST++ sequence name (``gBR_sBM_cAll_d04_mBR0_ch01`` -> ``mBR0``)."""
    for part in name.split("_"):
        if _MUSIC_ID.match(part):
            return part
    raise TroupeError(f"{name}: no music id (like mBR0) in the sequence name; is it an AIST++ sequence?")


def read_aist_motion(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read one AIST++ motion pickle -> (smpl_poses (t, 72), root_trans (t, 3) metres) at 60 fps.

    Raises TroupeError naming the file for missing keys, wrong shapes, a scaling that is
    not a positive number, or NaN / inf values.
    """
    path = Path(path)
    data = safe_pickle.load(path)
    if not isinstance(data, dict):
        raise TroupeError(f"{path}: expected a dict with smpl_poses, smpl_trans and smpl_scaling")
    missing = [k for k in ("smpl_poses", "smpl_trans", "smpl_scaling") if k not in data]
    if missing:
        raise TroupeError(f"{path}: missing {', '.join(missing)}")
    try:
        poses = np.asarray(data["smpl_poses"], dtype=np.float64)
        trans = np.asarray(data["smpl_trans"], dtype=np.float64)
        scaling = np.asarray(data["smpl_scaling"], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise TroupeError(f"{path}: smpl_poses / smpl_trans / smpl_scaling are not numeric arrays") from None
    if poses.ndim == 3 and poses.shape[1:] == (skeleton.NUM_JOINTS, 3):
        poses = poses.reshape(len(poses), -1)
    if poses.ndim != 2 or poses.shape[1] != 72 or poses.shape[0] < 1:
        raise TroupeError(f"{path}: smpl_poses must be (frames, 72), got {poses.shape}")
    if trans.shape != (poses.shape[0], 3):
        raise TroupeError(f"{path}: smpl_trans must be {(poses.shape[0], 3)}, got {trans.shape}")
    if scaling.shape != (1,) or not np.isfinite(scaling[0]) or scaling[0] <= 0:
        raise TroupeError(f"{path}: smpl_scaling must be one positive number, got {scaling}")
    with np.errstate(over="ignore"):
        poses, trans = poses.astype(np.float32), (trans / scaling[0]).astype(np.float32)
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise TroupeError(f"{path}: contains NaN or inf values (or numbers too large for metres)")
    return poses, trans


def find_aist_music(root: Path, name: str) -> Path:
    """The audio file of AIST++ sequence ``name``: ``<music id>.*`` in wavs/ or music/."""
    mid = music_id(name)
    for folder in MUSIC_FOLDERS:
        path = gdance.find_audio(root / folder, mid)
        if path is not None:
            return path
    raise TroupeError(f"no music {mid} for {name} in {' or '.join(str(root / f) for f in MUSIC_FOLDERS)} "
                      f"(looked for {', '.join(gdance.MUSIC_SUFFIXES)})")


def ignore_list(root: Path) -> set[str]:
    """Names in ROOT/ignore_list.txt or ROOT/splits/ignore_list.txt (empty when neither exists)."""
    for path in (root / "ignore_list.txt", root / "splits" / "ignore_list.txt"):
        if path.is_file():
            return set(gdance.read_name_list(path))
    return set()


def split_names(root: str | Path, split: str) -> list[str]:
    """Sequence names of ``split`` of an AIST++ folder (see the module docstring for the rules),
    the ignore list not yet applied."""
    root = Path(root)
    if not (root / "motions").is_dir():
        raise TroupeError(f"{root} has no motions folder; is it an AIST++ folder?")
    if split == "all":
        return sorted(p.stem for p in (root / "motions").glob("*.pkl"))
    candidates = [root / "splits" / f"{OFFICIAL_SPLITS.get(split, split)}.txt",
                  root / f"{split}_split_sequence_names.txt"]
    for path in candidates:
        if path.is_file():
            return gdance.read_name_list(path)
    raise TroupeError(f"no split file for {split!r} in {root}: looked for {', '.join(str(c) for c in candidates)}; "
                      "use split 'all' to read every motion")


def load_aist_dancer(root: Path, name: str, fps: int = FPS) -> tuple[np.ndarray, np.ndarray]:
    """One AIST++ dancer at ``fps``, grounded: (smpl_poses (t, 72), root_trans (t, 3))."""
    poses, trans = read_aist_motion(root / "motions" / f"{name}.pkl")
    poses, trans = gdance.resample_motion(poses, trans, AIST_FPS, fps)
    return poses, gdance.grounded(poses, trans)


def _skip_ignored(names: list[str], ignored: set[str], where: str) -> list[str]:
    kept = [n for n in names if not set(n.split("+")) & ignored]
    if len(kept) < len(names):
        gdance.log.info("%s: skipped %d sequences on the ignore list", where, len(names) - len(kept))
    return kept


def load_aistpp_split(root: str | Path, split: str, fps: int = FPS, min_frames: int = 1, skip_broken: bool = False,
                      progress: bool = True, cache: Path | None = None,
                      workers: int | None = None) -> list[GroupSequence]:
    """Every sequence of an AIST++ split as a group of one dancer (see :func:`gdance.load_split`
    for the other arguments)."""
    root = Path(root)
    where = f"the {split} split of {root}"
    names = _skip_ignored(split_names(root, split), ignore_list(root), where)
    _precompute(root, names, fps, cache, workers, progress)

    def load_one(name: str) -> GroupSequence:
        poses, trans = load_aist_dancer(root, name, fps)
        return gdance.make_sequence(name, poses[None], trans[None], find_aist_music(root, name), fps, cache)

    return gdance.collect_sequences(names, load_one, where, min_frames, skip_broken, progress)


def read_pairs(path: Path) -> list[tuple[str, str]]:
    """(leader, partner) names of an AIST-M pair list; TroupeError naming the line for a bad one."""
    if not path.is_file():
        raise TroupeError(f"{path} not found; an AIST-M folder needs a pair list aistm_<split>_pairs.txt")
    pairs = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        fields = [f[:-4] if f.endswith(".pkl") else f for f in line.split("#", 1)[0].split()]
        if not fields:
            continue
        if len(fields) != 2:
            raise TroupeError(f"{path}:{number}: expected 'LEADER_SEQ PARTNER_SEQ', got {line.strip()!r}")
        if music_id(fields[0]) != music_id(fields[1]):
            raise TroupeError(f"{path}:{number}: {fields[0]} and {fields[1]} dance to different music")
        pairs.append((fields[0], fields[1]))
    return pairs


def load_aistm_split(root: str | Path, split: str, fps: int = FPS, min_frames: int = 1, skip_broken: bool = False,
                     progress: bool = True, cache: Path | None = None,
                     workers: int | None = None) -> list[GroupSequence]:
    """Every pair of ``aistm_<split>_pairs.txt`` as a group of two (leader first)."""
    root = Path(root)
    where = f"the {split} split of {root}"
    pairs = {f"{a}+{b}": (a, b) for a, b in read_pairs(root / f"aistm_{split}_pairs.txt")}
    names = _skip_ignored(list(pairs), ignore_list(root), where)
    _precompute(root, [pairs[n][0] for n in names], fps, cache, workers, progress)

    def load_one(name: str) -> GroupSequence:
        dancers = [load_aist_dancer(root, member, fps) for member in pairs[name]]
        frames = min(p.shape[0] for p, _ in dancers)
        poses = np.stack([p[:frames] for p, _ in dancers])
        trans = np.stack([t[:frames] for _, t in dancers])
        return gdance.make_sequence(name, poses, trans, find_aist_music(root, pairs[name][0]), fps, cache)

    return gdance.collect_sequences(names, load_one, where, min_frames, skip_broken, progress)


def _precompute(root: Path, names: list[str], fps: int, cache: Path | None, workers: int | None,
                progress: bool) -> None:
    """Cache the features of every music file the sequences use (each file once)."""
    paths = []
    for name in names:
        try:
            paths.append(find_aist_music(root, name))
        except TroupeError:
            pass  # reported when the sequence itself is loaded
    feature_cache.precompute_music_features(paths, fps=fps, cache=cache, workers=workers, progress=progress)

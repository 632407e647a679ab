"""The motion database of the ``match`` engine: real dance clips, indexed for the search.

A database is the training split of a dataset (any layout ``troupe.data`` reads: ``troupe data synth`` or
``troupe data build`` output, so a user's BVH mocap too), one or more dancers per group, each dancer one
*clip*. Every :data:`STRIDE`-th frame of a clip is an *entry* the search can jump to, described by:

- ``pose``: where the key joints (:data:`KEY_JOINTS`) are and how fast they move, pelvis-relative and
  heading-free (turned so the dancer faces +z), in metres and m/s;
- ``heading``: the way the dancer faces (sin, cos of the yaw), so the dances keep their data's facing;
- ``phase``: the PDVAE encoder's phase features (A sin 2 pi (F t - S), A cos ...) of the clip's window
  around the entry, at the frames :data:`LOOKAHEAD` ahead;
- ``music``: the music under the clip (:func:`music_keys`) at the frames :data:`MUSIC_AHEAD` ahead;
- ``travel``: where the clip's root goes over the frames :data:`TRAVEL_AHEAD` ahead (m, in the entry's
  heading frame), so a dancer can be steered back toward its place by the clips it picks, not dragged.

On disk a database is one ``.npz`` read with ``allow_pickle=False`` (nothing in it can run): motion in
float16 axis-angle, music keys, the encoder's posterior phase parameters per window, and a fingerprint of
the checkpoint whose encoder made them. :func:`load_database` checks every array's name, type, shape and
range before use, so a truncated, foreign or hostile file is a one-line :class:`~troupe.errors.TroupeError`.
Legend: ``F`` frames of all clips, ``C`` clips, ``W`` encoder windows, ``E`` entries, ``d`` phase channels.
"""

from __future__ import annotations

import hashlib
import logging
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from troupe import __version__, skeleton
from troupe.errors import TroupeError
from troupe.fileio import atomic_path
from troupe.generate.options import check_database
from troupe.generate.windows import window_starts
from troupe.model.pdvae import PDVAE, canonicalize
from troupe.music.audio import FEATURE_SLICES

log = logging.getLogger(__name__)

#: What the file says it is, and the layout version this troupe reads.
FORMAT = "troupe-motion-db"
VERSION = 1
#: An entry every this many frames of a clip (0.1 s at 30 fps).
STRIDE = 3
#: Frames ahead of an entry at which its phase features are read.
LOOKAHEAD = (0, 10, 20)
#: Frames ahead of an entry at which its music keys are read.
MUSIC_AHEAD = (0, 5, 10, 15, 20)
#: Frames ahead of an entry at which its root's travel is read (the future trajectory of motion matching).
TRAVEL_AHEAD = (10, 20, 30)
#: Frames a clip must go on after an entry for the entry to be searchable (the engine's longest step).
MIN_PLAY = 30
#: Joints whose pelvis-relative position and velocity describe a pose for the search.
KEY_JOINTS: tuple[int, ...] = tuple(skeleton.JOINT_INDEX[n] for n in (
    "pelvis", "l_knee", "r_knee", "l_ankle", "r_ankle", "l_foot", "r_foot", "head", "l_wrist", "r_wrist",
    "l_elbow", "r_elbow"))
#: A foot joint slower than this (m/s) where the data labels it in contact is planted (:func:`planted`).
PLANTED_SPEED = 0.15
#: Seconds over which :func:`music_keys` averages the onset strength into the music's energy.
ENERGY_WINDOW_S = 2.0
#: The shipped database (built from the shipped model's training data; checkpoints/README.md).
SHIPPED_NAME = "troupe-synth-motion.npz"

_KEYS = {  # name -> (dtype kind, ndim)
    "format": ("U", 0), "version": ("i", 0), "troupe_version": ("U", 0), "fingerprint": ("U", 0),
    "checkpoint": ("U", 0), "source": ("U", 0), "fps": ("i", 0), "window": ("i", 0),
    "poses": ("f", 2), "root": ("f", 2), "contacts": ("u", 2), "music": ("f", 2), "clip_start": ("i", 1),
    "clip_names": ("U", 1), "win_clip": ("i", 1), "win_start": ("i", 1), "win_params": ("f", 3),
}


def shipped_database() -> Path:
    """Path of the database that ships with troupe (beside the shipped checkpoint)."""
    from troupe.train.checkpoint import shipped_checkpoint

    path = shipped_checkpoint().parent / SHIPPED_NAME
    if not path.is_file():
        raise TroupeError(f"no shipped motion database at {path}; build one with troupe data index DATASET "
                          "--out DB.npz and pass --database DB.npz")
    return path


def model_fingerprint(model: PDVAE) -> str:
    """A short sha256 of the model's config and weights as loaded (fp32): a database is only valid for the
    encoder and prior that made it."""
    h = hashlib.sha256(repr(sorted(vars(model.cfg).items())).encode())
    for name, value in sorted(model.state_dict().items()):
        h.update(name.encode())
        h.update(np.ascontiguousarray(value.detach().float().numpy()).tobytes())
    return h.hexdigest()[:16]


# ----------------------------------------------------------------------------- music keys
def beat_phase(beats: np.ndarray, frames: int, fps: int) -> tuple[np.ndarray, np.ndarray]:
    """Where each frame sits between the beats: phase (frames,) in [0, 1) cycles (0 on a beat) and the local
    beat interval (frames,) in frames. ``beats``: increasing beat positions in frames (fractions allowed).
    Before the first and after the last beat the grid goes on at the nearest interval; with fewer than two
    beats, a 0.5-s grid from the beat (or frame 0)."""
    beats = np.asarray(beats, np.float64)
    t = np.arange(frames, dtype=np.float64)
    if len(beats) < 2:
        period = fps / 2.0
        origin = beats[0] if len(beats) else 0.0
        return np.mod((t - origin) / period, 1.0), np.full(frames, period)
    k = np.clip(np.searchsorted(beats, t, side="right") - 1, 0, len(beats) - 2)
    period = beats[k + 1] - beats[k]
    phase = (t - beats[k]) / period
    return np.mod(phase, 1.0), period


def music_keys(features: np.ndarray, beats: np.ndarray, fps: int) -> np.ndarray:
    """Per-frame music keys (T, 4) float32: beat phase (cycles), log2 of the beat interval in seconds,
    onset strength and energy (onset strength averaged over :data:`ENERGY_WINDOW_S`), both divided by the
    track's mean onset strength. ``features``: (T, FEATURE_DIM) of troupe.music.audio; ``beats`` in frames."""
    from scipy.ndimage import gaussian_filter1d, uniform_filter1d

    onset = np.asarray(features[:, FEATURE_SLICES["onset_envelope"].start], np.float64)
    scale = max(onset.mean(), 1e-6)
    phase, period = beat_phase(beats, len(onset), fps)
    sharp = gaussian_filter1d(onset, 1.0, mode="nearest") / scale
    energy = uniform_filter1d(onset, max(1, int(ENERGY_WINDOW_S * fps)), mode="nearest") / scale
    return np.stack((phase, np.log2(period / fps), sharp, energy), axis=-1).astype(np.float32)


def ahead(frames: np.ndarray, last: np.ndarray | int, offsets: tuple[int, ...]) -> np.ndarray:
    """Frame indices (m, len(offsets)): each of ``frames`` (m,) plus each offset, at most ``last`` (m,) or ()."""
    return np.minimum(np.asarray(frames)[:, None] + np.asarray(offsets)[None], np.asarray(last).reshape(-1, 1))


def music_vectors(k: np.ndarray) -> np.ndarray:
    """Search features (m, 3 len(MUSIC_AHEAD) + 2) of music keys (m, len(MUSIC_AHEAD), 4) (:func:`music_keys`
    at a frame and :data:`MUSIC_AHEAD` after it, :func:`ahead`): the beat phase as (sin, cos) at each, the
    log beat interval and energy at the first, the onset strength at each."""
    ang = 2 * np.pi * k[..., 0]
    return np.concatenate((np.sin(ang), np.cos(ang), k[:, 0, 1:2], k[:, 0, 3:4], k[..., 2]), axis=-1)


# ----------------------------------------------------------------------------- phase features
def window_index(starts: np.ndarray, window: int, frames: np.ndarray) -> np.ndarray:
    """For each of ``frames`` (m,), the window of ``starts`` (ascending) whose centre is nearest the middle of
    the frame's look-ahead: the window whose phase curve describes the coming frames best."""
    centres = np.asarray(starts, np.float64) + window / 2
    mid = np.asarray(frames, np.float64) + (LOOKAHEAD[0] + LOOKAHEAD[-1]) / 2
    return np.abs(mid[:, None] - centres[None]).argmin(axis=1)


def phase_vectors(amp: np.ndarray, freq: np.ndarray, shift: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Phase features (m, 2 d len(LOOKAHEAD)) of phase parameters (m, d) at window-local frames ``local``
    (m,) and :data:`LOOKAHEAD` after: A sin 2 pi (F t - S) and A cos of it."""
    t = np.asarray(local, np.float64)[:, None, None] + np.asarray(LOOKAHEAD, np.float64)[None, :, None]
    ang = 2 * np.pi * (freq[:, None, :] * t - shift[:, None, :])
    a = amp[:, None, :]
    return np.concatenate(((a * np.sin(ang)).reshape(len(t), -1), (a * np.cos(ang)).reshape(len(t), -1)), axis=-1)


# ----------------------------------------------------------------------------- pose features
def sixd_of(poses: np.ndarray) -> np.ndarray:
    """Axis-angle rotations (..., 3 j) -> 6D (..., 6 j) float32."""
    aa = torch.from_numpy(np.ascontiguousarray(poses, np.float32))
    return skeleton.axis_angle_to_6d(aa.reshape(*aa.shape[:-1], -1, 3)).flatten(-2).numpy()


def heading_of(rot6d_root: torch.Tensor) -> torch.Tensor:
    """Yaw (...,) radians of root rotations in 6D (..., 6): the body's +z axis on the floor (0 facing +z)."""
    z = skeleton.sixd_to_matrix(rot6d_root)[..., :, 2]
    return torch.atan2(z[..., 0], z[..., 2])


def turn_floor(d: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Floor vectors (m, ..., 2) (x, z) turned about +y by ``yaw`` (m,) radians (+z toward +x)."""
    c = np.cos(yaw).reshape(-1, *([1] * (d.ndim - 2)))
    s = np.sin(yaw).reshape(-1, *([1] * (d.ndim - 2)))
    return np.stack((c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]), axis=-1)


def local_travel(root: np.ndarray, entries: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """The root's floor displacement (m, 2 len(TRAVEL_AHEAD)) m from each of ``entries`` (m,) to
    :data:`TRAVEL_AHEAD` frames later, turned by -``yaw`` (m,) into the entry's heading frame."""
    later = root[entries[:, None] + np.asarray(TRAVEL_AHEAD)[None]][..., [0, 2]] - root[entries][:, None, [0, 2]]
    return turn_floor(later, -yaw).reshape(len(entries), -1).astype(np.float32)


def pose_vectors(rot6d: np.ndarray, root: np.ndarray, fps: int) -> tuple[np.ndarray, np.ndarray]:
    """Search features of pairs of frames: ``rot6d`` (m, 2, 144) and ``root`` (m, 2, 3), the frame before and
    the frame itself. Returns pose (m, 6 len(KEY_JOINTS) + 2): the key joints of the second frame relative to
    the pelvis' floor point, turned to face +z, then their velocities (m/s) in the same frame, then the root's
    floor velocity (m/s) in that frame; and the
    heading (m, 2): sin and cos of the second frame's yaw."""
    d6 = torch.from_numpy(np.ascontiguousarray(rot6d, np.float32)).reshape(len(rot6d), 2, skeleton.NUM_JOINTS, 6)
    tr = torch.from_numpy(np.ascontiguousarray(root, np.float32))
    joints = skeleton.forward_kinematics(skeleton.sixd_to_matrix(d6), tr)[:, :, list(KEY_JOINTS)]  # (m, 2, k, 3)
    yaw = heading_of(d6[:, 1, 0])
    c, s = torch.cos(yaw)[:, None, None], torch.sin(yaw)[:, None, None]
    floor = tr[:, 1].clone()
    floor[:, 1] = 0.0
    rel = joints - floor[:, None, None, :]
    x, z = rel[..., 0], rel[..., 2]
    local = torch.stack((c * x - s * z, rel[..., 1], s * x + c * z), dim=-1)  # turned by -yaw: facing +z
    vel = (local[:, 1] - local[:, 0]) * fps
    step = (tr[:, 1] - tr[:, 0])[:, [0, 2]] * fps  # the root's travel, m/s, turned the same way
    cy, sy = c[:, 0], s[:, 0]
    travel = torch.cat((cy * step[:, :1] - sy * step[:, 1:], sy * step[:, :1] + cy * step[:, 1:]), -1)
    pose = torch.cat((local[:, 1].flatten(1), vel.flatten(1), travel), dim=1)
    return pose.numpy(), torch.stack((torch.sin(yaw), torch.cos(yaw)), dim=-1).numpy()


# ----------------------------------------------------------------------------- the database
@dataclass(frozen=True, eq=False)
class MotionDatabase:
    """A loaded, checked database with its search features.

    Attributes:
        poses: (F, 72) float32 local joint rotations (axis-angle, radians) of every clip frame, clips one after
            another (:func:`sixd_of` gives their 6D).
        root: (F, 3) float32 pelvis world position, m, as in the data.
        contacts: (F, 4) float32 foot-contact labels (order of troupe.skeleton.FOOT_JOINTS).
        heading: (F,) float32 yaw of each frame, radians.
        clip_start: (C + 1,) int64 first frame of each clip, and F.
        clip_of: (F,) int64 the clip of each frame.
        entries: (E,) int64 the frames the search may jump to.
        entry_of: (F,) int64 each frame's entry index, -1 where it is none.
        blocks: name -> (E, k) float32 search features of the entries (``pose``, ``heading``, ``phase``,
            ``music``), standardised by :attr:`scales`.
        scales: name -> (k,) float32 the standard deviations the blocks were divided by.
        fps, window: frame rate and the encoder window the phase features come from.
        names: (C,) the source group and dancer of each clip; source: what it was built from.
    """

    poses: np.ndarray
    root: np.ndarray
    contacts: np.ndarray
    heading: np.ndarray
    clip_start: np.ndarray
    clip_of: np.ndarray
    entries: np.ndarray
    entry_of: np.ndarray
    blocks: dict
    scales: dict
    fps: int
    window: int
    names: np.ndarray
    source: str
    fingerprint: str

    @property
    def num_clips(self) -> int:
        return len(self.clip_start) - 1

    def standardise(self, name: str, x: np.ndarray) -> np.ndarray:
        """A query block (m, k) in the units of :attr:`blocks` ``[name]``."""
        return (np.asarray(x, np.float32) / self.scales[name]).astype(np.float32)


def planted(frames: torch.Tensor, layout) -> np.ndarray:
    """Planted-foot labels (t, 4) bool of one dancer's packed frames (t, D) (troupe.motion layout): the
    layout's contact labels where the foot joint also moves slower than :data:`PLANTED_SPEED` m/s, so foot
    locking holds the feet the data plants and leaves the feet it slides or swivels on."""
    sl = layout.slices
    vel = frames[:, sl["velocities"]].reshape(len(frames), skeleton.NUM_JOINTS, 3)[:, list(skeleton.FOOT_JOINTS)]
    root_v = torch.zeros(len(frames), 3)
    root_v[1:] = (frames[1:, sl["root_trans"]] - frames[:-1, sl["root_trans"]]) * layout.fps
    root_v[:, 1] = 0.0  # the layout's positions are relative to the pelvis' floor point: add its travel back
    speed = (vel + root_v[:, None]).norm(dim=-1)
    return ((frames[:, sl["contacts"]] > 0.5) & (speed < PLANTED_SPEED)).numpy()


def _clip_dancers(n: int, group_index: int, per_group: int) -> list[int]:
    """Which dancers of a group of ``n`` become clips: ``per_group`` of them, spread over the group and
    rotated from group to group so every place in a formation is represented."""
    per_group = min(per_group, n)
    return sorted({(group_index + (i * n) // per_group) % n for i in range(per_group)})


@torch.no_grad()
def build_database(sequences, model: PDVAE, out: str | Path, *, per_group: int = 1, source: str = "",
                   checkpoint: str = "", overwrite: bool = False, progress: bool = True) -> Path:
    """Index ``sequences`` (troupe.data GroupSequence, at the model's frame rate) into a database file.

    Each group gives ``per_group`` dancers as clips (:func:`_clip_dancers`); each clip is encoded window by
    window (:func:`troupe.generate.windows.window_starts`, hop half a window) by the model's encoder, and
    its posterior means are kept. Groups shorter than the model's window are skipped. Written atomically.
    """
    w, fps = model.cfg.window, model.cfg.fps
    poses, roots, contacts, music, names, starts = [], [], [], [], [], [0]
    win_clip, win_start, win_params = [], [], []
    used = [s for s in sequences if s.num_frames >= w]
    if not used:
        raise TroupeError(f"no group of {source or 'the dataset'} is as long as the model's window "
                          f"({w} frames, {w / fps:g} s)")
    for gi, seq in enumerate(tqdm(used, desc="indexing", unit="group", disable=not progress)):
        if seq.fps != fps:
            raise TroupeError(f"{seq.name} is at {seq.fps} fps but the model at {fps}")
        keys = music_keys(seq.music.features, seq.music.beat_positions, fps)
        pick = _clip_dancers(seq.num_dancers, gi, per_group)
        p = torch.from_numpy(np.ascontiguousarray(seq.smpl_poses[pick], np.float32))
        r = torch.from_numpy(np.ascontiguousarray(seq.root_trans[pick], np.float32))
        feats = torch.from_numpy(np.ascontiguousarray(seq.music.features, np.float32))
        packed = model.layout.pack(p, r)  # (m, t, D)
        for s in window_starts(seq.num_frames, w):
            target = model.motion_norm.normalize(canonicalize(packed[:, s:s + w], model.layout))
            z = model.encoder(target[None], model.embed_music(feats[None, s:s + w])).sample(scale=0.0).index(0)
            for k in range(len(pick)):
                win_clip.append(len(names) + k)
                win_start.append(s)
                win_params.append(torch.stack((z.amp[k], z.freq[k], z.offset[k], z.shift[k])).numpy())
        for k, d in enumerate(pick):
            poses.append(seq.smpl_poses[d].astype(np.float16))
            roots.append(seq.root_trans[d].astype(np.float32))
            contacts.append(planted(packed[k], model.layout).astype(np.uint8))
            music.append(keys.astype(np.float16))
            names.append(f"{seq.name}#{d}")
            starts.append(starts[-1] + seq.num_frames)
    arrays = dict(
        format=np.array(FORMAT), version=np.array(VERSION), troupe_version=np.array(__version__),
        fingerprint=np.array(model_fingerprint(model)), checkpoint=np.array(checkpoint), source=np.array(source),
        fps=np.array(fps), window=np.array(w), poses=np.concatenate(poses), root=np.concatenate(roots),
        contacts=np.concatenate(contacts), music=np.concatenate(music), clip_start=np.asarray(starts, np.int64),
        clip_names=np.asarray(names), win_clip=np.asarray(win_clip, np.int64),
        win_start=np.asarray(win_start, np.int64), win_params=np.asarray(win_params, np.float32))
    with atomic_path(out, overwrite=overwrite) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    return Path(out)


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of a database file, each checked for its kind and rank; one-line errors otherwise."""
    check_database(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            missing = sorted(set(_KEYS) - set(f.files))
            if missing:
                raise TroupeError(f"{path} is not a troupe motion database (it lacks {', '.join(missing[:3])})")
            arrays = {k: f[k] for k in _KEYS}
    except TroupeError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        what = "holds Python objects, which troupe never loads" if "pickle" in str(exc) else "does not read"
        raise TroupeError(f"{path} is not a usable troupe motion database: it {what} "
                          f"({type(exc).__name__})") from None
    for k, (kind, ndim) in _KEYS.items():
        a = arrays[k]
        if a.dtype.kind not in (kind, "u" if kind == "i" else kind) or a.ndim != ndim:
            raise TroupeError(f"{path} is a damaged troupe motion database: {k} is {a.dtype} with {a.ndim} axes")
    return arrays


def _check_layout(a: dict[str, np.ndarray], path: Path, model: PDVAE) -> None:
    """Raise TroupeError unless the arrays fit together and fit ``model``."""
    if str(a["format"]) != FORMAT:
        raise TroupeError(f"{path} is not a troupe motion database (it says {str(a['format'])[:40]!r})")
    if int(a["version"]) != VERSION:
        raise TroupeError(f"{path} is a motion database of layout {int(a['version'])}, this troupe reads "
                          f"{VERSION}; rebuild it with troupe data index")
    if str(a["fingerprint"]) != model_fingerprint(model):
        raise TroupeError(f"{path} was indexed with another checkpoint ({str(a['checkpoint']) or 'unnamed'}); its "
                          "phase features mean nothing to this model: rebuild it with troupe data index DATASET "
                          "--checkpoint CKPT, or pass the checkpoint it was built with")
    f_total, d = len(a["poses"]), model.cfg.phase_channels
    starts = a["clip_start"]
    shapes_ok = (a["poses"].shape[1:] == (3 * skeleton.NUM_JOINTS,) and a["root"].shape == (f_total, 3)
                 and a["contacts"].shape == (f_total, len(skeleton.FOOT_JOINTS)) and a["music"].shape == (f_total, 4)
                 and len(starts) >= 2 and starts[0] == 0 and starts[-1] == f_total and np.all(np.diff(starts) > 0)
                 and len(a["clip_names"]) == len(starts) - 1 and a["win_params"].shape[1:] == (4, d)
                 and len(a["win_clip"]) == len(a["win_start"]) == len(a["win_params"]) > 0
                 and int(a["fps"]) == model.cfg.fps and int(a["window"]) == model.cfg.window)
    if not shapes_ok:
        raise TroupeError(f"{path} is a damaged troupe motion database or one for another model "
                          "(its arrays do not fit together or not this model's frame rate, window and channels)")
    clips, wstart = a["win_clip"], a["win_start"]
    lengths = np.diff(starts)
    if (clips.min() < 0 or clips.max() >= len(lengths) or wstart.min() < 0
            or np.any(wstart + model.cfg.window > lengths[clips]) or np.any(lengths < model.cfg.window)):
        raise TroupeError(f"{path} is a damaged troupe motion database (its windows fall outside its clips)")
    for k in ("poses", "root", "music", "win_params"):
        if not np.all(np.isfinite(a[k])):
            raise TroupeError(f"{path} is a damaged troupe motion database ({k} holds NaN or infinity)")
    if np.abs(a["poses"]).max() > 4 * math.pi or np.abs(a["root"]).max() > 1e4:
        raise TroupeError(f"{path} is a damaged troupe motion database (its motion is out of range)")


def load_database(path: str | Path, model: PDVAE) -> MotionDatabase:
    """Read and check a database file made by :func:`build_database` for ``model``, and compute its entries'
    search features. Every problem is a one-line TroupeError; no code from the file runs."""
    path = Path(path)
    a = _read_arrays(path)
    _check_layout(a, path, model)
    fps, w = int(a["fps"]), int(a["window"])
    starts = a["clip_start"].astype(np.int64)
    total = int(starts[-1])
    clip_of = np.repeat(np.arange(len(starts) - 1), np.diff(starts))
    poses = a["poses"].astype(np.float32)
    root = a["root"].astype(np.float32)
    local = np.arange(total) - starts[clip_of]
    length = np.diff(starts)[clip_of]
    ok = (local >= 1) & (local % STRIDE == 0) & (local + MIN_PLAY < length)
    entries = np.flatnonzero(ok)
    entry_of = np.full(total, -1, np.int64)
    entry_of[entries] = np.arange(len(entries))
    pair = np.stack((entries - 1, entries), 1)
    pose, head = pose_vectors(sixd_of(poses[pair]), root[pair], fps)
    # phase: each entry's clip windows, the one centred nearest its look-ahead
    params = a["win_params"].astype(np.float64)
    phase = np.zeros((len(entries), 2 * model.cfg.phase_channels * len(LOOKAHEAD)))
    for c in np.unique(clip_of[entries]):
        mine = np.flatnonzero(clip_of[entries] == c)
        wins = np.flatnonzero(a["win_clip"] == c)
        wins = wins[np.argsort(a["win_start"][wins])]
        if not len(wins):
            raise TroupeError(f"{path} is a damaged troupe motion database (clip {c} has no encoder window)")
        frames = local[entries[mine]]
        j = wins[window_index(a["win_start"][wins], w, frames)]
        phase[mine] = phase_vectors(params[j, 0], params[j, 1], params[j, 3], frames - a["win_start"][j])
    # each entry's music look-ahead stays inside its own clip
    music = music_vectors(a["music"].astype(np.float32)[ahead(entries, starts[clip_of[entries] + 1] - 1,
                                                                MUSIC_AHEAD)])
    yaw0 = heading_of(torch.from_numpy(sixd_of(poses[entries, :3]))).numpy()
    raw = {"pose": pose, "heading": head, "phase": phase, "music": music,
           "travel": local_travel(root, entries, yaw0)}
    scales = {k: np.maximum(v.std(axis=0), 1e-3).astype(np.float32) for k, v in raw.items()}
    scales["heading"] = np.ones(2, np.float32)  # a direction: its own units
    blocks = {k: (v / scales[k]).astype(np.float32) for k, v in raw.items()}
    heading = heading_of(torch.from_numpy(sixd_of(poses[:, None, :3])[:, 0])).numpy().astype(np.float32)
    log.info("motion database %s: %d clips, %.0f s of motion, %d entries", path.name, len(starts) - 1,
             total / fps, len(entries))
    return MotionDatabase(poses=poses, root=root, contacts=a["contacts"].astype(np.float32), heading=heading,
                          clip_start=starts, clip_of=clip_of, entries=entries, entry_of=entry_of, blocks=blocks,
                          scales=scales, fps=fps, window=w, names=a["clip_names"], source=str(a["source"]),
                          fingerprint=str(a["fingerprint"]))

"""Music loading and per-frame music features at the motion frame rate.

Loading (:func:`load_audio`) reads wav, flac, ogg and mp3 through soundfile and
falls back to ``librosa.load`` (audioread) only for what soundfile cannot open.
Every problem with the file itself is raised as a one-line
:class:`~troupe.errors.TroupeError` that names the file.

Features (:func:`extract_features`) are the 35-d "EDGE baseline" set, one row
per motion frame. The audio is resampled to ``fps * HOP_LENGTH`` Hz so that one
librosa hop of :data:`HOP_LENGTH` samples is exactly one motion frame (15360 Hz
at 30 fps). The row layout lives only here, in :data:`FEATURE_LAYOUT`; use
:data:`FEATURE_SLICES` and :data:`FEATURE_DIM` instead of numbers.

Beats come from :mod:`troupe.music.beat_tracker` (a fine onset envelope, not the feature frames): the
features keep them as float seconds (:attr:`MusicFeatures.beat_times`) and mark each one's
nearest frame in the ``beats`` column (:attr:`MusicFeatures.beat_frames`).
"""

from __future__ import annotations

import contextlib
import os
import re
import types
import warnings
from dataclasses import dataclass
from pathlib import Path

import librosa
import numpy as np
import soundfile as sf

from troupe.constants import FPS, MAX_MUSIC_SECONDS, MIN_MUSIC_SECONDS, MIN_SAMPLE_RATE
from troupe.errors import TroupeError
from troupe.music import beat_tracker

#: Audio samples per motion frame; the feature sample rate is ``fps * HOP_LENGTH``.
HOP_LENGTH = 512

#: Per-frame feature row, in order: (name, width).
FEATURE_LAYOUT: tuple[tuple[str, int], ...] = (
    ("onset_envelope", 1),  # onset strength (spectral flux of the log-mel spectrogram)
    ("mfcc", 20),  # mel-frequency cepstral coefficients
    ("chroma_cens", 12),  # chroma energy normalised statistics, one per pitch class
    ("onset_peaks", 1),  # 1.0 on frames where an onset is detected, else 0.0
    ("beats", 1),  # 1.0 on the frame nearest each beat of troupe.music.beat_tracker, else 0.0
)


def _layout_slices(layout: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """Column slice of each named block in a row laid out as ``layout``."""
    slices, start = {}, 0
    for name, width in layout:
        slices[name] = slice(start, start + width)
        start += width
    return slices


#: Column slice of each block of :data:`FEATURE_LAYOUT`, e.g. ``features[:, FEATURE_SLICES["mfcc"]]``.
FEATURE_SLICES: types.MappingProxyType[str, slice] = types.MappingProxyType(_layout_slices(FEATURE_LAYOUT))

#: Width of one feature row (35).
FEATURE_DIM: int = sum(width for _, width in FEATURE_LAYOUT)

#: Peak absolute amplitude below which a file counts as silent.
SILENCE_PEAK = 1e-4

_FORMATS = "wav, mp3, ogg or flac"
_BLOCK = dict(FEATURE_LAYOUT)


@dataclass(frozen=True, eq=False)
class MusicFeatures:
    """Music features of one clip, one row per motion frame.

    Attributes:
        features: float32 (T, FEATURE_DIM); columns as in :data:`FEATURE_SLICES`.
        beat_frames: int64 (B,) increasing motion-frame indices of the beats, all in [0, T): the
            frame nearest each of ``beat_times`` (one each).
        fps: motion frames per second.
        tempo_bpm: estimated tempo in beats per minute (0.0 when no beat is found).
        duration_s: duration of the input audio in seconds.
        beat_times: float64 (B,) the beats in seconds, to a fraction of a frame; left out (None),
            ``beat_frames / fps``.
    """

    features: np.ndarray
    beat_frames: np.ndarray
    fps: int
    tempo_bpm: float
    duration_s: float
    beat_times: np.ndarray | None = None

    def __post_init__(self):
        if self.beat_times is None:
            object.__setattr__(self, "beat_times", np.asarray(self.beat_frames, dtype=np.float64) / self.fps)

    @property
    def num_frames(self) -> int:
        """Number of motion frames T (rows of ``features``)."""
        return int(self.features.shape[0])

    @property
    def beat_positions(self) -> np.ndarray:
        """The beats in frames, float64 (B,) with their fractions (``beat_times * fps``): what beat
        snapping aligns the dance to."""
        return self.beat_times * self.fps


def feature_sample_rate(fps: int = FPS) -> int:
    """Audio sample rate (Hz) at which one hop of HOP_LENGTH samples is one motion frame."""
    return fps * HOP_LENGTH


def frame_count(num_samples: int, sr: int, fps: int = FPS) -> int:
    """Motion frames T covering ``num_samples`` samples at ``sr`` Hz.

    T = round(num_samples / sr * fps), rounding halves up, in exact integer
    arithmetic (so 7.5 s at 30 fps is always 225 frames).
    """
    return (2 * num_samples * fps + sr) // (2 * sr)


def beat_frames_from_times(times_s: np.ndarray, fps: int = FPS) -> np.ndarray:
    """Convert beat times (seconds, shape (B,)) to int64 (B',) motion-frame indices.

    Each time goes to its nearest frame; negative times are dropped and frames
    hit by more than one time are kept once, so the result is increasing.
    """
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    frames = np.floor(times[times >= 0.0] * fps + 0.5).astype(np.int64)
    return np.unique(frames)


def check_audio_path(path: str | os.PathLike) -> None:
    """Raise TroupeError unless ``path`` is a readable file (cheap: no decoding), so a wrong path is
    refused before any long work."""
    p = Path(path)
    if p.is_dir():
        raise TroupeError(f"{p} is a folder; give an audio file ({_FORMATS})")
    if not p.exists():
        raise TroupeError(f"audio file {p} does not exist; check the path")
    if not os.access(p, os.R_OK):
        raise TroupeError(f"cannot read {p}: permission denied; check the file's permissions")


def load_audio(
    path: str | os.PathLike, sr: int | None = None, duration: float | None = None,
    max_seconds: float = MAX_MUSIC_SECONDS,
) -> tuple[np.ndarray, int]:
    """Read an audio file as a mono float32 waveform.

    Args:
        path: a wav, mp3, ogg or flac file (mono or multi-channel, any sample rate).
        sr: resample to this rate in Hz; None keeps the file's own rate.
        duration: keep only the first ``duration`` seconds; None keeps it all.
        max_seconds: refuse (before decoding all of it) a file longer than this when no
            ``duration`` is given, so that memory stays bounded.

    Returns:
        (wave, sr): wave is float32 (N,) in [-1, 1] (channels averaged), sr in Hz.

    Raises:
        TroupeError (one line naming the file) if the file is missing, a folder,
        not audio, corrupt or truncated, empty, silent (peak below SILENCE_PEAK),
        or holds NaN/inf samples, is sampled below MIN_SAMPLE_RATE or is longer than
        ``max_seconds``; also for a non-positive ``sr`` or ``duration``.
    """
    p = Path(path)
    if sr is not None and (int(sr) != sr or sr <= 0):
        raise TroupeError(f"{p}: sample rate must be a positive integer, got {sr}")
    if duration is not None and not duration > 0:
        raise TroupeError(f"{p}: duration must be a positive number of seconds, got {duration}")
    check_audio_path(p)
    if duration is not None and duration > max_seconds:
        raise TroupeError(f"{p}: duration {duration:g} s is over the limit of {max_seconds:g} s "
                          f"(raise it with --max-seconds)")
    with _native_stderr_silenced():
        try:
            data, native_sr = _read_soundfile(p, duration, max_seconds)
        except TroupeError:
            raise
        except Exception:
            data, native_sr = _read_librosa(p, duration, max_seconds)
    if native_sr < MIN_SAMPLE_RATE:
        raise TroupeError(f"{p} is sampled at {native_sr} Hz; music needs at least {MIN_SAMPLE_RATE} Hz")
    if duration is None and data.shape[0] > max_seconds * native_sr:
        raise TroupeError(_too_long(p, data.shape[0] / native_sr, max_seconds))
    wave = _check_samples(p, data).mean(axis=1, dtype=np.float32)
    if float(np.max(np.abs(wave))) < SILENCE_PEAK:
        raise TroupeError(f"{p} is silent (peak amplitude below {SILENCE_PEAK:g}); give a file with audible music")
    if sr is not None and sr != native_sr:
        wave = librosa.resample(wave, orig_sr=native_sr, target_sr=int(sr)).astype(np.float32, copy=False)
        native_sr = int(sr)
    return wave, native_sr


@contextlib.contextmanager
def _native_stderr_silenced():
    """Send file descriptor 2 to /dev/null for the duration.

    The MP3 decoder inside libsndfile (mpg123) prints "Note: ..." lines straight to
    the process's stderr for damaged files; troupe's own message says what is wrong.
    """
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def _too_long(p: Path, seconds: float, max_seconds: float) -> str:
    return (f"{p} lasts {seconds:.0f} s, over the limit of {max_seconds:g} s; "
            f"use part of it with --duration or raise the limit with --max-seconds")


def _read_soundfile(p: Path, duration: float | None, max_seconds: float) -> tuple[np.ndarray, int]:
    """Read ``p`` with soundfile: float32 (N, channels) samples and the rate in Hz.

    The header is checked before any sample is decoded (rate, length against
    ``max_seconds``, truncation). Raises soundfile's own errors for anything it
    cannot open or decode (the caller falls back to librosa), TroupeError otherwise.
    """
    with sf.SoundFile(p) as f:
        if f.samplerate < MIN_SAMPLE_RATE:
            raise TroupeError(f"{p} is sampled at {f.samplerate} Hz; music needs at least {MIN_SAMPLE_RATE} Hz")
        if duration is None and f.frames > max_seconds * f.samplerate:
            raise TroupeError(_too_long(p, f.frames / f.samplerate, max_seconds))
        if _wav_truncated(f.extra_info):
            raise TroupeError(f"{p} is truncated (its data ends before its header says); re-export or re-download it")
        frames = -1 if duration is None else int(round(duration * f.samplerate))
        return f.read(frames, dtype="float32", always_2d=True), int(f.samplerate)


_DATA_CHUNK = re.compile(r"^data\s*:\s*(\d+)\s*\(should be (\d+)\)", re.MULTILINE)
_UNKNOWN_SIZES = (0, 0xFFFFFFFF)  # written by streaming encoders that cannot seek back


def _wav_truncated(log: str) -> bool:
    """Whether libsndfile's header log says the data chunk is shorter than declared.

    libsndfile quietly reads what is there; its log line ``data : DECLARED
    (should be ACTUAL)`` is the only sign of a cut-off RIFF/WAV file.
    """
    match = _DATA_CHUNK.search(log)
    if match is None:
        return False
    declared, actual = int(match.group(1)), int(match.group(2))
    return declared not in _UNKNOWN_SIZES and actual < declared


def _read_librosa(p: Path, duration: float | None, max_seconds: float) -> tuple[np.ndarray, int]:
    """Read ``p`` with librosa/audioread: float32 (N, channels) samples and the rate in Hz.

    Decodes at most ``duration`` seconds, or one second past ``max_seconds`` (so the
    caller can tell a file over the limit). Raises TroupeError if decoding fails: the
    file is not audio we can decode.
    """
    cap = duration if duration is not None else max_seconds + 1.0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # librosa's "PySoundFile failed" and audioread deprecations
            wave, native_sr = librosa.load(p, sr=None, mono=False, duration=cap, dtype=np.float32)
    except Exception:
        raise TroupeError(
            f"{p} is not readable audio (corrupt, truncated or an unknown format); give a {_FORMATS} file"
        ) from None
    return np.atleast_2d(wave).T, int(native_sr)


def _check_samples(p: Path, data: np.ndarray) -> np.ndarray:
    """Return float32 (N, channels) ``data`` after checking it is non-empty and finite."""
    if data.size == 0:
        raise TroupeError(f"{p} holds no audio samples (empty or truncated); give a file with music in it")
    if not np.all(np.isfinite(data)):
        raise TroupeError(f"{p} holds NaN or infinite samples; re-export it as ordinary PCM audio")
    return data


def _check_length(seconds: float) -> None:
    """TroupeError unless ``seconds`` of music are at least MIN_MUSIC_SECONDS."""
    if seconds < MIN_MUSIC_SECONDS:
        raise TroupeError(f"the music lasts {seconds:.2f} s; give at least {MIN_MUSIC_SECONDS:g} s of music")


def check_music_file(path: str | os.PathLike, duration: float | None = None,
                     max_seconds: float = MAX_MUSIC_SECONDS) -> float:
    """Read ``path`` as :func:`music_features` will and refuse, before any long work (a model loading),
    what it would refuse: everything :func:`load_audio` does (missing, not audio, silent, too long) and
    music shorter than MIN_MUSIC_SECONDS, in the same one-line words. Decoding only (no features):
    a fraction of a second for a song. Returns the seconds of music used (the first ``duration`` s)."""
    wave, sr = load_audio(path, duration=duration, max_seconds=max_seconds)
    try:
        _check_length(wave.shape[0] / sr)
    except TroupeError as err:
        raise TroupeError(f"{Path(path)}: {err}") from None
    return wave.shape[0] / sr


def kernels_compiled() -> bool:
    """Whether librosa's numba kernels are already compiled into numba's on-disk cache (an index file
    ``*.nbi`` for librosa's sources: beside them, under ``$NUMBA_CACHE_DIR``, or in the user's numba cache
    when the package folder is read-only). False: the first feature extraction here compiles them (25-30 s)."""
    roots = [(Path(librosa.__file__).parent, "")]
    roots += [(Path(d), "librosa") for d in (os.environ.get("NUMBA_CACHE_DIR"), Path.home() / ".cache" / "numba") if d]
    for root, part in roots:
        with contextlib.suppress(OSError):
            if root.is_dir() and any(part in str(p) for p in root.rglob("*.nbi")):
                return True
    return False


def extract_features(wave: np.ndarray, sr: int, fps: int = FPS) -> MusicFeatures:
    """Compute the EDGE-baseline music features of a mono waveform, one row per motion frame.

    The wave is resampled to ``fps * HOP_LENGTH`` Hz if needed, so one hop is one
    frame. librosa's centred frames number 1 + n // HOP_LENGTH, never fewer than
    T = :func:`frame_count` (``round(duration_s * fps)``), and every block is cut
    to its first T frames. Beats are tracked on the feature-rate wave by
    :func:`troupe.music.beat_tracker.track_beats`; those whose nearest frame is in [0, T) are kept.

    Args:
        wave: float (N,) mono samples.
        sr: sample rate of ``wave`` in Hz.
        fps: motion frames per second.

    Returns:
        MusicFeatures with features float32 (T, FEATURE_DIM).

    Raises:
        TroupeError if ``wave`` is not 1-D, holds NaN/inf, lasts less than
        MIN_MUSIC_SECONDS, or ``sr``/``fps`` is not a positive integer.
    """
    y = np.asarray(wave, dtype=np.float32)
    if y.ndim != 1:
        raise TroupeError(f"audio must be one mono channel of shape (N,), got shape {y.shape}")
    for name, value in (("sample rate", sr), ("fps", fps)):
        if int(value) != value or value <= 0:
            raise TroupeError(f"{name} must be a positive integer, got {value}")
    if not np.all(np.isfinite(y)):
        raise TroupeError("audio holds NaN or infinite samples")
    num_frames = frame_count(y.shape[0], int(sr), int(fps))
    duration_s = y.shape[0] / sr
    _check_length(duration_s)

    feat_sr = feature_sample_rate(int(fps))
    if sr != feat_sr:
        y = librosa.resample(y, orig_sr=int(sr), target_sr=feat_sr)
    log_mel = librosa.power_to_db(librosa.feature.melspectrogram(y=y, sr=feat_sr, hop_length=HOP_LENGTH))
    envelope = librosa.onset.onset_strength(S=log_mel, sr=feat_sr, hop_length=HOP_LENGTH)[:num_frames]
    mfcc = librosa.feature.mfcc(S=log_mel, sr=feat_sr, n_mfcc=_BLOCK["mfcc"])[:, :num_frames]
    with warnings.catch_warnings():
        # The CQT halves the signal per octave; on clips under ~2 s its lowest octaves
        # are shorter than one FFT window and librosa warns while zero-padding them.
        warnings.filterwarnings("ignore", message=r"n_fft=\d+ is too large", category=UserWarning)
        chroma = librosa.feature.chroma_cens(y=y, sr=feat_sr, hop_length=HOP_LENGTH, n_chroma=_BLOCK["chroma_cens"])
    peaks = librosa.onset.onset_detect(onset_envelope=envelope, sr=feat_sr, hop_length=HOP_LENGTH)
    beats = beat_tracker.track_beats(y, feat_sr)
    nearest = np.floor(beats.times_s * fps + 0.5).astype(np.int64)
    beat_frames, beat_times = nearest[nearest < num_frames], beats.times_s[nearest < num_frames]

    features = np.zeros((num_frames, FEATURE_DIM), dtype=np.float32)
    features[:, FEATURE_SLICES["onset_envelope"]] = envelope[:, None]
    features[:, FEATURE_SLICES["mfcc"]] = mfcc.T
    features[:, FEATURE_SLICES["chroma_cens"]] = chroma[:, :num_frames].T
    features[peaks, FEATURE_SLICES["onset_peaks"]] = 1.0
    features[beat_frames, FEATURE_SLICES["beats"]] = 1.0
    return MusicFeatures(
        features=features,
        beat_frames=beat_frames,
        fps=int(fps),
        tempo_bpm=beats.tempo_bpm,
        duration_s=duration_s,
        beat_times=beat_times,
    )


def music_features(path: str | os.PathLike, fps: int = FPS, duration: float | None = None,
                   max_seconds: float = MAX_MUSIC_SECONDS) -> MusicFeatures:
    """Load an audio file and compute its music features (see :func:`extract_features`).

    Args:
        path: a wav, mp3, ogg or flac file.
        fps: motion frames per second.
        duration: use only the first ``duration`` seconds; None uses it all.
        max_seconds: the longest music accepted (see :func:`load_audio`).

    Returns:
        MusicFeatures with features float32 (T, FEATURE_DIM), T = round(seconds * fps).

    Raises:
        TroupeError (one line naming the file) for any problem with the file.
    """
    wave, sr = load_audio(path, duration=duration, max_seconds=max_seconds)
    try:
        return extract_features(wave, sr, fps)
    except TroupeError as err:
        raise TroupeError(f"{Path(path)}: {err}") from None

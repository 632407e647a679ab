"""The options of one generation: :class:`GenerateOptions`, what ``troupe generate``'s flags, the web
app's form and :meth:`troupe.generate.generator.DanceGenerator.generate`'s keywords all set.

Light on purpose: the command line reads :data:`ENGINES` and :data:`ENGINE_HELP` to build its parser,
so nothing here imports torch (``tests/cli/test_cli_errors.py``).

>>> from troupe.generate.options import GenerateOptions
>>> opts = GenerateOptions(seed=3, temperature=0.5)
>>> opts.replace(engine="match").engine
'match'
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from troupe.constants import (
    DECODE_BATCH,
    DEFAULT_UNISON,
    FORMATION_EVERY_S,
    MAX_DANCERS,
    MAX_MUSIC_SECONDS,
    MAX_SEED,
    MAX_TEMPERATURE,
)
from troupe.errors import TroupeError
from troupe.generate.precision import PRECISIONS

if TYPE_CHECKING:  # types only: importing them would bring torch in
    import numpy as np

    from troupe.generate.keyframes import Keyframes
    from troupe.model.phase import PhaseParams

#: Choices of ``--engine``: how each dancer's motion is made (the first is the default).
ENGINES = ("neural", "match")
#: What each engine does, in the words of ``troupe generate --help`` and the web page.
ENGINE_HELP = {
    "neural": "the PDVAE decoder",
    "match": "each dancer's motion taken from a database of real motion clips searched with the model's "
             "phase features, music and pose",
}


def _real(value) -> bool:
    """Whether ``value`` is a finite real number (Python's or numpy's)."""
    return isinstance(value, numbers.Real) and math.isfinite(value)


def check_between(flag: str, value, lo, hi, *, whole: bool = False, raise_with: str | None = None) -> None:
    """The one check and wording of a generation limit: TroupeError ``FLAG must be between LO and HI, got
    VALUE`` unless ``value`` is a finite number (a whole one with ``whole``) in [lo, hi]. ``raise_with``:
    the flag that raises ``hi``, named in the message."""
    ok = isinstance(value, numbers.Integral) if whole else _real(value)
    if not (ok and not isinstance(value, bool) and lo <= value <= hi):
        shown = (lambda v: str(v)) if whole else (lambda v: f"{v:g}")
        got = shown(value) if ok else repr(value)
        raise TroupeError(f"{flag} must be between {shown(lo)} and {shown(hi)}"
                          f"{f' (raise the limit with {raise_with})' if raise_with else ''}, got {got}")


def check_dancers(dancers, max_dancers: int = MAX_DANCERS, raise_with: str | None = "--max-dancers") -> None:
    """TroupeError (one line) unless ``dancers`` is a whole number in [1, ``max_dancers``]: what
    :meth:`~troupe.generate.generator.DanceGenerator.generate` and the commands check before the model loads.
    ``raise_with``: the flag that raises the limit (None where there is none, ``troupe demo``)."""
    check_between("--dancers", dancers, 1, max_dancers, whole=True, raise_with=raise_with)


@dataclass(frozen=True, eq=False)
class GenerateOptions:
    """Every option of a generation except the music, the number of dancers and the progress callback.

    Frozen: derive another with :meth:`replace`. Values are checked when the object is made
    (:meth:`validate`): a value out of range raises :class:`troupe.errors.TroupeError` with one line
    naming the ``troupe generate`` flag. Not comparable with ``==`` (it may hold arrays).
    """

    seed: int = 0
    """The same seed gives the same dance (prior noise, sampled start positions, the turn plan's draw); 0 to
    :data:`troupe.constants.MAX_SEED`."""
    duration: float | None = None
    """Seconds from the start of the music to dance to (None: all of it), in (0, ``max_seconds``]."""
    formation_name: str | None = None
    """A named start formation (:data:`troupe.start_positions.FORMATIONS`); None: sampled from the
    checkpoint's start-position mixture (else a grid) unless ``start`` or keyframes give the positions."""
    start: np.ndarray | None = None
    """Start positions (n, 2) [x, z] metres, one per dancer; overrides ``formation_name``."""
    batch: int = DECODE_BATCH
    """Dancers decoded at once (>= 1; bounds memory, does not change the dance)."""
    progress: bool = False
    """Show a progress bar (tqdm) over the generation windows."""
    max_dancers: int = MAX_DANCERS
    """The most dancers accepted (a limit that keeps a typo from asking for a week of compute)."""
    max_seconds: float = MAX_MUSIC_SECONDS
    """The longest music (s) accepted, as ``max_dancers``."""
    foot_lock: bool = True
    """Hold each foot while it is in contact (:mod:`troupe.generate.footlock`)."""
    keyframes: Keyframes | None = None
    """Where each dancer must be at given times (:mod:`troupe.generate.keyframes`); the first keyframe's
    positions are the start positions."""
    formations: tuple[str, ...] | None = None
    """Named formations in turn, changing every ``every`` seconds (builds the keyframes)."""
    every: float | str | None = None
    """With ``formations`` only: seconds between changes (> 0), or ``"sections"`` for the music's section
    changes; None: every :data:`troupe.constants.FORMATION_EVERY_S` seconds (:attr:`change_every`)."""
    precision: str = "auto"
    """The model's arithmetic, one of :data:`troupe.generate.precision.PRECISIONS`: "fp32", "bf16" (matrix
    products in bfloat16), or "auto": bf16 where the CPU has it natively
    (:func:`troupe.generate.precision.resolve_precision`)."""
    beat_snap: bool = True
    """Re-time each dancer so its kinematic beats land on the music's beats (:mod:`troupe.generate.beat_snap`);
    the neural engine only: the match engine's clips keep their own timing, chosen for the beat."""
    sway: bool = True
    """Add the fast part of the decoder's own root path (side steps, weight shifts) and height (bounce) to the
    global motion predictor's (:func:`troupe.model.global_motion.root_sway`, ``root_bounce``). Engine neural."""
    latents: list[PhaseParams] | None = None
    """Phase parameters to decode instead of prior samples, one (dancers, d) per window
    (:meth:`~troupe.generate.generator.DanceGenerator.encode` of a dance to this music gives them); ``seed``
    then only picks start positions that are not given, and the turn plan's draw. Engine neural only."""
    temperature: float = 1.0
    """The spread of the prior's samples around its mean, as a multiple of the prior's own, in
    [0, :data:`troupe.constants.MAX_TEMPERATURE`] (1: as trained; 0: every dancer the prior's mean dance;
    above 1: more varied). Scales the noise of the amplitudes and phase shifts, not the turn plan's draw."""
    unison: float = DEFAULT_UNISON
    """How much of that noise the dancers share, in [0, 1]: the correlation between two dancers' draws
    (:func:`troupe.model.phase.unison_noise`). 0: independent draws (the paper's); 1: one style for all."""
    ground: bool = True
    """Stand the pelvis on the feet in contact before foot locking (:func:`troupe.generate.footlock.ground`;
    flights keep their arc); off, the root height is the one generated."""
    steps: bool = True
    """With ``foot_lock``, a travelling dancer's feet step along its path on the music's beats
    (:mod:`troupe.generate.stepping`), and round the turn plan's turns. Engine neural."""
    turns: bool = True
    """With a checkpoint that has a turn plan, turn the dancers along headings drawn from it phrase by phrase
    (:mod:`troupe.model.turn_plan`) in place of the decoder's slow heading. Engine neural."""
    engine: str = ENGINES[0]
    """How each dancer's motion is made, one of :data:`ENGINES` (:data:`ENGINE_HELP` says what each is)."""
    database: str | None = None
    """Engine "match": the motion database (.npz) to search; None: the shipped one."""

    def __post_init__(self):
        if self.formations is not None:
            object.__setattr__(self, "formations", tuple(self.formations))
        self.validate()

    def validate(self) -> None:
        """Raise :class:`~troupe.errors.TroupeError` (one line, naming the flag) for a value out of range."""
        if self.engine not in ENGINES:
            raise TroupeError(f"--engine must be one of {', '.join(ENGINES)}, got {self.engine!r}")
        if self.database is not None and self.engine != "match":
            raise TroupeError(f"--database is only for --engine match (the engine is {self.engine})")
        if self.latents is not None and self.engine != "neural":
            raise TroupeError(f"latents are only for --engine neural (the engine is {self.engine})")
        if not (isinstance(self.max_dancers, numbers.Integral) and self.max_dancers >= 1):
            raise TroupeError(f"--max-dancers must be at least 1, got {self.max_dancers}")
        if not (_real(self.max_seconds) and self.max_seconds > 0):
            raise TroupeError(f"--max-seconds must be a positive number of seconds, got {self.max_seconds}")
        if self.duration is not None and not (_real(self.duration) and 0 < self.duration <= self.max_seconds):
            raise TroupeError(f"--duration must be between 0 and {self.max_seconds:g} s (raise the limit with "
                              f"--max-seconds), got {self.duration}")
        if not (isinstance(self.batch, numbers.Integral) and self.batch >= 1):
            raise TroupeError(f"--batch must be at least 1, got {self.batch}")
        if self.precision not in PRECISIONS:
            raise TroupeError(f"--precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        if not (self.every is None or self.every == "sections" or (_real(self.every) and self.every > 0)):
            raise TroupeError(f"--every must be a positive number of seconds or 'sections', got {self.every!r}")
        if self.every is not None and not self.formations:
            every = self.every if self.every == "sections" else f"{self.every:g}"
            raise TroupeError(f"--every {every} acts only with --formations, the formations to change between "
                              "(e.g. --formations line,circle)")
        if self.formations and self.duration is not None:
            self.check_changes(self.duration)
        check_between("--seed", self.seed, 0, MAX_SEED, whole=True)
        check_between("--temperature", self.temperature, 0, MAX_TEMPERATURE)
        check_between("--unison", self.unison, 0, 1)

    @property
    def change_every(self) -> float | str:
        """Seconds between ``formations``' changes, or ``"sections"`` (``every``, else its default)."""
        return FORMATION_EVERY_S if self.every is None else self.every

    def check_changes(self, dance_s: float) -> None:
        """Raise :class:`~troupe.errors.TroupeError` where ``formations`` changing every so many seconds
        (:attr:`change_every`, the first change at that time) would never change in a dance of ``dance_s``
        seconds. ``"sections"`` is checked on the music (``troupe.generate.keyframes.formation_times``)."""
        every = self.change_every
        if self.formations and every != "sections" and every >= dance_s:
            default = " (the default of --every)" if self.every is None else ""
            raise TroupeError(f"--formations would change every {every:g} s{default}, so never in the {dance_s:.1f}-s "
                              f"dance; give --every under {dance_s:.1f} s, or --formation {self.formations[0]} "
                              "to hold one formation")

    def replace(self, **fields) -> GenerateOptions:
        """A copy with ``fields`` (names of this class's fields) changed, checked again; TypeError names a
        keyword that is no field."""
        unknown = sorted(set(fields) - FIELDS)
        if unknown:
            raise TypeError(f"unexpected keyword argument {unknown[0]!r} (not an option of GenerateOptions)")
        return dataclasses.replace(self, **fields) if fields else self


#: The names of :class:`GenerateOptions`' fields.
FIELDS = frozenset(f.name for f in dataclasses.fields(GenerateOptions))


def check_database(path: str | Path) -> Path:
    """``path`` as a Path if it is a file; TroupeError (one line) if not. Light, so that ``troupe generate``
    checks ``--database`` before the model loads."""
    p = Path(path)
    if p.is_dir():
        raise TroupeError(f"motion database {p} is a folder; give a .npz file")
    if not p.is_file():
        raise TroupeError(f"motion database {p} not found; build one with troupe data index")
    return p

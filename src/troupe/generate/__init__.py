"""Music -> group dance: the generator (:mod:`troupe.generate.generator`), its options
(:mod:`~troupe.generate.options`, :class:`~troupe.generate.options.GenerateOptions`) and its stages: the
windows of a long track (:mod:`~troupe.generate.windows`), keyframes and formation changes
(:mod:`~troupe.generate.keyframes`), body separation (:mod:`~troupe.generate.separation`), beat snapping
(:mod:`~troupe.generate.beat_snap`), foot locking and stepping (:mod:`~troupe.generate.footlock`,
:mod:`~troupe.generate.stepping`), the match engine and its motion database (:mod:`~troupe.generate.matching`,
:mod:`~troupe.generate.motion_db`), the arithmetic (:mod:`~troupe.generate.precision`) and its speed
(:mod:`~troupe.generate.bench`, ``troupe bench``).

``from troupe.generate import DanceGenerator`` is the public entry point; it is imported on first use,
so the command line can read this package's light modules without torch.

May import: the top-level modules, :mod:`troupe.music`, :mod:`troupe.data`, :mod:`troupe.outputs`,
:mod:`troupe.metrics`, :mod:`troupe.model` and :mod:`troupe.train` (checkpoints).
"""

__all__ = ["DanceGenerator"]


def __getattr__(name: str):
    if name == "DanceGenerator":
        from troupe.generate.generator import DanceGenerator

        return DanceGenerator
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""Training: the Lightning loop (:mod:`troupe.train.trainer`), its crash-safe CSV log
(:mod:`troupe.train.csvlog`) and checkpoint files (:mod:`troupe.train.checkpoint`: the shipped
model's path, slim export, averaging, loading). Generation imports only :mod:`troupe.train.checkpoint`,
which needs no Lightning.

May import: the top-level modules, :mod:`troupe.music`, :mod:`troupe.data`, :mod:`troupe.metrics` and
:mod:`troupe.model`.
"""

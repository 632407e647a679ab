"""The command line: :mod:`troupe.cli.main` builds the parser and runs a command; each of
:mod:`~troupe.cli.generate`, :mod:`~troupe.cli.data`, :mod:`~troupe.cli.train`, :mod:`~troupe.cli.measure`,
:mod:`~troupe.cli.outputs` and :mod:`~troupe.cli.serve` registers its commands and imports their work
only when one runs, so ``troupe --help`` starts in a fraction of a second.

May import: every stage.
"""

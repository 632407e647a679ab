"""Training curves as one CSV file that survives kills and resumes.

Lightning's CSVLogger rewrites ``metrics.csv`` from memory, so a resumed run loses
the curves before the resume. :class:`AppendingCSVLogger` writes the same wide layout
(``step`` then one column per metric, blank where a row has no value) but appends and
flushes each row; on resume it drops rows at or after the checkpoint's step (they are
trained again) and keeps the rest.
"""

from __future__ import annotations

import csv
from pathlib import Path

from lightning.pytorch.loggers.logger import Logger
from lightning.pytorch.utilities import rank_zero_only

from troupe.fileio import atomic_path


class AppendingCSVLogger(Logger):
    """Lightning logger writing ``<folder>/metrics.csv`` (columns: step, epoch, metrics...)."""

    def __init__(self, folder: str | Path, resume_step: int | None = None):
        super().__init__()
        self.path = Path(folder) / "metrics.csv"
        self.columns: list[str] = ["step"]
        self.rows: list[dict[str, str]] = []
        if self.path.is_file():
            with open(self.path, newline="") as fh:
                reader = csv.DictReader(fh)
                self.columns = list(reader.fieldnames or ["step"])
                keep = resume_step is not None
                self.rows = [r for r in reader if keep and r.get("step") and int(r["step"]) < resume_step]
        self._rewrite()

    @property
    def name(self) -> str:
        return "troupe"

    @property
    def version(self) -> str:
        return ""

    @property
    def log_dir(self) -> str:
        return str(self.path.parent)

    @rank_zero_only
    def log_hyperparams(self, params, *args, **kwargs) -> None:  # the run folder has config.json
        return None

    @rank_zero_only
    def log_metrics(self, metrics: dict[str, float], step: int | None = None) -> None:
        row = {"step": str(step if step is not None else "")}
        row.update({k: f"{float(v):.6g}" for k, v in metrics.items()})
        new = [k for k in row if k not in self.columns]
        self.rows.append(row)
        if new:
            self.columns += sorted(new)
            self._rewrite()
        else:
            with open(self.path, "a", newline="") as fh:
                csv.DictWriter(fh, self.columns).writerow(row)

    def _rewrite(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path) as tmp:
            with open(tmp, "w", newline="") as fh:
                writer = csv.DictWriter(fh, self.columns)
                writer.writeheader()
                writer.writerows(self.rows)

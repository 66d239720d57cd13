"""Where the pipeline reads and writes: the fixed project layout, in one place.

Every stage CLI takes its default paths from :data:`DEFAULT` (``eer fit --out``
defaults to ``DEFAULT.params``, and so on), and the workflow's step table
(``pipeline.workflow.steps``) builds each step's command line, inputs and outputs from
a :class:`Layout`, so ``eer run``, ``dvc.yaml`` and the stage CLIs agree on every path.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Layout:
    """Where a pipeline run reads and writes.

    Parameters
    ----------
    raw : Path
        Folder (or file) of bench logs.
    root : Path
        Output root: ``root/data/...`` and ``root/reports/``.
    config : Path or None
        The ``params.yaml`` the fit and validation read (None: packaged defaults).
    profile : Path or None
        Bench profile through which ingest reads another bench's TDMS, LVM or
        CSV logs (None: the bench's own MCAP files and CSV exports).
    """

    raw: Path = Path("raw_data")
    root: Path = Path(".")
    config: Path | None = Path("params.yaml")
    profile: Path | None = None

    @property
    def data(self) -> Path:
        """``data/``: every step's outputs but the report."""
        return self.root / "data"

    @property
    def runs(self) -> Path:
        """Run tables of ``eer ingest`` (``<run_id>.parquet``, ``runs.csv``)."""
        return self.data / "runs"

    @property
    def runs_csv(self) -> Path:
        return self.runs / "runs.csv"

    @property
    def energy(self) -> Path:
        """Output folder of ``eer energy``."""
        return self.data / "energy"

    @property
    def identify(self) -> Path:
        """Output folder of ``eer identify`` (``identify.json``, ``friction_map.csv``)."""
        return self.data / "identify"

    @property
    def identify_json(self) -> Path:
        return self.identify / "identify.json"

    @property
    def params(self) -> Path:
        """Fitted parameters of ``eer fit``."""
        return self.data / "fit" / "params.json"

    @property
    def validate(self) -> Path:
        """Output folder of ``eer validate``."""
        return self.data / "validate"

    @property
    def metrics_csv(self) -> Path:
        return self.validate / "metrics.csv"

    @property
    def design(self) -> Path:
        """Output folder of ``eer design``."""
        return self.data / "design"

    @property
    def next(self) -> Path:
        """Output folder of ``eer next``."""
        return self.data / "next"

    @property
    def reports(self) -> Path:
        """``reports/``: the HTML and PDF report."""
        return self.root / "reports"

    @property
    def metrics_json(self) -> Path:
        return self.data / "metrics.json"

    @property
    def status_csv(self) -> Path:
        """The run status table of ``eer run`` (not the ingest's ``runs/runs.csv``)."""
        return self.data / "runs.csv"

    @property
    def state(self) -> Path:
        """Stamps of ``eer run``'s finished steps."""
        return self.data / ".eer-run"


#: The project's own layout: the defaults of every stage CLI and of ``dvc.yaml``.
DEFAULT = Layout()

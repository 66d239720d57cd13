"""How the cost of ``eer run`` grows with the number of runs: 36, 72 and 144 runs.

The 72- and 144-run campaigns are the sample campaign written again under new run ids
(``<run_id>_c<k>``, through ``pipeline.ingest.mcap_writer.write_run_mcap``), so every
copy is a full, distinct bench log. For each size the per-run steps of ``eer run``
are timed through its own code path (``pipeline.workflow.run.run_pipeline``, one step at a
time, ``force=True``): ingest, energy and validate (replay + predict, the paper's
Table 1 parameter set: one replay simulation per run is also what one evaluation of
the fit's residuals costs). The fit's cost is nfev x that evaluation; its nfev does
not depend on the number of runs, so it grows like the replay column.

Prints seconds per step, seconds per run and the per-run cost relative to the 36-run
campaign timed in the same process (1.0 = linear growth).

    python benchmarks/scaling.py [--sizes 36,72,144] [--workers N] [--scheduler ADDR] [--repeat N]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline import read_run  # noqa: E402
from pipeline.ingest.mcap_writer import write_run_mcap  # noqa: E402
from pipeline.model import ParameterSet  # noqa: E402
from pipeline.paths import Layout  # noqa: E402
from pipeline.workflow.run import run_pipeline  # noqa: E402

STEPS = ("ingest", "energy", "validate")


def make_campaign(folder: Path, n: int, source: Path = ROOT / "raw_data") -> Path:
    """``n`` runs in ``folder``: the campaign's runs, then copies under new run ids."""
    folder.mkdir(parents=True, exist_ok=True)
    originals = sorted(source.glob("*.mcap"))
    runs = None
    for i in range(n):
        k, j = divmod(i, len(originals))
        src = originals[j]
        if k == 0:
            (folder / src.name).write_bytes(src.read_bytes())
            continue
        if runs is None:
            runs = [read_run(f) for f in originals]
        run = runs[i % len(originals)]
        meta = run.meta.to_strings()
        meta["run_id"] = f"{run.meta.run_id}_c{k}"
        write_run_mcap(folder / f"{meta['run_id']}.mcap", run.data, meta)
    return folder


def subset(all_runs: Path, folder: Path, n: int) -> Path:
    """A folder of links to the first ``n`` runs of ``all_runs`` (the campaign first)."""
    folder.mkdir(parents=True, exist_ok=True)
    files = sorted(all_runs.glob("*.mcap"), key=lambda f: ("_c" in f.stem, f.stem))[:n]
    for f in files:
        (folder / f.name).symlink_to(f)
    return folder


def time_campaign(
    work: Path, all_runs: Path, n: int, workers: int | None, scheduler: str | None
) -> dict:
    """Seconds of each step on the first ``n`` runs."""
    raw = work / f"raw{n}"
    if not raw.exists():
        subset(all_runs, raw, n)
    config = work / "params.yaml"
    config.write_text("validate:\n  modes: [replay, predict]\n", "utf-8")
    lay = Layout(raw=raw, root=work / f"out{n}", config=config)
    lay.params.parent.mkdir(parents=True, exist_ok=True)
    ParameterSet.named().save(lay.params)
    times = {}
    for step in STEPS:
        t0 = time.perf_counter()
        status, done, _ = run_pipeline(
            lay, [step], workers=workers, scheduler=scheduler, quiet=True, force=True
        )
        times[step] = time.perf_counter() - t0
        if done.get(step) != "ran" or status:
            raise SystemExit(f"{step} on {n} runs: {done.get(step)} (exit {status})")
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="36,72,144", help="numbers of runs (default 36,72,144)")
    ap.add_argument("--workers", type=int, default=None, help="local worker processes")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address")
    ap.add_argument(
        "--repeat",
        type=int,
        default=2,
        help="best of N timings per step, sizes in alternating order",
    )
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    with tempfile.TemporaryDirectory(prefix="eer-scaling-") as tmp:
        t0 = time.perf_counter()
        all_runs = make_campaign(Path(tmp) / "all", max(sizes))
        print(f"  wrote {max(sizes)} runs in {time.perf_counter() - t0:.1f} s (not timed below)")
        best: dict[int, dict] = {}
        for rep in range(args.repeat):
            # alternate the order so a machine that gets busier or quieter does not
            # favour one size; keep the best time of each step
            for n in sizes if rep % 2 == 0 else sizes[::-1]:
                t = time_campaign(Path(tmp), all_runs, n, args.workers, args.scheduler)
                best[n] = {k: min(v, best.get(n, {}).get(k, v)) for k, v in t.items()}
                print(
                    f"  {n} runs: " + ", ".join(f"{k} {v:.1f} s" for k, v in t.items()), flush=True
                )
        rows = [(n, best[n]) for n in sizes]
    base = sum(rows[0][1].values()) / rows[0][0]
    where = args.scheduler or f"local, workers={args.workers or 'cores'}"
    print(
        f"\neer run per-run steps ({where}); ratio = per-run cost / {rows[0][0]}-run per-run cost"
    )
    print(
        f"{'runs':>5} "
        + " ".join(f"{s + ' [s]':>13}" for s in STEPS)
        + f" {'total [s]':>10} {'s/run':>7} {'ratio':>6}"
    )
    for n, t in rows:
        total = sum(t.values())
        print(
            f"{n:>5} "
            + " ".join(f"{t[s]:>13.1f}" for s in STEPS)
            + f" {total:>10.1f} {total / n:>7.3f} {total / n / base:>6.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

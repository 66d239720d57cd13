"""The fit's progress bar advances on every batch of simulations, in every stage.

One bar covers the whole fit (``pipeline.calibrate.fitting``): the evaluators call it
after each batch, so the multi-start screen, the Jacobian check and the supply stage
move it too, not only the local least-squares; a stage's own bar only relabels it
(``pipeline.progress``). Checked on a small real fit of one sample-campaign run.
"""

from __future__ import annotations

from contextlib import contextmanager

from conftest import FAST_FIT, RAW

from pipeline import progress, read_run
from pipeline.calibrate import fitting
from pipeline.calibrate.config import load_fit_config


def test_one_bar_counts_the_batches_of_every_stage(monkeypatch):
    events: list = []

    @contextmanager
    def bar(description, total, quiet):
        yield lambda n=1: events.append(n)

    monkeypatch.setattr(fitting, "progress_bar", bar)
    runs = [read_run(RAW / "ps5_pb0.5_vt2.mcap")]
    over = {
        **FAST_FIT,
        "fd": {"check": True},
        "multistart": {**FAST_FIT["multistart"], "n_starts": 2, "screen_runs": 1},
        "local": {**FAST_FIT["local"], "max_nfev": 2, "accept_nfev_limit": True},
        "supply_stage": {"enabled": True, "runs": 1, "local": {"max_nfev": 1}},
    }
    result = fitting.fit_campaign(runs, load_fit_config(overrides=over), log=events.append)
    messages = [e for e in events if isinstance(e, str)]

    def first(prefix: str) -> int:
        """Index of the first message of a stage (after the ``[  t s]`` clock)."""
        return next(
            i
            for i, e in enumerate(events)
            if isinstance(e, str) and e.split("] ", 1)[-1].startswith(prefix)
        )

    first_local, first_supply = first("local"), first("supply")
    before_local = [e for e in events[:first_local] if isinstance(e, int)]
    in_supply = [e for e in events[first_supply:] if isinstance(e, int)]
    # the screen of 3 starts (2 Sobol + the start set) on the run, then the Jacobian
    # check's forward differences: batches before the local stage says a word
    assert sum(before_local) >= 3, messages[:5]
    assert in_supply and all(n >= 1 for n in in_supply)
    # every simulation of the fit's own evaluator went through the bar (and more:
    # the screen and the supply stage have evaluators of their own)
    assert sum(e for e in events if isinstance(e, int)) > result.stats["n_simulations"]
    assert not progress._ACTIVE  # the bar stack is empty again


def test_a_bar_inside_another_relabels_it_and_counts_nothing():
    seen = []
    progress._ACTIVE.append((seen.append, "eer fit: simulations"))
    try:
        with progress.progress_bar("eer fit: local least-squares", 12, quiet=False) as adv:
            adv(5)  # counted by the outer bar's own advance, not here
            assert seen == ["eer fit: local least-squares"]
        assert seen == ["eer fit: local least-squares", "eer fit: simulations"]
    finally:
        progress._ACTIVE.pop()

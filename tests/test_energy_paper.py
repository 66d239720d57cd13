"""The paper comparison and the figures, on small hand-made energy tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.energy.paper import COLUMNS, paper_tables, to_markdown, trend_word


def runs_table():
    """Three 4 L runs at 6 bar and one at 5 bar, with round numbers."""
    rows = []
    for ps, pb, t3, e_rec, eta in (
        (6.0, 0.5, 5.10, 4000.0, 0.30),
        (6.0, 1.0, 5.30, 3900.0, 0.28),
        (6.0, 1.5, 5.40, 3500.0, 0.25),
        (5.0, 1.0, 5.20, 3000.0, 0.35),
    ):
        rows.append(
            dict(
                run_id=f"ps{ps:g}_pb{pb}_vt4", supply_pressure_bar=ps, critical_pressure_bar=pb,
                tank_volume_l=4.0, load_mass_kg=30.0, recovery=True, n_cycles=6,
                t_3cycles_s=t3, cycles_to_setting=6, setting_cycle=5.0, E_rec_J=e_rec,
                E_rec_J_u=100.0, efficiency=eta, efficiency_u=0.01,
                efficiency_stored=eta / 2, efficiency_stored_u=0.005, message="",
            )
        )  # fmt: skip
    return pd.DataFrame(rows)


def cycles_table():
    return pd.DataFrame({"run_id": "ps6_pb1.5_vt4", "cycle": [4, 5], "p_t_end_bar": [4.2, 4.40]})


def test_paper_rows_difference_and_agreement():
    table = paper_tables(runs_table(), cycles_table())
    assert list(table.columns) == list(COLUMNS)
    row = table[table["condition"] == "p_s 6 bar, p_b 1.5 bar, V_t 4 L"]
    t3 = row[row["group"] == "t_3cycles vs critical pressure"].iloc[0]
    # ours 5.40 s vs paper 5.3 s: +0.10 s, beyond 0.05 s rounding + 2 * 1 ms
    assert t3["difference"] == pytest.approx(0.10)
    assert t3["agrees"] == False  # noqa: E712 - numpy bool
    assert "0.1 s higher" in t3["where_ours_differ"]
    # tank pressure after 5 cycles: 4.40 vs 4.36 bar, within 0.005 + 2 * 0.1 bar
    p5 = row[row["group"] == "tank pressure after 5 cycles"].iloc[0]
    assert p5["ours"] == 4.40 and p5["agrees"] == True  # noqa: E712
    # the 0 bar setting and the 7 bar run are not in this table: NaN, said in words
    missing = table[table["condition"].str.startswith(("p_s 7 bar", "p_s 6 bar, p_b 0 bar"))]
    assert missing["ours"].isna().all()
    assert missing["where_ours_differ"].str.contains("no run at this setting").all()
    eff = table[
        (table["group"] == "efficiency range (E_rec / E_W)")
        & ~table["condition"].str.contains("Fig. 11")
    ]
    assert eff["ours"].tolist() == [0.25, 0.35]
    assert eff["difference"].tolist() == pytest.approx([0.02, 0.35 - 0.287])
    assert "percentage points" in eff["where_ours_differ"].iloc[1]
    md = to_markdown(table)
    assert "| 25.0 |" in md and md.count("\n|") == len(table) + 2


def test_trend_rows_follow_the_data():
    table = paper_tables(runs_table(), cycles_table())
    trend = table[table["group"] == "Fig. 11 trend"].set_index("condition")
    e_vs_pb = trend.loc["E_rec_J vs critical_pressure_bar, V_t 4 L"]
    assert e_vs_pb["paper_statement"] == "decreases" and e_vs_pb["agrees"] == True  # noqa: E712
    e_vs_ps = trend.loc["E_rec_J vs supply_pressure_bar, V_t 4 L"]
    assert "increases at critical 1 bar" in e_vs_ps["where_ours_differ"]


def test_trend_word():
    assert trend_word([1, 2, 3], [3, 2, 1]) == "decreases"
    assert trend_word([3, 1, 2], [3, 1, 2]) == "increases"
    assert trend_word([1, 2, 3], [1, 3, 2]) == "not monotonic"
    assert trend_word([1, 2], [1, np.nan]) == "undetermined"


def test_figures_leave_out_nan_and_draw_the_rest():
    from pipeline.energy import figures
    from pipeline.plotting import new_figure

    runs = runs_table()
    runs.loc[0, ["efficiency", "efficiency_u"]] = np.nan
    runs.loc[0, "message"] = "channel q_supply missing"
    _fig, axes = new_figure(1, 3)
    figures.plot_vs_critical(runs, "efficiency", 4.0, ax=axes[0])
    figures.plot_vs_critical(runs, "E_rec_J", 2.0, ax=axes[1])  # no 2 L run at all
    figures.plot_tank_pressure(cycles_table(), runs, [figures.FIG6_RUN], ax=axes[2])
    points = {c.get_label(): len(c.lines[0].get_xdata()) for c in axes[0].containers}
    assert points == {"$p_s$ = 5 bar": 1, "$p_s$ = 6 bar": 2}  # 6 bar without the NaN run
    assert any(t.get_text() == "no data" for t in axes[1].texts)
    assert "[%]" in axes[0].get_ylabel() and "[bar]" in axes[0].get_xlabel()
    msgs = figures.missing_for_figures(runs)
    assert msgs == [
        "run ps6_pb0.5_vt4: efficiency NaN, left out of the efficiency panels "
        "(channel q_supply missing)"
    ]

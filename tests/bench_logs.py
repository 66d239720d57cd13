"""Logs of "another bench" made from sample-campaign runs, as LabVIEW and Excel write them.

The run tables of raw_data/*.mcap (read with ``pipeline.read_run``) are turned
into what an NI USB-6211 logger records: sensor voltages (1-5 V for the
0-10 bar gauge pressure transmitters, 0-10 V for the 300 mm displacement
transducer), quantised to 16 bits over the card's ±10 V input range, digital
valve lines at 0/5 V. The conversion here is written out by hand from the
sensors' data-sheet lines (not with the pipeline's own scaling), so that the
tests compare two independent paths. TDMS is written with npTDMS's
``TdmsWriter``, LVM in LabVIEW's layout (NI's LVM format), CSV as a German
Excel export (``;``, decimal comma, German column names).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

#: The card's input range [V] and resolution: 16 bits over ±10 V.
ADC_SPAN_V = 20.0
ADC_BITS = 16
#: Quantisation step [V].
Q_STEP_V = ADC_SPAN_V / 2**ADC_BITS
#: Pressure transmitters: 1 V at 0 bar gauge, 5 V at 10 bar gauge.
P_V0, P_V1, P_BAR1 = 1.0, 5.0, 10.0
#: Displacement transducer: 0 V at 0 mm, 10 V at 300 mm.
X_V1, X_MM1 = 10.0, 300.0
#: Run-table resolution lost to quantisation, half a step: [Pa] and [m].
P_TOL_PA = 0.5 * Q_STEP_V * (P_BAR1 * 1e5) / (P_V1 - P_V0)
X_TOL_M = 0.5 * Q_STEP_V * (X_MM1 * 1e-3) / X_V1
#: ANR density of the flow meters [kg/m^3] (ISO 8778's standard reference atmosphere:
#: 100 kPa, 20 °C, 65 % RH; the value ISO 6358-1 uses as rho_0).
RHO_ANR = 1.185

TDMS_NAMES = {
    "p_a": "PT1 chamber a",
    "p_b": "PT2 chamber b",
    "p_t": "PT3 tank",
    "p_s": "PT4 supply",
    "x": "LVDT",
    "force": "Load cell",
    "q_supply": "FS1",
    "q_tank": "FS2",
    "val1": "DO0",
    "val2": "DO1",
    "val3": "DO2",
}
GERMAN_NAMES = {
    "t": "Zeit [s]",
    "p_a": "Druck Kammer A [V]",
    "p_b": "Druck Kammer B [V]",
    "p_t": "Druck Speicher [V]",
    "p_s": "Versorgungsdruck [kPa]",
    "x": "Weg [V]",
    "force": "Kraft [N]",
    "q_supply": "Durchfluss Versorgung [l/min]",
    "q_tank": "Durchfluss Speicher [l/min]",
    "val1": "Ventil 1",
    "val2": "Ventil 2",
    "val3": "Ventil 3",
}


def quantise(volts: np.ndarray) -> np.ndarray:
    """The voltage the 16-bit card reports: the nearest code's voltage [V]."""
    code = np.clip(np.rint(volts / Q_STEP_V), -(2 ** (ADC_BITS - 1)), 2 ** (ADC_BITS - 1) - 1)
    return code * Q_STEP_V


def logged_signals(run) -> dict[str, np.ndarray]:
    """What the other bench logs for ``run``: voltages, kPa, N, L/min, 0/5 V lines."""
    d = run.data
    p_amb = run.meta.ambient_pressure_pa

    def p_volts(col):
        gauge_bar = (d[col].to_numpy() - p_amb) / 1e5
        return quantise(P_V0 + gauge_bar * (P_V1 - P_V0) / P_BAR1)

    lpm = 1.0 / RHO_ANR * 1e3 * 60.0  # kg/s -> L/min ANR
    return {
        "p_a": p_volts("p_a"),
        "p_b": p_volts("p_b"),
        "p_t": p_volts("p_t"),
        "p_s": (d["p_s"].to_numpy() - p_amb) / 1e3,
        "x": quantise(d["x"].to_numpy() * 1e3 * X_V1 / X_MM1),
        "force": d["force"].to_numpy(),
        "q_supply": d["q_supply"].to_numpy() * lpm,
        "q_tank": d["q_tank"].to_numpy() * lpm,
        **{v: np.where(d[v].to_numpy(), 5.0, 0.0) for v in ("val1", "val2", "val3")},
    }


def signals_yaml(names: dict[str, str], p_s_unit: str = "kPa") -> dict:
    volts_p = {"volts": [P_V0, P_V1], "range": [0.0, P_BAR1], "unit": "bar", "reference": "gauge"}
    return {
        "p_a": {"channel": names["p_a"], **volts_p},
        "p_b": {"channel": names["p_b"], **volts_p},
        "p_t": {"channel": names["p_t"], **volts_p},
        "p_s": {"channel": names["p_s"], "unit": p_s_unit, "reference": "gauge"},
        "x": {"channel": names["x"], "volts": [0.0, X_V1], "range": [0.0, X_MM1], "unit": "mm"},
        "force": {"channel": names["force"], "unit": "N"},
        "q_supply": {"channel": names["q_supply"], "unit": "L/min", "reference": "ANR"},
        "q_tank": {"channel": names["q_tank"], "unit": "L/min", "reference": "ANR"},
        **{v: {"channel": names[v], "threshold": 2.5} for v in ("val1", "val2", "val3")},
    }


def profile_doc(fmt: str, run, **extra) -> dict:
    """A profile of the converted logs; ``meta`` from ``run`` minus what the files give."""
    m = run.meta
    doc = {
        "name": f"test-{fmt}",
        "format": fmt,
        "time": {"waveform": True},
        "signals": signals_yaml(TDMS_NAMES),
        "meta": {
            "rig": m.rig,
            "load_mass_kg": m.load_mass_kg,
            "ambient_pressure_pa": 101325,  # TDMS root properties win over this
            "ambient_temperature_k": m.ambient_temperature_k,
            "recovery": m.recovery,
            "date": m.date,
        },
        "run_id_pattern": "ps{supply_pressure_bar}_pb{critical_pressure_bar}_vt{tank_volume_l}",
    }
    doc.update(extra)
    return doc


def write_profile(path: Path, doc: dict) -> Path:
    path.write_text(yaml.safe_dump(doc, sort_keys=False), "utf-8")
    return path


def write_tdms(
    path: Path, run, *, segment=2000, time_channel=False, waveform=True, oversample=1
) -> Path:
    """``run`` as a TDMS file of two groups (``Bench``: the sensors, ``Environment``).

    ``oversample`` k logs every sample k times at k kHz (``wf_increment`` 1/k ms).
    """
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    sig = {k: np.repeat(v, oversample) for k, v in logged_signals(run).items()}
    n = len(run.data) * oversample
    segment *= oversample
    units = {
        "p_a": "V",
        "p_b": "V",
        "p_t": "V",
        "p_s": "kPa",
        "x": "V",
        "force": "N",
        "q_supply": "L/min",
        "q_tank": "L/min",
        "val1": "V",
        "val2": "V",
        "val3": "V",
    }
    root = RootObject(
        {
            "ambient_pressure_pa": str(run.meta.ambient_pressure_pa),
            "date": run.meta.date,
            "author": "nilab logger",
        }
    )
    with TdmsWriter(str(path)) as w:
        for start in range(0, n, segment):
            sl = slice(start, min(n, start + segment))
            objs = [root, GroupObject("Bench", {"rate": "1 kHz"}), GroupObject("Environment")]
            for s, name in TDMS_NAMES.items():
                props = {"unit_string": units[s]}
                if waveform:
                    props.update(wf_increment=0.001 / oversample, wf_start_offset=0.0, wf_samples=n)
                objs.append(ChannelObject("Bench", name, sig[s][sl], properties=props))
            if time_channel:
                objs.append(
                    ChannelObject(
                        "Bench",
                        "Time",
                        run.data["t"].to_numpy()[sl],
                        properties={"unit_string": "s"},
                    )
                )
            objs.append(
                ChannelObject(
                    "Environment",
                    "Room temperature",
                    np.full(sl.stop - sl.start, 20.5),
                    properties={"unit_string": "degC"},
                )
            )
            w.write_segment(objs)
    return path


def _lvm_number(x: float, decimal: str) -> str:
    text = f"{x:.9f}"
    return text.replace(".", decimal) if decimal != "." else text


def write_lvm(path: Path, run, decimal: str = ".") -> Path:
    """``run`` as LabVIEW's Write To Measurement File writes it (one segment, X_Columns One)."""
    sig = logged_signals(run)
    names = list(TDMS_NAMES.values())
    keys = list(TDMS_NAMES)
    n = len(run.data)
    ch = len(names)
    units = [
        "Volts",
        "Volts",
        "Volts",
        "kPa",
        "Volts",
        "N",
        "L/min",
        "L/min",
        "Volts",
        "Volts",
        "Volts",
    ]
    tab = "\t"
    lines = [
        "LabVIEW Measurement\t",
        "Writer_Version\t2",
        "Reader_Version\t2",
        "Separator\tTab",
        f"Decimal_Separator\t{decimal}",
        "Multi_Headings\tNo",
        "X_Columns\tOne",
        "Time_Pref\tRelative",
        "Operator\tnilab",
        "Date\t2020/11/03",
        "Time\t10:12:00.0000000000000000",
        "***End_of_Header***\t",
        "\t",
        f"Channels\t{ch}\t",
        "Samples\t" + tab.join([str(n)] * ch) + tab,
        "Date\t" + tab.join(["2020/11/03"] * ch) + tab,
        "Time\t" + tab.join(["10:12:00.0000000000000000"] * ch) + tab,
        "Y_Unit_Label\t" + tab.join(units) + tab,
        "X_Dimension\t" + tab.join(["Time"] * ch) + tab,
        "X0\t"
        + tab.join([_lvm_number(0.0, decimal).replace("0.000000000", "0.0000000000000000E+0")] * ch)
        + tab,
        "Delta_X\t" + tab.join([_lvm_number(0.001, decimal)] * ch) + tab,
        "***End_of_Header***\t",
        "X_Value\t" + tab.join(names) + "\tComment",
    ]
    t = run.data["t"].to_numpy()
    cols = np.column_stack([t] + [sig[k] for k in keys])
    body = "\n".join(tab.join(_lvm_number(v, decimal) for v in row) for row in cols)
    path.write_bytes(
        ("\r\n".join(lines) + "\r\n" + body.replace("\n", "\r\n") + "\r\n").encode("cp1252")
    )
    return path


def write_german_csv(path: Path, run) -> Path:
    """``run`` as a German Excel export: ``;``-separated, decimal comma, cp1252."""
    import pandas as pd

    sig = logged_signals(run)
    frame = pd.DataFrame({GERMAN_NAMES["t"]: run.data["t"].to_numpy()})
    for k, v in sig.items():
        frame[GERMAN_NAMES[k]] = (v > 2.5).astype(int) if k.startswith("val") else v
    frame.to_csv(path, sep=";", decimal=",", index=False, encoding="cp1252", float_format="%.9f")
    return path


def german_profile_doc(run) -> dict:
    doc = profile_doc("csv", run)
    doc["time"] = {"channel": GERMAN_NAMES["t"]}
    doc["csv"] = {"delimiter": ";", "decimal": ",", "encoding": "cp1252"}
    doc["signals"] = signals_yaml(GERMAN_NAMES)
    for v in ("val1", "val2", "val3"):
        doc["signals"][v]["threshold"] = 0.5
    doc["meta"]["ambient_pressure_pa"] = run.meta.ambient_pressure_pa
    return doc

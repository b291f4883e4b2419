"""Horns Rev 1 at 270 deg, 8 m/s: the row profile of windcli's wake-model choices against the
measurements (docs/wake.md, "Horns Rev 1 against the measurements").

Power of turbines 1..10 of a row (west to east), mean over the 6 inner rows, averaged over the
measurement's 270 +- 2.5 deg bin (268..272 deg), normalised by turbine 1; the measured and RANS
figures from tests/data/horns_rev1_row_270deg_8ms.json. Prints a markdown table (a few seconds).

    PYTHONPATH=. python benchmarks/wake_horns_rev.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from windcli.network.park import load_park
from windcli.resource.wake import WakeSettings, wake_availability_sweep

ROOT = Path(__file__).resolve().parents[1]
BIN_DEG = (268.0, 269.0, 270.0, 271.0, 272.0)
#: (column title, settings): the models, superpositions and expansions, without and with the
#: direction uncertainty
CHOICES = [
    (f"{m} {s}{' ' + str(e) if e else ''}, sigma {sd:g}", WakeSettings(m, s, e, sd))
    for m, s, e in (
        ("bastankhah", "squared", None),
        ("bastankhah", "linear", None),
        ("bastankhah", "max", None),
        ("bastankhah", "squared", "ti"),
        ("noj", "squared", None),
        ("noj", "linear", None),
        ("niayifar", "linear", None),
        ("niayifar", "squared", None),
    )
    for sd in (0.0, 5.0)
]


def row_profile(settings: WakeSettings) -> np.ndarray:
    park = load_park(ROOT / "data" / "horns_rev1.toml")
    cases = wake_availability_sweep(park, 8.0, BIN_DEG, wake=settings)
    p = np.mean([c.p_available_mw for c in cases], axis=0).reshape(10, 8)[:, 1:7].mean(axis=1)
    return np.asarray(p / p[0])


def main() -> None:
    ref = json.loads((ROOT / "tests/data/horns_rev1_row_270deg_8ms.json").read_text())
    rows = np.array(ref["measured"]["rows"], dtype=float)
    measured = rows[:, 1] / rows[0, 1]
    rans = np.array(ref["rans"]["rows"], dtype=float)
    cols = [("measured", measured), ("RANS", rans[:, 1]), ("RANS + GA", rans[:, 2])]
    cols += [(name, row_profile(s)) for name, s in CHOICES]
    print("| turbine | " + " | ".join(str(i) for i in range(1, 11)) + " | max dev | rms dev |")
    print("|---" * 13 + "|")
    for name, prof in cols:
        dev = prof - measured
        cells = " | ".join(f"{v:.3f}" for v in prof)
        print(f"| {name} | {cells} | {np.max(np.abs(dev)):.3f} | {np.sqrt(np.mean(dev**2)):.3f} |")


if __name__ == "__main__":
    main()

"""The SeGuE paper's own numbers (Simons, Samanta, Roy-Chowdhury, Karydis, "SeGuE: Semantic Guided
Exploration for Mobile Robots", arXiv 2504.03629), for the reference columns of our tables.

Every number of the paper's Tables I-III is here, copied from the LaTeX source
(``../shared/paper/segue_paper.tex``: ``tab:simulation_results``, ``tab:sweep_us``,
``tab:sweep_is``); ``test/python/test_eval.py`` parses that file and checks each one when
``../shared`` is present. Tables II and III were run in the Small House only, with both the
Semantic Score (SeGuE) and the No Score columns. The paper ran each configuration once, so its
numbers carry no spread.

The paper's Table I rows are its 200-sample row of Table II (US) and its 2 x 50 row of Table III
(IS): the same numbers, the same runs.

:func:`feature_entropy` splits an average entropy into its two parts: with coverage C and
``ln M`` for a known cell without a feature, ``E = (1 - C) ln M + C h``, so the mean entropy of the
cells that hold a feature is ``h = (E - (1 - C) ln M) / C``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

#: what a table prints where the paper has no number (a row or a world it did not run)
NOT_AVAILABLE = "–"

#: the paper's arXiv identifier and title (for the report's reference line)
CITATION = ("Simons, Samanta, Roy-Chowdhury, Karydis: SeGuE: Semantic Guided Exploration for "
            "Mobile Robots, arXiv 2504.03629")

#: ADE20K classes of the paper's head (M): a known cell without a feature counts ln M
NUM_CLASSES = 150
LN_M = math.log(NUM_CLASSES)

#: the real-world run (campus cafeteria, SeGuE US): no simulated counterpart here
REAL_WORLD = {"coverage": 0.735, "average_entropy_nats": 1.753}


def feature_entropy(coverage: float | None, average_entropy_nats: float | None,
                    ln_m: float = LN_M) -> float | None:
    """h, the mean entropy [nats] of the known cells that hold a feature:
    ``(E - (1 - C) ln M) / C``; None where C or E is unknown or C is 0."""
    if coverage is None or average_entropy_nats is None:
        return None
    c, e = float(coverage), float(average_entropy_nats)
    if not (math.isfinite(c) and math.isfinite(e)) or c <= 0:
        return None
    return (e - (1.0 - c) * ln_m) / c


@dataclass(frozen=True)
class PaperValue:
    """One configuration's numbers in the paper (None = the paper has none)."""

    coverage: float | None = None
    average_entropy_nats: float | None = None
    source: str = ""  #: the paper's table label

    @property
    def feature_entropy_nats(self) -> float | None:
        """h of :func:`feature_entropy`."""
        return feature_entropy(self.coverage, self.average_entropy_nats)


_T1, _T2, _T3 = "tab:simulation_results", "tab:sweep_us", "tab:sweep_is"

#: Table I: method -> ((Small House C, E), (Bookstore C, E))
TABLE_I = {
    "frontier": ((0.303, 3.619), (0.477, 2.862)),
    "rrg-nbv": ((0.730, 1.643), (0.255, 3.917)),
    "noscore-us": ((0.905, 0.806), (0.925, 0.801)),
    "noscore-is": ((0.897, 0.842), (0.929, 0.787)),
    "segue-us": ((0.938, 0.673), (0.940, 0.723)),
    "segue-is": ((0.932, 0.702), (0.939, 0.730)),
}
#: Table II (Small House): samples -> (Semantic Score C, E, No Score C, E)
TABLE_II = {
    10: (0.897, 0.842, 0.895, 0.850),
    50: (0.928, 0.711, 0.899, 0.837),
    100: (0.908, 0.801, 0.911, 0.775),
    200: (0.938, 0.673, 0.905, 0.806),
    500: (0.904, 0.812, 0.887, 0.903),
    1000: (0.912, 0.772, 0.895, 0.851),
}
#: Table III (Small House): (iterations, samples) -> (Semantic Score C, E, No Score C, E)
TABLE_III = {
    (2, 50): (0.932, 0.702, 0.897, 0.842),
    (5, 20): (0.926, 0.704, 0.900, 0.844),
    (10, 10): (0.905, 0.807, 0.881, 0.921),
    (10, 20): (0.918, 0.750, 0.888, 0.876),
    (10, 50): (0.919, 0.771, 0.916, 0.761),
    (10, 100): (0.898, 0.836, 0.898, 0.850),
}


def _build() -> dict[tuple[str, str, str], PaperValue]:
    out: dict[tuple[str, str, str], PaperValue] = {}
    for m, per_world in TABLE_I.items():
        for w, (c, e) in zip(("small_house", "bookstore"), per_world):
            out[("I", w, m)] = PaperValue(c, e, _T1)
    for n, (sc, se, nc, ne) in TABLE_II.items():
        out[("II", "small_house", f"segue-us:{n}")] = PaperValue(sc, se, _T2)
        out[("II", "small_house", f"noscore-us:{n}")] = PaperValue(nc, ne, _T2)
    for (i, s), (sc, se, nc, ne) in TABLE_III.items():
        out[("III", "small_house", f"segue-is:{i}x{s}")] = PaperValue(sc, se, _T3)
        out[("III", "small_house", f"noscore-is:{i}x{s}")] = PaperValue(nc, ne, _T3)
    return out


#: (table, world, row id) -> PaperValue; row ids as in segue.eval.experiments (TableRow.row_id)
_VALUES: dict[tuple[str, str, str], PaperValue] = _build()


def paper_value(table: str, world: str, row_id: str) -> PaperValue:
    """The paper's numbers for a table row (an empty :class:`PaperValue` when it has none)."""
    return _VALUES.get((table, world, row_id), PaperValue())


def fmt(value: float | None, digits: int = 3) -> str:
    """A paper number for a table cell: the value, or :data:`NOT_AVAILABLE`."""
    return NOT_AVAILABLE if value is None else f"{value:.{digits}f}"


def known_values() -> dict[tuple[str, str, str], PaperValue]:
    """Every paper number (a copy)."""
    return dict(_VALUES)


# ---------------------------------------------------------------------------------------------
# Reading the LaTeX source (for the test that checks the numbers above against the paper)
# ---------------------------------------------------------------------------------------------

def parse_tex_table(tex: str, label: str) -> list[list[str]]:
    """The body rows of the tabular labelled ``label`` in the paper's LaTeX: each row's cells,
    math dollars and spaces stripped (rows between ``\\midrule`` and ``\\bottomrule``)."""
    at = tex.find(f"\\label{{{label}}}")
    if at < 0:
        raise ValueError(f"no table labelled {label!r}")
    start = tex.rfind("\\begin{table}", 0, at)
    body = tex[start:at]
    mid = body.find("\\midrule")
    end = body.find("\\bottomrule", mid)
    if mid < 0 or end < 0:
        raise ValueError(f"table {label!r}: no \\midrule ... \\bottomrule body")
    rows = []
    for line in body[mid + len("\\midrule"):end].split("\\\\"):
        line = line.strip()
        if not line:
            continue
        cells = [re.sub(r"[$\s]", "", c) for c in line.split("&")]
        rows.append(cells)
    return rows

"""The SeGuE paper's own numbers (Simons, Samanta, Roy-Chowdhury, Karydis, "SeGuE: Semantic Guided
Exploration for Mobile Robots", arXiv 2504.03629), for the reference column of our tables.

Only numbers we could verify are here. The paper's Tables I-III were not readable offline when
this module was written; what is known comes from the project's evaluation issue: SeGuE with
uniform sampling reaches coverage 0.938 in the Small House and 0.940 in the Bookstore. Every other
cell is ``None`` and is printed as :data:`NOT_AVAILABLE`. Never fill a cell from memory or by
estimate: a number here is shown to users as the paper's.

The paper ran each configuration once, so its numbers carry no spread.
"""
from __future__ import annotations

from dataclasses import dataclass

#: what a table prints where the paper's number is unknown here
NOT_AVAILABLE = "n/a (not available offline)"

#: the paper's arXiv identifier and title (for the report's reference line)
CITATION = ("Simons, Samanta, Roy-Chowdhury, Karydis: SeGuE: Semantic Guided Exploration for "
            "Mobile Robots, arXiv 2504.03629")


@dataclass(frozen=True)
class PaperValue:
    """One configuration's numbers in the paper (None = not known here)."""

    coverage: float | None = None
    average_entropy_nats: float | None = None
    source: str = ""  #: where the number comes from


_ISSUE = "the project's evaluation issue (issue 7), quoting the paper"

#: (table, world, config label) -> PaperValue. Config labels as in segue.eval.experiments
#: (``Config.label``). Table I's SeGuE US numbers; the paper's US sample count for Table I is not
#: known here, the numbers are attached to our Table I ``segue-us`` row.
_VALUES: dict[tuple[str, str, str], PaperValue] = {
    ("I", "small_house", "segue-us"): PaperValue(coverage=0.938, source=_ISSUE),
    ("I", "bookstore", "segue-us"): PaperValue(coverage=0.940, source=_ISSUE),
}


def paper_value(table: str, world: str, label: str) -> PaperValue:
    """The paper's numbers for a table row (an empty :class:`PaperValue` when unknown)."""
    return _VALUES.get((table, world, label), PaperValue())


def fmt(value: float | None, digits: int = 3) -> str:
    """A paper number for a table cell: the value, or :data:`NOT_AVAILABLE`."""
    return NOT_AVAILABLE if value is None else f"{value:.{digits}f}"


def known_values() -> dict[tuple[str, str, str], PaperValue]:
    """Every paper number known here (a copy)."""
    return dict(_VALUES)

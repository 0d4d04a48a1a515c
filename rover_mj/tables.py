"""Tables of dict rows as text: the one CSV writer (and the Markdown one) of the
experiments' and the sweeps' tables."""

from __future__ import annotations

import csv
import io

__all__ = ["rows_to_csv", "rows_to_markdown"]


def _columns(rows: list[dict]) -> list[str]:
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    return list(keys)


def rows_to_csv(rows: list[dict]) -> str:
    """Returns dict rows as CSV text: the union of their keys as columns (first seen
    first), None and a missing key as an empty field."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_columns(rows), restval="")
    w.writeheader()
    w.writerows([{k: ("" if v is None else v) for k, v in r.items()} for r in rows])
    return buf.getvalue()


def rows_to_markdown(rows: list[dict]) -> str:
    """Returns dict rows as a Markdown table (columns as for :func:`rows_to_csv`), None
    and a missing key as "-", floats to 3 significant digits."""
    def cell(v) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.3g}"
        return str(v)

    keys = _columns(rows)
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(cell(r.get(k)) for k in keys) + " |" for r in rows]
    return "\n".join(lines) + "\n"

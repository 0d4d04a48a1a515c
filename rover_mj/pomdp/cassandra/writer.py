"""The writer of Cassandra's ``.pomdp`` format (exact: floats are written by repr)."""

from __future__ import annotations

import os

from ...io import write_text
from ..model import POMDP

__all__ = ["format_pomdp", "write_pomdp"]


def _fmt(x: float) -> str:
    # repr round-trips exactly; the format wants a digit on each side of the point.
    r = repr(float(x))
    if "." not in r:
        r = r.replace("e", ".0e") if "e" in r else r + ".0"
    return r


def format_pomdp(model: POMDP, *, comment: str | None = None) -> str:
    """Returns the Cassandra-format text of ``model`` (exact: floats are written by repr)."""
    S, A = model.n_states, model.n_actions
    st, ac, ob = model.states, model.actions, model.observations
    out: list[str] = []
    if comment:
        out += [f"# {line}".rstrip() for line in comment.splitlines()]
    out.append(f"discount: {_fmt(model.discount)}")
    out.append("values: reward")
    for key, names in (("states", st), ("actions", ac), ("observations", ob)):
        counted = names == tuple(str(i) for i in range(len(names)))
        out.append(f"{key}: {len(names) if counted else ' '.join(names)}")
    out.append("start: " + " ".join(_fmt(p) for p in model.start))
    out.append("")
    for a in range(A):
        indptr, cols, vals = model.transition_csr(a)
        texts = list(map(_fmt, vals.tolist()))
        for s in range(S):
            lo, hi = int(indptr[s]), int(indptr[s + 1])
            if 4 * (hi - lo) <= S:  # a sparse row: one line per entry
                out += [f"T: {ac[a]} : {st[s]} : {st[e]} {texts[k]}"
                        for k, e in enumerate(cols[lo:hi].tolist(), start=lo)]
            else:
                row = model.transition_row(a, s)
                out.append(f"T: {ac[a]} : {st[s]}")
                out.append(" ".join(map(_fmt, row.tolist())))
    out.append("")
    for a in range(A):
        for s, row in enumerate(model.Z[a].tolist()):
            out.append(f"O: {ac[a]} : {st[s]}")
            out.append(" ".join(map(_fmt, row)))
    out.append("")
    for a in range(A):
        for s in range(S):
            if model.R[a, s] != 0.0:
                out.append(f"R: {ac[a]} : {st[s]} : * : * {_fmt(model.R[a, s])}")
    return "\n".join(out) + "\n"


def write_pomdp(model: POMDP, path: str | os.PathLike, *, comment: str | None = None) -> None:
    """Writes ``model`` to ``path`` in Cassandra's format, atomically."""
    write_text(path, format_pomdp(model, comment=comment))

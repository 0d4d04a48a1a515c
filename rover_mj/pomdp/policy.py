"""Alpha-vector policies and APPL's XML ``.policy`` format.

The format is the one APPL's pomdpsol writes and polsim/pomdpeval read::

    <?xml version="1.0" encoding="ISO-8859-1"?>
    <Policy version="0.1" type="value" model="..." xmlns:xsi=...
            xsi:noNamespaceSchemaLocation="policyx.xsd">
    <AlphaVector vectorLength="S" numObsValue="1" numVectors="K">
    <Vector action="a" obsValue="0">v_0 v_1 ... v_{S-1} </Vector>
    ...
    </AlphaVector> </Policy>

APPL also writes ``<SparseVector action obsValue><Entry>i v</Entry>...</SparseVector>``;
both are read. ``numObsValue`` above 1 means a MOMDP policy (fully observed state
variables), which a flat POMDP cannot use: it is refused. rover_mj records the solver's
bounds in an XML comment, which APPL's reader skips like any comment.
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..io import atomic_open
from .floattext import join_texts

__all__ = ["AlphaVectorPolicy", "PolicyFormatError", "read_policy", "write_policy"]


class PolicyFormatError(ValueError):
    """A malformed ``.policy`` file."""


class AlphaVectorPolicy:
    """A policy given by alpha vectors: at belief b, do the action of argmax_k vectors[k]·b.

    ``vectors`` (K, S), ``actions`` (K,) ints; ``lower_bound`` and ``upper_bound``: the
    solver's bounds on the optimal value at the model's start belief (NaN when unknown,
    e.g. for a policy read from a file APPL wrote). ``info``: solver figures (dict).
    ``copy=False`` takes ``vectors`` as they are (when float64), made read-only: for an
    array the caller gives away (a solver's vector store, too large to hold twice).
    """

    def __init__(self, vectors, actions, *, lower_bound: float = math.nan,
                 upper_bound: float = math.nan, info: dict | None = None,
                 copy: bool = True):
        vectors = np.array(vectors, dtype=np.float64, ndmin=2, copy=True if copy else None)
        actions = np.array(actions, dtype=np.int64).reshape(-1)
        if vectors.ndim != 2 or vectors.shape[0] == 0 or vectors.shape[1] == 0:
            raise ValueError(f"vectors must have shape (K >= 1, S >= 1), got {vectors.shape}")
        if actions.shape != (vectors.shape[0],):
            raise ValueError(f"actions must have shape ({vectors.shape[0]},), "
                             f"got {actions.shape}")
        if np.any(actions < 0):
            raise ValueError("actions must be indices >= 0")
        if not np.all(np.isfinite(vectors)):
            raise ValueError("vectors must be finite")
        vectors.setflags(write=False)
        actions.setflags(write=False)
        self.vectors = vectors
        self.actions = actions
        self.lower_bound = float(lower_bound)
        self.upper_bound = float(upper_bound)
        self.info = dict(info or {})

    @property
    def n_states(self) -> int:
        return self.vectors.shape[1]

    def __len__(self) -> int:
        return self.vectors.shape[0]

    def _probs(self, belief) -> np.ndarray:
        b = np.asarray(getattr(belief, "probs", belief), dtype=np.float64)
        if b.shape[-1:] != (self.n_states,):
            raise ValueError(f"belief must have {self.n_states} entries (last axis), "
                             f"got shape {b.shape}")
        return b

    def best(self, beliefs) -> np.ndarray:
        """Returns the index of the best vector for each belief, shape (...)."""
        return np.argmax(self._probs(beliefs) @ self.vectors.T, axis=-1)

    def action(self, belief) -> int:
        """Returns the policy's action (index) at ``belief`` (an array (S,) or a Belief)."""
        return int(self.actions[self.best(belief)])

    def actions_for(self, beliefs) -> np.ndarray:
        """Returns the actions for a batch of beliefs (..., S), shape (...)."""
        return self.actions[self.best(beliefs)]

    def value(self, belief) -> float:
        """Returns the policy's value (the lower bound max_k vectors[k]·b) at ``belief``."""
        return float(np.max(self.vectors @ self._probs(belief)))

    def values(self, beliefs) -> np.ndarray:
        """Returns the values for a batch of beliefs (..., S), shape (...)."""
        return np.max(self._probs(beliefs) @ self.vectors.T, axis=-1)

    def __repr__(self) -> str:
        return (f"AlphaVectorPolicy({len(self)} vectors over {self.n_states} states, "
                f"bounds [{self.lower_bound:.6g}, {self.upper_bound:.6g}])")


VECTORS_PER_BLOCK = 16  # vectors formatted together (bounds the writer's memory)


def format_policy(policy: AlphaVectorPolicy, *, model_name: str = "") -> str:
    """Returns the APPL XML text of ``policy``."""
    return b"".join(_policy_chunks(policy, model_name)).decode("utf-8")


def _policy_chunks(policy: AlphaVectorPolicy, model_name: str):
    # The file's bytes, a block of vectors at a time (a large policy is never one string).
    K, S = policy.vectors.shape
    head = [
        '<?xml version="1.0" encoding="ISO-8859-1"?>',
        f'<Policy version="0.1" type="value" model="{_attr(model_name)}" '
        'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
        'xsi:noNamespaceSchemaLocation="policyx.xsd">',
    ]
    notes = {"lower_bound": policy.lower_bound, "upper_bound": policy.upper_bound}
    notes.update({k: v for k, v in policy.info.items() if isinstance(v, (int, float, str))})
    head.append("<!-- rover_mj " + " ".join(f"{k}={_note(v)}" for k, v in notes.items())
                + " -->")
    head.append(f'<AlphaVector vectorLength="{S}" numObsValue="1" numVectors="{K}">')
    yield ("\n".join(head) + "\n").encode("utf-8")
    for first in range(0, K, VECTORS_PER_BLOCK):
        block = policy.vectors[first:first + VECTORS_PER_BLOCK]
        actions = policy.actions[first:first + VECTORS_PER_BLOCK]
        yield _vector_lines(block, actions)
    yield b"</AlphaVector> </Policy>\n"


def _vector_lines(block: np.ndarray, actions: np.ndarray) -> bytes:
    """The <Vector> lines of a block of vectors: each value as repr writes it (the
    shortest text that reads back to it exactly), then a blank (:mod:`.floattext`)."""
    text, rows = join_texts(block)
    return b"".join(
        f'<Vector action="{a}" obsValue="0">'.encode("ascii") + text[start:end]
        + b"</Vector>\n"
        for a, start, end in zip(actions.tolist(), rows[:-1].tolist(), rows[1:].tolist(),
                                 strict=True))


def _attr(text: str) -> str:
    return (str(text).replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
            .replace(">", "&gt;"))


def _note(v) -> str:
    # One token per value: the comment is parsed back as key=value pairs.
    return re.sub(r"\s|-->|--", "_", str(v)) if isinstance(v, str) else repr(v)


def write_policy(policy: AlphaVectorPolicy, path: str | os.PathLike, *,
                 model_name: str | None = None) -> None:
    """Writes ``policy`` to ``path`` in APPL's XML format, atomically."""
    with atomic_open(Path(path), "wb") as f:
        f.writelines(_policy_chunks(policy, model_name or ""))


def read_policy(path: str | os.PathLike, *, n_states: int | None = None,
                n_actions: int | None = None) -> AlphaVectorPolicy:
    """Returns the AlphaVectorPolicy in the APPL ``.policy`` file at ``path``.

    ``n_states`` / ``n_actions``: when given, the file must match them. Raises
    PolicyFormatError (a ValueError) for a malformed file.
    """
    path = Path(path)
    try:
        parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
        root = ET.parse(path, parser=parser).getroot()
    except ET.ParseError as exc:
        raise PolicyFormatError(f"{path}: not well-formed XML: {exc}") from None

    def bad(msg: str):
        raise PolicyFormatError(f"{path}: {msg}")

    if root.tag != "Policy":
        bad(f"the root element must be <Policy>, got <{root.tag}>")
    blocks = root.findall("AlphaVector")
    if len(blocks) != 1:
        bad(f"expected one <AlphaVector> element, found {len(blocks)}")
    block = blocks[0]

    def int_attr(el, name: str) -> int:
        text = el.get(name)
        if text is None or not re.fullmatch(r"\s*\d+\s*", text):
            bad(f"<{el.tag}> needs {name}=\"<integer >= 0>\", got {text!r}")
        return int(text)

    S = int_attr(block, "vectorLength")
    n_obs_value = int_attr(block, "numObsValue")
    K = int_attr(block, "numVectors")
    if n_obs_value != 1:
        bad(f"numObsValue={n_obs_value}: a MOMDP policy (fully observed state variables) "
            f"cannot be used with a flat POMDP; expected 1")
    if n_states is not None and S != n_states:
        bad(f"vectorLength={S} but the model has {n_states} states")
    vectors, actions = [], []
    for el in block:
        if el.tag is ET.Comment:
            continue
        a = int_attr(el, "action")
        if int_attr(el, "obsValue") != 0:
            bad("obsValue must be 0 in a POMDP policy")
        if el.tag == "Vector":
            vec = _numbers(el.text or "")
            if vec is None:
                bad(f"<Vector> must hold {S} numbers, got {(el.text or '')[:60]!r}")
            if vec.shape != (S,):
                bad(f"<Vector> must hold {S} numbers (vectorLength), got {vec.size}")
        elif el.tag == "SparseVector":
            vec = np.zeros(S)
            for entry in el:
                parts = (entry.text or "").split()
                if entry.tag != "Entry" or len(parts) != 2 or not parts[0].isdigit():
                    bad("<SparseVector> must hold <Entry>index value</Entry> elements")
                i = int(parts[0])
                if i >= S:
                    bad(f"<Entry> index {i} out of range [0, {S})")
                try:
                    vec[i] = float(parts[1])
                except ValueError:
                    bad(f"<Entry> value must be a number, got {parts[1]!r}")
        else:
            bad(f"unexpected element <{el.tag}> in <AlphaVector>")
        if not np.all(np.isfinite(vec)):
            bad("vector entries must be finite")
        if n_actions is not None and a >= n_actions:
            bad(f"action={a} out of range [0, {n_actions})")
        vectors.append(vec)
        actions.append(a)
    if len(vectors) != K:
        bad(f"numVectors={K} but {len(vectors)} vectors follow")
    if K == 0:
        bad("the policy has no vectors")
    notes = _read_notes(root)
    lower = notes.pop("lower_bound", math.nan)
    upper = notes.pop("upper_bound", math.nan)
    return AlphaVectorPolicy(np.array(vectors), np.array(actions),
                             lower_bound=float(lower) if isinstance(lower, float) else math.nan,
                             upper_bound=float(upper) if isinstance(upper, float) else math.nan,
                             info=notes)


def _numbers(text: str) -> np.ndarray | None:
    # The blank-separated numbers of a <Vector> as float() reads them (None: one is not).
    try:
        return np.fromiter(map(float, text.split()), dtype=np.float64)
    except ValueError:
        return None


def _read_notes(root: ET.Element) -> dict:
    notes: dict = {}
    for el in root.iter():
        if el.tag is ET.Comment and (el.text or "").strip().startswith("rover_mj"):
            for pair in el.text.split()[1:]:
                key, _, value = pair.partition("=")
                notes[key] = _parse_note(value)
    return notes


def _parse_note(value: str):
    if value in ("True", "False"):
        return value == "True"
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value

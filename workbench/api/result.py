"""The result objects of the Python API: one document, shown three ways.

Every call of :mod:`workbench.api` returns a :class:`Result`. Its
:meth:`~Result.to_dict` is what the command's ``--json`` prints (the command line
builds its JSON from it), :meth:`~Result._repr_html_` is its table in a notebook,
and the subclasses add ``plot()`` (the figures of the report) and, where the data
is labelled, ``to_xarray()``.
"""

from __future__ import annotations

import html
import json
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from ..core.jsonio import to_jsonable

__all__ = ["Result"]

#: Longest list shown whole in a notebook table (longer ones are abridged).
_SHOWN = 8


def _cell(value: Any) -> str:
    """One value of the HTML table: numbers to 6 digits, long lists abridged."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        items = [_cell(v) for v in value[:_SHOWN]]
        more = f", ... ({len(value)} in all)" if len(value) > _SHOWN else ""
        return "[" + ", ".join(items) + more + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {_cell(v)}" for k, v in list(value.items())[:_SHOWN]) + "}"
    return str(value)


class Result(Mapping[str, Any]):
    """The outcome of one API call: a read-only mapping of its JSON document.

    Parameters
    ----------
    doc : mapping of str to object, or callable
        The document: exactly what the command's ``--json`` prints (or the function that
        makes it, called when the document is first read).
    **objects : object
        The live objects the call made (a design model, an inner loop, a design
        result), kept as attributes for ``plot()`` and further work; not part of the
        document.
    """

    #: The command this result is the output of (``workbench model``).
    command: str = ""

    def __init__(self, doc: Mapping[str, Any] | Callable[[], Mapping[str, Any]], **objects: Any):
        self._made = doc
        for name, value in objects.items():
            setattr(self, name, value)

    @property
    def _doc(self) -> dict[str, Any]:
        made = self._made
        if callable(made):
            made = self._made = dict(made())
        return made  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        """The document as plain JSON types: what ``--json`` prints.

        Returns
        -------
        dict
            Numbers, texts, lists and dicts only (arrays as lists, a complex number as
            ``[re, im]``, as :func:`workbench.core.jsonio.to_jsonable` writes them).
        """
        return to_jsonable(self._doc)

    def to_json(self, indent: int | None = 2) -> str:
        """The document as JSON text, as the command line prints it."""
        return json.dumps(self.to_dict(), indent=indent)

    def __getitem__(self, key: str) -> Any:
        return self._doc[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._doc)

    def __len__(self) -> int:
        return len(self._doc)

    def __repr__(self) -> str:
        keys = ", ".join(list(self._doc)[:6]) + (", ..." if len(self._doc) > 6 else "")
        return f"<{type(self).__name__} of {self.command or 'workbench'}: {keys}>"

    def _repr_html_(self) -> str:
        """A two-column table of the document (for Jupyter)."""
        rows = "".join(
            f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
            f"<td style='text-align:left'>{html.escape(_cell(v))}</td></tr>"
            for k, v in self.to_dict().items()
        )
        title = html.escape(f"{type(self).__name__} ({self.command})")
        return f"<table><caption>{title}</caption>{rows}</table>"

"""The one rule for text the regression database keeps, on SQLite and PostgreSQL alike.

SQLite stores any string in any column; PostgreSQL refuses a NUL character in
text, a string longer than a ``VARCHAR(n)``, and both drivers refuse text that
is not valid Unicode (a lone surrogate cannot be encoded as UTF-8). A row one
backend takes and the other refuses could never move between them (an
export, an ``.unstored.json``), so every text a row holds is checked here when
it comes in (command line, parameter file, import file, a record built from
a bag), with the same limits for both backends.
"""

from __future__ import annotations

from typing import Final

from theodolite_comp.errors import InputError

NAME_LENGTH: Final = 128
"""Longest campaign, run, ship, device, calibration id and estimator text (characters)."""


def text_problem(value: str, max_length: int | None = None) -> str | None:
    """Why ``value`` cannot be stored as text by both backends, or None.

    Args:
        value: The text.
        max_length: Its longest allowed length in characters (None: unbounded).
    """
    if max_length is not None and len(value) > max_length:
        return f"expected at most {max_length} characters, got {len(value)}"
    nul = value.find("\0")
    if nul >= 0:
        return f"expected no NUL character, got one at character {nul + 1}"
    try:
        value.encode("utf-8")
    except UnicodeEncodeError as err:
        return f"expected valid Unicode, got a lone surrogate at character {err.start + 1}"
    return None


def check_text(label: str, value: str, max_length: int | None = None) -> str:
    """``value`` when `text_problem` finds nothing, else InputError naming ``label``."""
    problem = text_problem(value, max_length)
    if problem is not None:
        raise InputError(f"{label}: {problem}")
    return value

"""Configured things are dataclasses; their fields' metadata say the rest, once.

A field's ``metadata`` may hold ``help`` (one line), ``choices``, ``range`` (a :class:`Range`)
and ``flag`` (False: not a command-line option). From that, :func:`add_arguments` writes the
argparse options (defaults taken from the dataclass, so they are stated in one place) and
:func:`check_value` checks a value from a TOML file, the command line or the Python API against
the field's type and range, with an error that names the field as the user wrote it (``--lam``
on the command line, ``lam`` in a spec). A range is declared once, on its field.
"""

from __future__ import annotations

import argparse
import math
import unicodedata
from dataclasses import MISSING, Field, dataclass, field, fields

from extlearn.common.errors import ExtlearnError

_TYPES = {"int": int, "float": float, "str": str, "bool": bool, "str | None": str, "int | None": int,
          "tuple[int, ...]": int}
_WHAT = {int: "an integer", float: "a number", str: "a string", bool: "a boolean"}


@dataclass(frozen=True)
class Range:
    """The values a number field takes: ``low``..``high``, each end closed unless marked open.
    ``what`` names the values in the error ("a whole number of windows"); ``says`` replaces
    the whole expectation where the interval is not worth stating ("a positive integer")."""

    low: float
    high: float
    what: str = ""
    low_open: bool = False
    high_open: bool = False
    says: str = ""

    def __contains__(self, value) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def describe(self, kind: type) -> str:
        if self.says:
            return self.says
        what = self.what or _WHAT[kind]
        if not (self.low_open or self.high_open):
            return f"{what} in {self.low}..{self.high:,}" if kind is int else f"{what} in {self.low:g}..{self.high:g}"
        return f"{what} in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high_open else ']'}"


def option(default=MISSING, help: str = "", choices=None, flag: bool = True, range: Range | None = None, **kw) -> Field:
    """A dataclass field with its documentation (and its range, checked by check_value)."""
    meta = {"help": help, "choices": tuple(choices) if choices else None, "flag": flag, "range": range}
    return field(default=default, metadata=meta, **kw) if default is not MISSING else field(metadata=meta, **kw)


def _base(f: Field) -> type:
    try:
        return _TYPES[str(f.type)]
    except KeyError:
        raise TypeError(f"{f.name}: field type {f.type!r} has no command-line form") from None


def add_arguments(parser: argparse.ArgumentParser, cls, skip=(), required=()) -> None:
    """One option per field of ``cls`` (``--field-name``), except ``skip`` and those with
    ``flag=False``; ``required`` are required even where the dataclass has a default."""
    for f in fields(cls):
        if f.name in skip or not f.metadata.get("flag", True):
            continue
        name = "--" + f.name.replace("_", "-")
        kind = _base(f)
        has_default = f.default is not MISSING
        help_text = f.metadata.get("help", "")
        if kind is bool:
            parser.add_argument(name, action=argparse.BooleanOptionalAction, default=f.default,
                                help=f"{help_text} (default: %(default)s)")
            continue
        kw = {"type": kind,
              "help": help_text + (" (default: %(default)s)" if has_default and f.default is not None else "")}
        if str(f.type).startswith("tuple["):
            kw["nargs"] = "+"
        if f.metadata.get("choices"):
            kw["choices"] = f.metadata["choices"]
        if has_default and f.name not in required:
            kw["default"] = f.default
        else:
            kw["required"] = True
        parser.add_argument(name, **kw)


def from_namespace(cls, ns: argparse.Namespace, **extra):
    """An instance of ``cls`` from the parsed options (fields without an option from ``extra``)."""
    values = {f.name: tuple(v) if isinstance(v := getattr(ns, f.name), list) else v
              for f in fields(cls) if hasattr(ns, f.name)}
    values.update(extra)
    return cls(**values)


def check_value(cls, name: str, value, where: str = ""):
    """``value`` as field ``name`` of ``cls`` accepts it, else a one-line error naming ``where``
    (a file, or what the settings are; "" where the caller names it)."""
    at = f"{where}: " if where else ""
    f = next((f for f in fields(cls) if f.name == name), None)
    if f is None:
        raise ExtlearnError(f"{at}unknown setting {name!r}")
    kind = _base(f)
    optional = "None" in str(f.type)
    if value is None and optional:
        return value
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, bool) != (kind is bool) or not isinstance(value, kind):
        raise ExtlearnError(f"{at}{name} must be {_WHAT[kind]}, not {value!r}")
    if kind is float and not math.isfinite(value):
        raise ExtlearnError(f"{at}{name} must be a finite number, not {value!r}")
    choices = f.metadata.get("choices")
    if choices and value not in choices:
        raise ExtlearnError(f"{at}{name} {value!r}: expected one of {', '.join(map(str, choices))}")
    bounds = f.metadata.get("range")
    if bounds is not None and value not in bounds:  # named as the setting alone: the same line from every source
        raise ExtlearnError(f"{value!r}: expected {bounds.describe(kind)}", setting=name)
    return value


MAX_WORDS = 500  # characters of an instruction given by a user (the text encoders read at most 32 tokens)


def check_words(text, where: str) -> str:
    """An instruction from a user: a non-empty string of at most MAX_WORDS characters, one line
    of Unicode text: no lone surrogates, and no control or line-separator characters (NUL,
    tabs, newlines, ANSI escapes, BEL ...) except the plain space. The one check of every
    instruction: ``--text``, pairs files, grid specs and LEARN's instruction file."""
    if not isinstance(text, str) or not text.strip():
        raise ExtlearnError(f"{where}: expected words, not {text!r:.80}")
    if len(text) > MAX_WORDS:
        raise ExtlearnError(f"{where}: {len(text)} characters; at most {MAX_WORDS}")
    for i, ch in enumerate(text):
        cat = unicodedata.category(ch)
        if cat in ("Cc", "Cs", "Zl", "Zp") or (cat == "Cf" and ch != "\u200d"):
            what = "a lone surrogate (not Unicode text)" if cat == "Cs" else f"control character U+{ord(ch):04X}"
            raise ExtlearnError(f"{where}: {what} at character {i + 1}; expected one line of words")
    return text.strip()

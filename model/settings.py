"""One settings dataclass per command: argparse flags and TOML keys generated from its fields.

A field declares itself once, with `setting(default, help=...)`; `add_flags` gives it a flag
(`--name-with-dashes` unless `flag=` names another), `toml_keys` / `check_toml` give it a TOML key
(its own name), and `given_flags` returns the flags that were given, for the caller to lay over
the TOML table (flags win). A field marked `internal=True` has neither (derived or test-only fields).

    @dataclass(frozen=True)
    class LiveConfig:
        hop: int = setting(1, help="model frames per window", bounds=(1, 16))

`validate(self)` in `__post_init__` checks each value against the field's annotation (TOML has no
schema of its own: a string where a number belongs is a one-line error naming the key), its
`choices` and its `bounds`.
`renamed_flag` keeps an old flag name working, with a one-line warning naming the new one; a
field's `renamed=("--old",)` adds those aliases right after its flag.

A command without a settings file (every one but `umsd live`) calls `add_flags(p, cls, toml=False)`:
each flag then carries its field's default and argparse checks its choices, as a hand-written flag
would; `positional`, `required`, `nargs` and `group` (a mutually exclusive group, by name) cover
the rest of what those commands' flags need. Each command module names its dataclass `SETTINGS`
(tests/test_settings.py: the parser's flags are the dataclass's fields, for every command).

Here in model/ (not runtime/) because the model's commands (train, distill, transfer, eval) use
`renamed_flag` too, and model/ imports nothing from runtime/.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import types
import typing
from typing import Any

_MISSING = dataclasses.MISSING


def setting(default: Any = _MISSING, *, help: str = "", flag: str | None = None, metavar: str | None = None,
            choices: tuple | None = None, bounds: tuple | None = None, action: str | None = None,
            internal: bool = False, default_factory: Any = _MISSING, renamed: tuple[str, ...] = (),
            positional: bool = False, required: bool = False, nargs: str | None = None,
            group: str | None = None) -> Any:
    """A dataclass field with what its flag and TOML key need.

    action: None (takes a value), "append" (repeatable, a list), "store_true" / "store_false"
    (a switch; for store_false name the flag, e.g. flag="--no-ground"). bounds=(lo, hi) is a
    closed range [lo, hi]; a bound may be None. renamed: old flag names kept as deprecated aliases."""
    meta = {"help": help, "flag": flag, "metavar": metavar, "choices": choices, "bounds": bounds,
            "action": action, "internal": internal, "renamed": tuple(renamed), "positional": positional,
            "required": required, "nargs": nargs, "group": group}
    if default_factory is not _MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _fields(cls) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if not f.metadata.get("internal")]


def flag_of(f: dataclasses.Field) -> str:
    if f.metadata.get("positional"):
        return f.name
    return f.metadata.get("flag") or "--" + f.name.replace("_", "-")


def flags_of(cls) -> dict[str, str]:
    """Every option string the fields generate (aliases included; a positional by its name) -> its field."""
    out = {}
    for f in _fields(cls):
        out[flag_of(f)] = f.name
        out.update((old, f.name) for old in f.metadata.get("renamed", ()))
    return out


def toml_keys(cls) -> set[str]:
    return {f.name for f in _fields(cls)}


def _scalar(hint) -> type | None:
    """The argparse `type` for a field's annotation: int | None -> int, list[str] -> str, bool -> None."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and len(args) == 1:
        return _scalar(args[0])
    if typing.get_origin(hint) is list:
        return _scalar(args[0]) if args else str
    return hint if hint in (int, float, str) else None


def add_flags(p: argparse.ArgumentParser, cls, toml: bool = True) -> None:
    """One flag per field. toml=True: every flag defaults to None, so `given_flags` can tell "not
    given" apart and lay the flags over the TOML table (validate checks the choices). toml=False:
    the field's default and choices go to argparse itself."""
    hints = typing.get_type_hints(cls)
    groups: dict = {}  # name -> its mutually exclusive group
    for f in _fields(cls):
        m = f.metadata
        kw: dict = {"help": m.get("help") or None}
        if not m.get("positional"):
            kw["dest"] = f.name
        if toml:
            kw["default"] = None
        elif f.default is not _MISSING:
            kw["default"] = f.default
        elif f.default_factory is not _MISSING:
            kw["default"] = f.default_factory()
        if m.get("action") in ("store_true", "store_false"):
            kw["action"] = m["action"]
        else:
            scalar = _scalar(hints[f.name])
            if scalar in (int, float) or toml:
                kw["type"] = scalar or str
            for key in ("metavar", "nargs") + (() if toml else ("choices",)):
                if m.get(key) is not None:
                    kw[key] = m[key]
            if m.get("action") == "append":
                kw["action"] = "append"
        if m.get("required"):
            kw["required"] = True
        if m.get("group") and m["group"] not in groups:
            groups[m["group"]] = p.add_mutually_exclusive_group()
        (groups[m["group"]] if m.get("group") else p).add_argument(flag_of(f), **kw)
        alias = {k: kw[k] for k in ("type", "metavar", "choices") if k in kw}
        for old in m.get("renamed", ()):
            renamed_flag(p, old, flag_of(f), dest=f.name, **alias)


def _type_ok(v, hint) -> bool:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(v, a) for a in args)
    if hint is type(None):
        return v is None
    if hint is bool:
        return isinstance(v, bool)
    if hint is int:
        return isinstance(v, int) and not isinstance(v, bool)
    if hint is float:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if hint is str:
        return isinstance(v, str)
    if origin is list:
        return isinstance(v, (list, tuple)) and (not args or all(_type_ok(x, args[0]) for x in v))
    if origin is dict or hint is dict:
        return isinstance(v, dict)
    return True


def _type_name(hint) -> str:
    return str(hint).replace("typing.", "").replace("<class '", "").replace("'>", "")


def validate(obj) -> None:
    """Each field's value against its annotation, choices and bounds -> ValueError, one line."""
    hints = typing.get_type_hints(type(obj))
    for f in _fields(type(obj)):
        v, m = getattr(obj, f.name), f.metadata
        if not _type_ok(v, hints[f.name]):
            raise ValueError(f"{f.name} must be {_type_name(hints[f.name])}, got {v!r}")
        if v is None:
            continue
        if m.get("choices") is not None and v not in m["choices"]:
            raise ValueError(f"{f.name} must be one of {', '.join(map(str, m['choices']))}, got {v!r}")
        if m.get("bounds") is not None:
            lo, hi = m["bounds"]
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                raise ValueError(f"{f.name} must be in [{'-inf' if lo is None else lo}, "
                                 f"{'inf' if hi is None else hi}], got {v!r}")


def check_toml(cls, d: dict, where: str) -> dict:
    """The keys of a TOML table against the fields: an unknown key is a one-line error naming it."""
    known = toml_keys(cls)
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(known))}")
    return dict(d)


def given_flags(cls, args: argparse.Namespace) -> dict:
    """The fields whose flags were given on the command line (not None)."""
    return {f.name: getattr(args, f.name) for f in _fields(cls) if getattr(args, f.name, None) is not None}


class _Renamed(argparse.Action):
    def __init__(self, option_strings, dest, new_flag: str, **kw):
        self.new_flag = new_flag
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog}: {option_string} is deprecated, use {self.new_flag}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def renamed_flag(p: argparse.ArgumentParser, old: str, new: str, dest: str, **kw) -> None:
    """Keep `old` working as an alias of `new` (same dest, type and choices), with one warning line."""
    kw.pop("help", None)
    kw.pop("default", None)
    p.add_argument(old, dest=dest, action=_Renamed, new_flag=new, default=argparse.SUPPRESS,
                   help=f"deprecated alias of {new}", **kw)

"""Overrides and introspection of the environment config (:mod:`.config`): ``section.field`` keys.

* Keys: ``section.field``, or a bare ``field`` where exactly one section has it
  (:func:`qualified_name`); an unknown key names the nearest ones.
* Values: ``--set field=TEXT`` is parsed as a Python literal or ``true`` / ``false``
  (:func:`parse_value`), then checked against the field's declared type (:func:`coerce_field`) and
  by the section's own checks (:func:`with_overrides` builds a new config).
* Introspection for ``asteroid-gnc fields`` and the reports: every field with its value and the
  description written beside it (:func:`describe_fields`, :func:`field_docs`), the fields a config
  changes from its preset (:func:`changed_fields`, :func:`preset_label`).
"""

from __future__ import annotations

import ast
import dataclasses

from .config import SECTIONS, EnvConfig, _err, _finite, _is_number, make_config


def _field_index() -> dict[str, list[str]]:
    """{field: the sections that have a field of that name}."""
    idx: dict[str, list[str]] = {}
    for sec, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            idx.setdefault(f.name, []).append(sec)
    return idx


def field_names() -> list[str]:
    """All overridable fields as ``section.field``."""
    return [f"{s}.{f.name}" for s, c in SECTIONS.items() for f in dataclasses.fields(c)]


def field_docs(cls) -> dict[str, str]:
    """{field: its description} of a config dataclass, from its source: the comment on the field's line
    (the environment's sections) or the string literal after it (``PPOConfig``)."""
    import inspect
    import io
    import textwrap
    import tokenize

    src = textwrap.dedent(inspect.getsource(cls))
    comments = {}
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    body = ast.parse(src).body[0].body
    out = {}
    for i, node in enumerate(body):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            text = comments.get(node.end_lineno, "")
            nxt = body[i + 1] if i + 1 < len(body) else None
            if not text and isinstance(nxt, ast.Expr) and isinstance(getattr(nxt, "value", None), ast.Constant):
                text = " ".join(str(nxt.value.value).split())
            out[node.target.id] = text
    return out


def describe_fields(preset: str = "paper") -> list[tuple[str, object, str]]:
    """(``section.field``, its value in ``preset``, description) of every environment field."""
    cfg = make_config(preset)
    return [
        (f"{s}.{f.name}", getattr(getattr(cfg, s), f.name), field_docs(c).get(f.name, ""))
        for s, c in SECTIONS.items()
        for f in dataclasses.fields(c)
    ]


def changed_fields(cfg: EnvConfig, preset: str | None = None) -> dict:
    """{``section.field``: value} of the fields where ``cfg`` differs from its preset (or ``preset``)."""
    base = make_config(preset or cfg.preset)
    return {
        f"{s}.{f.name}": getattr(getattr(cfg, s), f.name)
        for s in SECTIONS
        for f in dataclasses.fields(SECTIONS[s])
        if getattr(getattr(cfg, s), f.name) != getattr(getattr(base, s), f.name)
    }


def preset_label(cfg: EnvConfig) -> str:
    """``paper``, or ``paper (overridden: asteroid.srp_max_ms2=1e-05, ...)`` where fields differ from
    the preset (the numeric type ``sim.dtype`` excepted: it is reported on its own)."""
    ch = {k: v for k, v in changed_fields(cfg).items() if k != "sim.dtype"}
    if not ch:
        return cfg.preset
    return f"{cfg.preset} (overridden: {', '.join(f'{k}={v!r}' for k, v in ch.items())})"


def parse_value(text: str):
    """Parse a CLI override value: a Python literal (number, tuple, bool, None), ``true`` / ``false``
    in any case, or a bare string (checked against the field's type by :func:`with_overrides`)."""
    t = text.strip()
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    try:
        return ast.literal_eval(t)
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return text


def _to_tuple(value):
    return tuple(_to_tuple(v) if isinstance(v, (list, tuple)) else v for v in value)


def _leaves(value):
    for v in value:
        if isinstance(v, (list, tuple)):
            yield from _leaves(v)
        else:
            yield v


def coerce_field(sec: str, name: str, ftype: str, value):
    """An override value checked against its field's declared type at entry: booleans accept
    True/False, 1/0 and the text true/false/1/0 (any case); number fields convert number-like text;
    tuple fields hold finite numbers only. Non-finite numbers are refused by the section's checks."""
    if ftype == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
            return value.strip().lower() in ("true", "1")
        raise _err(sec, name, value, "expected true or false (or 1 / 0)")
    if ftype == "float":
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                raise _err(sec, name, value, "expected a finite number") from None
        if not _is_number(value):
            raise _err(sec, name, value, "expected a finite number (no bool or text)")
        return value
    if ftype.startswith("tuple"):
        if value is None and "None" in ftype:
            return None
        if not isinstance(value, (list, tuple)):
            raise _err(sec, name, value, "expected a tuple of numbers, e.g. (1.0, 2.0)")
        if any(_finite(v) is None for v in _leaves(value)):
            raise _err(sec, name, value, "expected a tuple of finite numbers (no inf, NaN, bool or text)")
        return _to_tuple(value)
    return value


def _unknown(key: str) -> ValueError:
    import difflib

    names = field_names()
    near = difflib.get_close_matches(key, names + [n.split(".", 1)[1] for n in names], n=3)
    hint = f"; did you mean {', '.join(near)}?" if near else ""
    return ValueError(f"unknown config field {key!r}{hint} ('asteroid-gnc fields' lists them)")


def qualified_name(key: str) -> str:
    """``section.field`` of an override key ``field`` (if unique) or ``section.field``; ValueError
    for an unknown or ambiguous name."""
    if not isinstance(key, str):
        raise _unknown(repr(key))
    if "." in key:
        sec, name = key.split(".", 1)
        if sec not in SECTIONS or name not in {f.name for f in dataclasses.fields(SECTIONS[sec])}:
            raise _unknown(key)
        return key
    secs = _field_index().get(key)
    if not secs:
        raise _unknown(key)
    if len(secs) > 1:
        raise ValueError(f"config field {key!r} is ambiguous; use one of {', '.join(s + '.' + key for s in secs)}")
    return f"{secs[0]}.{key}"


def with_overrides(cfg: EnvConfig, overrides: dict) -> EnvConfig:
    """Return ``cfg`` with fields replaced; keys ``field`` (if unique) or ``section.field``."""
    per_sec: dict[str, dict] = {}
    for key, value in overrides.items():
        sec, name = qualified_name(key).split(".", 1)
        ftype = next(f.type for f in dataclasses.fields(SECTIONS[sec]) if f.name == name)
        per_sec.setdefault(sec, {})[name] = coerce_field(sec, name, str(ftype), value)
    changes = {sec: dataclasses.replace(getattr(cfg, sec), **kv) for sec, kv in per_sec.items()}
    return dataclasses.replace(cfg, **changes)

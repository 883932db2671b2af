"""Markdown reference of every case-file key, rendered from the case models.

:func:`case_reference` walks the pydantic case model of each solver
(:data:`smcsim.io.schema.SOLVER_CASES`) and writes one section per solver: the case's
top-level keys, then one Markdown table per TOML table (a sub-model field), array of
tables (a list of sub-models) and member of a discriminated union (one table per
``model = "..."`` or ``kind = "..."``). Each key gets its name, a readable type (from the
annotation: ``float > 0`` from ``Gt``/``Ge``/``Lt``/``Le`` metadata, ``"a" | "b"`` from
``Literal``, ``[float, float, float]`` from tuples, ``table``, ``optional`` for ``... |
None``), its default as TOML and its ``Field(description=...)``; a table's text is the
docstring of its model class. The walk reads only the models, so a new field, a new
registered friction law or a new mold shape appears without a change here. The output is
deterministic: solvers in the order of ``SOLVER_CASES``, keys in field order, union
members in the order of the union.

``docs/case-reference.md`` is this output; regenerate it with::

    python -m smcsim.io.case_reference > docs/case-reference.md
"""

from __future__ import annotations

import inspect
import json
import math
import re
import sys
import tomllib
import warnings
from dataclasses import dataclass
from decimal import Decimal
from importlib import resources
from types import NoneType, UnionType
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import annotated_types
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from smcsim.io.schema import BUILTIN_CASES, SOLVER_CASES, builtin_case_names, load_case

__all__ = ["REGENERATE", "builtin_cases", "case_reference", "case_table", "main"]

REGENERATE = "python -m smcsim.io.case_reference > docs/case-reference.md"
"""The command that writes ``docs/case-reference.md``."""


# -- annotations --------------------------------------------------------------------------------


def _unwrap(annotation: Any) -> tuple[Any, list[Any]]:
    """``annotation`` without ``Annotated``, and its metadata flattened (the metadata of a
    ``FieldInfo`` in ``Annotated`` included, the ``FieldInfo`` itself kept for its
    discriminator)."""
    metadata: list[Any] = []
    while get_origin(annotation) is Annotated:
        annotation, *extra = get_args(annotation)
        for item in extra:
            metadata.append(item)
            if isinstance(item, FieldInfo):
                metadata.extend(item.metadata)
    return annotation, metadata


def _union_args(annotation: Any) -> tuple[Any, ...] | None:
    """The members of a union annotation, or None when it is not a union."""
    if get_origin(annotation) in (Union, UnionType):
        return get_args(annotation)
    return None


def _is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _models(annotation: Any) -> list[type[BaseModel]] | None:
    """The model classes of a model or a union of models (``None`` members dropped), or
    None when ``annotation`` is anything else."""
    annotation, _ = _unwrap(annotation)
    members = _union_args(annotation)
    candidates = [annotation] if members is None else [m for m in members if m is not NoneType]
    unwrapped = [_unwrap(member)[0] for member in candidates]
    if unwrapped and all(_is_model(member) for member in unwrapped):
        return unwrapped
    return None


def _discriminator(field: FieldInfo | None, metadata: list[Any], members: list[type]) -> str | None:
    """The key that tells the members of a union of models apart: the declared
    ``discriminator`` (of the field or of ``Field`` in ``Annotated``), else the one key that
    every member has as a ``Literal``."""
    declared = [field.discriminator] if field is not None else []
    declared += [item.discriminator for item in metadata if isinstance(item, FieldInfo)]
    for name in declared:
        if isinstance(name, str):
            return name
    for name in members[0].model_fields:
        if all(
            name in member.model_fields
            and get_origin(_unwrap(member.model_fields[name].annotation)[0]) is Literal
            for member in members
        ):
            return name
    return None


def _tag(member: type[BaseModel], key: str | None) -> str:
    """``key = "value"`` naming one member of a discriminated union (its class name when
    the union has no discriminator)."""
    if key is None:
        return member.__name__
    literal = get_args(_unwrap(member.model_fields[key].annotation)[0])
    return f"{key} = " + " | ".join(_toml(value) for value in literal)


# -- text ---------------------------------------------------------------------------------------


def _scientific(value: float) -> tuple[str, int]:
    """The shortest mantissa (text) and the exponent of ``value``: 7.2e10 -> ("7.2", 10)."""
    mantissa, exponent = format(Decimal(repr(value)).normalize(), "e").split("e")
    return mantissa, int(exponent)


def _plain(value: float) -> bool:
    """Whether ``value`` reads best without an exponent."""
    return value == 0.0 or 1e-3 <= abs(value) < 1e5


def _number(value: float | int) -> str:
    """A bound as it reads best: ``0``, ``0.5``, ``1000``, ``1e5``, ``1e-2``."""
    if isinstance(value, int):
        return str(value)
    if _plain(value):
        return str(int(value)) if value.is_integer() else repr(value)
    mantissa, exponent = _scientific(value)
    return f"{mantissa}e{exponent}"


def _bounds(metadata: list[Any]) -> str:
    """``> 0``, ``in [1, 100000]`` from the Gt/Ge/Lt/Le (or Interval) metadata."""
    lower = upper = None
    for item in metadata:
        for attribute, side, closed in (("gt", 0, False), ("ge", 0, True),
                                        ("lt", 1, False), ("le", 1, True)):  # fmt: skip
            bound = getattr(item, attribute, None)
            if isinstance(item, annotated_types.BaseMetadata | FieldInfo) and bound is not None:
                if side == 0:
                    lower = (bound, closed)
                else:
                    upper = (bound, closed)
    if lower and upper:
        return (f" in {'[' if lower[1] else '('}{_number(lower[0])}, "
                f"{_number(upper[0])}{']' if upper[1] else ')'}")  # fmt: skip
    if lower:
        return f" {'>=' if lower[1] else '>'} {_number(lower[0])}"
    if upper:
        return f" {'<=' if upper[1] else '<'} {_number(upper[0])}"
    return ""


def _lengths(metadata: list[Any], unit: str = "entr") -> str:
    """``, at least 2 entries`` (``unit = "character"``: ``, non-empty``) from MinLen/MaxLen
    metadata."""
    low = next((m.min_length for m in metadata if isinstance(m, annotated_types.MinLen)), None)
    high = next((m.max_length for m in metadata if isinstance(m, annotated_types.MaxLen)), None)

    def count(n: int) -> str:
        if unit == "entr":
            return f"{n} {'entry' if n == 1 else 'entries'}"
        return f"{n} {unit}{'' if n == 1 else 's'}"

    if low == 1 and high is None and unit != "entr":
        return ", non-empty"
    if low and high is not None:
        return f", {count(low)} to {count(high)}"
    if low:
        return f", at least {count(low)}"
    if high is not None:
        return f", at most {count(high)}"
    return ""


def _type(annotation: Any, metadata: list[Any] = ()) -> str:
    """A readable type: ``float > 0``, ``int in [1, 100000]``, ``"a" | "b"``,
    ``[float, float, float]``, ``[float, ...]``, ``table of float``, ``table``."""
    inner, extra = _unwrap(annotation)
    metadata = [*metadata, *extra]
    members = _union_args(inner)
    if members is not None:
        return " | ".join(_type(member) for member in members if member is not NoneType)
    origin = get_origin(inner)
    if origin is Literal:
        return " | ".join(_toml(value) for value in get_args(inner))
    if inner is bool:
        return "bool"
    if inner in (int, float):
        return inner.__name__ + _bounds(metadata)
    if inner is str:
        pattern = next((getattr(m, "pattern", None) for m in metadata
                        if getattr(m, "pattern", None)), None)  # fmt: skip
        text = "str" if pattern is None else f"str matching `{pattern}`"
        return text + _lengths(metadata, "character")
    if origin in (list, tuple, set, frozenset):
        args = get_args(inner)
        if origin is tuple and args and args[-1] is not Ellipsis:
            return "[" + ", ".join(_type(arg) for arg in args) + "]"
        item = _type(args[0]) if args else "any"
        return f"[{item}, ...]" + _lengths(metadata)
    if origin is dict:
        args = get_args(inner)
        return "table of " + (_type(args[1]) if len(args) == 2 else "any")
    if _is_model(inner):
        return "table"
    if inner is Any:
        return "any"
    return getattr(inner, "__name__", str(inner))


def _toml(value: Any) -> str:
    """``value`` as a TOML value (strings quoted, ``true``/``false``, ``inf``, arrays,
    inline tables; ``None`` entries of tables left out, as TOML has no null)."""
    if isinstance(value, BaseModel):
        value = value.model_dump(mode="python")
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        if _plain(value):
            return repr(value)
        mantissa, exponent = _scientific(value)
        return f"{mantissa if '.' in mantissa else mantissa + '.0'}e{exponent}"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(item) for item in value) + "]"
    if isinstance(value, dict):
        items = [f"{_key(k)} = {_toml(v)}" for k, v in value.items() if v is not None]
        return "{ " + ", ".join(items) + " }" if items else "{}"
    return json.dumps(str(value))


def _key(name: object) -> str:
    return str(name) if re.fullmatch(r"[A-Za-z0-9_-]+", str(name)) else json.dumps(str(name))


_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")


def _role(match: re.Match[str]) -> str:
    """A reST cross reference as a code span (``~`` keeps the last name only)."""
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"


def _prose(docstring: str | None) -> str:
    """A docstring as Markdown: reST roles and double-backtick literals as code spans,
    wrapped lines joined into paragraphs, an indented block after ``::`` as a code block."""
    if not docstring:
        return ""
    text = _ROLE.sub(_role, inspect.cleandoc(docstring)).replace("``", "`")
    blocks: list[str] = []
    paragraph: list[str] = []
    code: list[str] = []
    for line in text.splitlines():
        indented = line.startswith((" ", "\t"))
        if code and (indented or not line.strip()):
            code.append(line)
            continue
        if code:
            blocks.append("```\n" + inspect.cleandoc("\n".join(code)) + "\n```")
            code = []
        if paragraph and (not line.strip() or (indented and paragraph[-1].endswith("::"))):
            blocks.append(" ".join(paragraph))
            paragraph = []
        if indented and blocks and blocks[-1].endswith("::"):
            blocks[-1] = blocks[-1][:-1]
            code.append(line)
        elif line.strip():
            paragraph.append(line.strip())
    if code:
        blocks.append("```\n" + inspect.cleandoc("\n".join(code)) + "\n```")
    if paragraph:
        blocks.append(" ".join(paragraph))
    return "\n\n".join(blocks)


def _cell(text: str) -> str:
    """``text`` for a Markdown table cell (pipes escaped, one line)."""
    return text.replace("|", "\\|").replace("\n", " ")


def _code(text: str) -> str:
    return f"`{text}`" if text else ""


def _own_doc(cls: type) -> str | None:
    return cls.__dict__.get("__doc__")


def _defines_fields(base: type) -> bool:
    """Whether model class ``base`` declares case keys of its own (not only class
    variables)."""
    own = inspect.get_annotations(base)
    return any(name in base.model_fields for name in own)


def _documented_bases(cls: type, skip: set[type]) -> list[type]:
    """Base model classes of ``cls`` (not pydantic's own, not in ``skip``) that declare
    keys and have their own docstring."""
    return [
        base
        for base in cls.__mro__[1:]
        if _is_model(base)
        and not base.__module__.startswith("pydantic")
        and base not in skip
        and _own_doc(base)
        and _defines_fields(base)
    ]


def _common_base(members: list[type[BaseModel]]) -> type | None:
    """The nearest documented model class, declaring keys, that every member derives
    from."""
    for base in _documented_bases(members[0], set()):
        if all(issubclass(member, base) for member in members):
            return base
    return None


def _moved(model: type) -> str:
    """A sentence naming the keys that moved (a ``moved`` mapping of old key to new place
    on the model class), or ``""``."""
    moved = getattr(model, "moved", None)
    if not isinstance(moved, dict) or not moved:
        return ""
    pairs = ", ".join(f"`{old}` -> `{new}`" for old, new in sorted(moved.items()))
    return f"Keys that moved (a case using the old key is refused, naming the new place): {pairs}."


# -- the walk -----------------------------------------------------------------------------------

_MISSING = object()


@dataclass(frozen=True)
class _Table:
    """One TOML table to document: its dotted ``path``, whether it is an array of tables,
    its model class, the instance whose values are its defaults (None: the class
    defaults), the union tag naming it (``model = "..."``) and the condition inherited from
    an enclosing union member."""

    path: tuple[str, ...]
    array: bool
    model: type[BaseModel]
    instance: BaseModel | None
    tag: str = ""
    context: str = ""
    shared_base: type | None = None

    def heading(self) -> str:
        name = ".".join(_key(part) for part in self.path)
        text = f"[[{name}]]" if self.array else f"[{name}]"
        if self.tag:
            text += f" {self.tag}"
        if self.context:
            text += f" (with {self.context})"
        return text


def _field_default(table: _Table, name: str, field: FieldInfo) -> Any:
    """The default of key ``name`` of ``table``: the value in the table's default instance
    where it has one, else the field's default (``_MISSING`` if the key is required)."""
    if table.instance is not None:
        return getattr(table.instance, name)
    if field.is_required():
        return _MISSING
    return field.get_default(call_default_factory=True, validated_data={})


def _strip_optional(annotation: Any) -> tuple[Any, bool]:
    """``annotation`` without a ``None`` member, and whether it had one."""
    inner, _ = _unwrap(annotation)
    members = _union_args(inner)
    if members is None or NoneType not in members:
        return annotation, False
    rest = tuple(member for member in members if member is not NoneType)
    return (rest[0] if len(rest) == 1 else Union[rest]), True  # noqa: UP007


def _list_item(annotation: Any) -> Any | None:
    """The item annotation of a list (or a homogeneous tuple) annotation."""
    inner, _ = _unwrap(annotation)
    origin = get_origin(inner)
    args = get_args(inner)
    if origin is list and args:
        return args[0]
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        return args[0]
    return None


def _rows_and_children(table: _Table) -> tuple[list[tuple[str, str, str, str]], list[_Table]]:
    """The rows (key, type, default, description) of ``table`` and its sub-tables in
    field order."""
    rows: list[tuple[str, str, str, str]] = []
    children: list[_Table] = []
    context = table.context
    if table.tag:
        here = ".".join(table.path)
        context = ", ".join(filter(None, [context, f"{here}.{table.tag}"]))
    for name, field in table.model.model_fields.items():
        default = _field_default(table, name, field)
        annotation, optional = _strip_optional(field.annotation)
        description = field.description or ""
        path = (*table.path, name)
        models = _models(annotation)
        item = _list_item(annotation)
        item_models = _models(item) if item is not None else None
        if models is not None:
            instance = default if isinstance(default, BaseModel) else None
            if len(models) == 1:
                kind = "table"
                shown = "unset" if default is None else ""
                children.append(_Table(path, False, models[0], instance, context=context))
            else:
                key = _discriminator(field, _unwrap(annotation)[1], models)
                tags = [_tag(member, key) for member in models]
                kind = "table, one of " + "; ".join(f"`{tag}`" for tag in tags)
                shown = "unset" if default is None else ""
                if isinstance(default, BaseModel) and key is not None:
                    shown = _code(f"{key} = {_toml(getattr(default, key))}")
                base = _common_base(models)
                for member, tag in zip(models, tags, strict=True):
                    own = instance if type(instance) is member else None
                    children.append(_Table(path, False, member, own, tag, context, base))
            type_text = kind + (", optional" if optional else "")
        elif item_models is not None:
            count = len(default) if isinstance(default, list | tuple) else 0
            shown = "none" if count == 0 else f"{count} table{'s' if count > 1 else ''}"
            if default is _MISSING:
                shown = "required"
            if len(item_models) == 1:
                type_text = "array of tables"
                children.append(_Table(path, True, item_models[0], None, context=context))
            else:
                key = _discriminator(None, _unwrap(item)[1], item_models)
                tags = [_tag(member, key) for member in item_models]
                type_text = "array of tables, each one of " + "; ".join(f"`{t}`" for t in tags)
                base = _common_base(item_models)
                for member, tag in zip(item_models, tags, strict=True):
                    children.append(_Table(path, True, member, None, tag, context, base))
            type_text += _lengths(field.metadata) + (", optional" if optional else "")
        else:
            type_text = _type(annotation, field.metadata)
            if optional:
                type_text += ", optional"
            if default is _MISSING:
                shown = "required"
            elif default is None:
                shown = "unset"
            else:
                shown = _code(_toml(default))
        rows.append((_code(_key(name)), _code(type_text) if "`" not in type_text else type_text,
                     shown, description))  # fmt: skip
    return rows, children


def _render_table(table: _Table, level: int, out: list[str]) -> list[_Table]:
    """Append ``table``'s heading, text and key table to ``out``; return its sub-tables."""
    out.append(f"{'#' * level} `{table.heading()}`")
    out.append("")
    texts = [_prose(_own_doc(table.model))]
    skip = {table.shared_base} if table.shared_base is not None else set()
    for base in _documented_bases(table.model, skip):
        texts.append(f"From `{base.__name__}`: " + _prose(_own_doc(base)))
    texts.append(_moved(table.model))
    for text in filter(None, texts):
        out.extend([text, ""])
    rows, children = _rows_and_children(table)
    if rows:
        out.append("| key | type | default | description |")
        out.append("|---|---|---|---|")
        out.extend("| " + " | ".join(_cell(cell) for cell in row) + " |" for row in rows)
        out.append("")
    return children


def _walk(children: list[_Table], level: int, out: list[str]) -> None:
    """Append the sub-tables ``children`` and, depth first, theirs; a discriminated union
    gets one heading naming its members before the first of them."""
    done: set[tuple[tuple[str, ...], bool]] = set()
    for child in children:
        if child.tag and (child.path, child.array) not in done:
            done.add((child.path, child.array))
            members = [c for c in children if (c.path, c.array) == (child.path, child.array)]
            name = ".".join(_key(part) for part in child.path)
            head = f"[[{name}]]" if child.array else f"[{name}]"
            suffix = f" (with {child.context})" if child.context else ""
            out.extend([f"{'#' * level} `{head}`{suffix}", ""])
            tags = ", ".join(f"`{member.tag}`" for member in members)
            out.extend([f"One of {len(members)} tables, chosen by {tags}.", ""])
            if child.shared_base is not None:
                out.extend([_prose(_own_doc(child.shared_base)), ""])
        _walk(_render_table(child, level, out), level, out)


def case_reference() -> str:
    """Markdown reference of every solver's case file, from :data:`SOLVER_CASES`: one
    section per solver (in the dictionary's order) with a table of keys per TOML table."""
    out = [
        "# Case-file reference",
        "",
        f"Generated from the case models in `smcsim.io.schema` by `{REGENERATE}`; "
        "do not edit it by hand (`tests/test_docs.py` checks that it is current).",
        "",
        "A case file is TOML; `solver` chooses the section below. Every key may be left "
        "out unless its default says `required`; `unset` means that the key is absent by "
        "default (TOML has no null) and `optional` that it may stay absent. Types: "
        '`float > 0`, `int in [1, 100000]` (bounds), `"a" | "b"` (one of these strings), '
        "`[float, float, float]` (an array of three numbers), `[float, ...]` (an array of "
        "any length), `table` (a `[table]` of its own, described below), `table of float` "
        "(an inline table of names to numbers). A table that is one of several kinds is "
        'documented once per kind (`[friction] model = "hydrodynamic"`, ...). `smcsim check '
        "CASE` prints a case with every default filled in; `smcsim new NAME --solver "
        "SOLVER` writes a commented example.",
        "",
        "Solvers: " + ", ".join(f"[`{name}`](#solver--{name})" for name in SOLVER_CASES) + ".",
        "",
    ]
    for solver, model in SOLVER_CASES.items():
        out.extend([f'## solver = "{solver}"', ""])
        for text in (_prose(_own_doc(model)), _moved(model)):
            if text:
                out.extend([text, ""])
        rows, children = _rows_and_children(_Table((), False, model, None))
        out.extend(["### Top-level keys", ""])
        out.append("| key | type | default | description |")
        out.append("|---|---|---|---|")
        out.extend("| " + " | ".join(_cell(cell) for cell in row) + " |" for row in rows)
        out.append("")
        _walk(children, 3, out)
    return "\n".join(out).rstrip("\n") + "\n"


# -- the built-in cases -------------------------------------------------------------------------


def _leading_comment(text: str) -> str:
    """The leading comment block of a case file, as one paragraph."""
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line[1:].strip())
    return " ".join(lines)


def _first_sentence(text: str, width: int = 76) -> str:
    """The first sentence of ``text``, cut at the last clause or word boundary outside
    parentheses that fits ``width`` characters (``...`` appended) when it is longer."""
    sentence = re.split(r"(?<=[.!?])\s+(?=[A-Z])", text.strip(), maxsplit=1)[0]
    if len(sentence) <= width:
        return sentence
    depth, words, clauses = 0, [], []
    for position, character in enumerate(sentence[: width - 2]):
        depth += {"(": 1, ")": -1}.get(character, 0)
        if character == " " and depth == 0:
            words.append(position)
            if sentence[position - 1] in ",;:":
                clauses.append(position - 1)
    cut = (words or [width - 3])[-1]
    if clauses and clauses[-1] > cut - 16:  # a clause boundary near the end reads better
        cut = clauses[-1]
    return sentence[:cut].rstrip(" ,;:-.") + "..."


def builtin_cases() -> list[tuple[str, str, str]]:
    """(name, solver, one line) of every built-in case, by name: the solver its file names
    (read, not validated), the line the first sentence of the file's leading comment,
    shortened to 76 characters."""
    folder = resources.files(BUILTIN_CASES)
    rows = []
    for name in builtin_case_names():
        text = folder.joinpath(f"{name}.toml").read_text("utf-8")
        solver = tomllib.loads(text).get("solver")
        if solver is None:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a case's warnings are not its summary
                solver = load_case(name).solver
        rows.append((name, str(solver), _first_sentence(_leading_comment(text))))
    return rows


def case_table() -> str:
    """The built-in cases as a Markdown table (name | solver | what it is), as in the
    README."""
    lines = ["| case | solver | what it is |", "|---|---|---|"]
    lines += [f"| `{name}` | {solver} | {_cell(line)} |" for name, solver, line in builtin_cases()]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    """``python -m smcsim.io.case_reference`` writes the case-file reference to stdout;
    ``--cases`` writes the README's table of built-in cases instead."""
    if argv not in ([], ["--cases"]):
        sys.stderr.write(
            f"usage: {REGENERATE}\n   or: python -m smcsim.io.case_reference --cases\n"
        )
        return 2
    sys.stdout.write(case_table() if argv else case_reference())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

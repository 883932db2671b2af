"""The generated documentation is current: docs/case-reference.md equals what the case
models render, the README's table of built-in cases equals the case files, and the links
between README.md and docs/ point at files and headings that exist."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Literal

import pytest
from pydantic import BaseModel, ConfigDict, Field

from smcsim.io import case_reference
from smcsim.io.case_reference import REGENERATE, case_table
from smcsim.io.schema import SOLVER_CASES

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
CASES_BEGIN = "<!-- built-in cases: python -m smcsim.io.case_reference --cases -->"
CASES_END = "<!-- end of built-in cases -->"


@pytest.fixture(scope="module")
def reference() -> str:
    return case_reference.case_reference()


def test_case_reference_is_current(reference: str) -> None:
    committed = (DOCS / "case-reference.md").read_text("utf-8")
    assert committed == reference, (
        f"docs/case-reference.md is not what the case models render; regenerate it with\n"
        f"    {REGENERATE}"
    )


def test_every_solver_has_a_section(reference: str) -> None:
    headings = re.findall(r'^## solver = "([^"]+)"$', reference, flags=re.MULTILINE)
    assert headings == list(SOLVER_CASES)


class _Toy(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class _Round(_Toy):
    """A round toy mold."""

    shape: Literal["round"] = "round"
    radius: Annotated[float, Field(gt=0.0)] = 0.1


class _Square(_Toy):
    """A square toy mold."""

    shape: Literal["square", "box"] = "square"
    side: float


class _Knobs(_Toy):
    """Toy knobs."""

    level: Annotated[int, Field(ge=1, le=9)] = 3


class _ToyCase(_Toy):
    """The toy case."""

    solver: Literal["toy"] = "toy"
    knobs: _Knobs = Field(default_factory=_Knobs)
    mold: Annotated[_Round | _Square, Field(discriminator="shape")] = Field(default_factory=_Round)


class _MoreKnobs(_Knobs):
    """Toy knobs with one key more."""

    gain: Annotated[float, Field(gt=0.0, le=2.0, description="the toy gain")] = 1.5
    mode: Literal["fast", "slow"] | None = None


class _ToyCaseMore(_ToyCase):
    """The toy case with a new key."""

    knobs: _MoreKnobs = Field(default_factory=_MoreKnobs)


def _toy_reference(monkeypatch: pytest.MonkeyPatch, model: type[BaseModel]) -> str:
    monkeypatch.setattr(case_reference, "SOLVER_CASES", {"toy": model})
    return case_reference.case_reference()


def test_a_new_field_appears(monkeypatch: pytest.MonkeyPatch) -> None:
    before = _toy_reference(monkeypatch, _ToyCase)
    after = _toy_reference(monkeypatch, _ToyCaseMore)
    row = "| `gain` | `float in (0, 2]` | `1.5` | the toy gain |"
    assert row not in before
    assert row in after
    assert '| `mode` | `"fast" \\| "slow", optional` | unset |  |' in after
    assert "| `level` | `int in [1, 9]` | `3` |  |" in after
    assert "Toy knobs with one key more." in after


def test_union_members_get_one_table_each(monkeypatch: pytest.MonkeyPatch) -> None:
    text = _toy_reference(monkeypatch, _ToyCase)
    assert '## solver = "toy"' in text
    assert '### `[mold] shape = "round"`' in text
    assert '### `[mold] shape = "square" | "box"`' in text
    assert "| `side` | `float` | required |  |" in text
    assert "| `radius` | `float > 0` | `0.1` |  |" in text
    assert '`shape = "round"`' in text.split("### `[knobs]`")[0]  # the default member


def _readme_cases() -> str:
    text = README.read_text("utf-8")
    assert CASES_BEGIN in text and CASES_END in text, "README.md lost its case-table markers"
    return text.split(CASES_BEGIN, 1)[1].split(CASES_END, 1)[0].strip("\n") + "\n"


def test_readme_lists_every_builtin_case() -> None:
    assert _readme_cases() == case_table(), (
        "README.md's table of built-in cases is not current; replace the lines between "
        f"{CASES_BEGIN!r} and {CASES_END!r} with the output of\n"
        "    python -m smcsim.io.case_reference --cases"
    )


def _slug(heading: str) -> str:
    """The anchor a Markdown heading gets (GitHub's rule: lower case, punctuation other
    than - and _ dropped, spaces as -)."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^```.*?^```", "", path.read_text("utf-8"), flags=re.MULTILINE | re.DOTALL)
    slugs: dict[str, int] = {}
    anchors = set()
    for heading in re.findall(r"^#{1,6} (.+)$", text, flags=re.MULTILINE):
        slug = _slug(heading)
        count = slugs.get(slug, 0)
        slugs[slug] = count + 1
        anchors.add(slug if count == 0 else f"{slug}-{count}")
    return anchors


@pytest.mark.parametrize(
    "page", ["README.md", *sorted(f"docs/{p.name}" for p in DOCS.glob("*.md"))]
)
def test_links_resolve(page: str) -> None:
    path = ROOT / page
    text = re.sub(r"^```.*?^```", "", path.read_text("utf-8"), flags=re.MULTILINE | re.DOTALL)
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # a web address
        file, _, anchor = target.partition("#")
        linked = (path.parent / file).resolve() if file else path
        assert linked.exists(), f"{page}: link {target!r}: no file {file!r}"
        if anchor and linked.suffix == ".md":
            assert anchor in _anchors(linked), f"{page}: link {target!r}: no such heading"


def test_readme_links_every_doc() -> None:
    text = README.read_text("utf-8")
    for doc in sorted(DOCS.glob("*.md")):
        assert f"(docs/{doc.name}" in text, f"README.md does not link docs/{doc.name}"


def test_the_case_examples_in_the_docs_validate():
    """Every TOML block of docs/cli.md that names a ``solver`` is a valid case (so an
    example cannot keep a key that moved)."""
    import re
    import tomllib
    import warnings

    from smcsim.io.schema import CaseWarning, parse_case

    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```toml\n(.*?)```", text, flags=re.S)
    cases = [tomllib.loads(block) for block in blocks]
    cases = [case for case in cases if "solver" in case]
    assert len(cases) >= 3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CaseWarning)
        for case in cases:
            parse_case(case, source=f"docs/cli.md example {case['name']!r}")

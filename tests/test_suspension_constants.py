"""Shaqfeh-Fredrickson constant C, its limit fiber fraction, the Dinh-Armstrong /
Batchelor identity and the C stated by every built-in case (thesis 2.41, 2.42;
physics.md section 2)."""

from __future__ import annotations

import re
import tomllib
from importlib import resources

import numpy as np
import pytest
from scipy.optimize import brentq

from smcsim.io.schema import CaseError, builtin_case_names, load_case
from smcsim.rheology.suspension import (
    SHAQFEH_FREDRICKSON_C_ALIGNED,
    SHAQFEH_FREDRICKSON_C_ISOTROPIC,
    eta2,
    shaqfeh_fredrickson_limit,
)

ALIGNED, ISOTROPIC = 0.1585, -0.6634


def test_published_constants():
    """Shaqfeh & Fredrickson (1990), as quoted in the thesis (2.42): C = 0.1585 for
    aligned, -0.6634 for isotropic fibers."""
    assert SHAQFEH_FREDRICKSON_C_ALIGNED == ALIGNED
    assert SHAQFEH_FREDRICKSON_C_ISOTROPIC == ISOTROPIC


@pytest.mark.parametrize(
    ("f", "C", "expected"),
    [
        # ln 4 = 1.386294361120, ln ln 4 = 0.326634259978
        (0.25, ALIGNED, 222.646304523313),  # 2500 / (3 x 1.871428621098)
        (0.25, ISOTROPIC, 397.003624570704),  # 2500 / (3 x 1.049528621098)
        # ln 10 = 2.302585092994, ln ln 10 = 0.834032445248
        (0.1, ALIGNED, 50.5798851580833),  # 1000 / (3 x 3.295117538242)
        (0.1, ISOTROPIC, 67.3885997044707),  # 1000 / (3 x 2.473217538242)
    ],
)
def test_shaqfeh_fredrickson_hand_values_at_both_constants(f, C, expected):
    """``eta2 = 4 f rp^2 eta / (3 [ln(1/f) + ln ln(1/f) + C])`` at rp = 25, eta = 2 Pa s
    (so 4 f rp^2 eta = 5000 f), evaluated by hand with 30-digit decimals."""
    value = eta2("shaqfeh_fredrickson", f, 25.0, 2.0, C=C)
    assert value == pytest.approx(expected, rel=1e-12)


def test_isotropic_constant_gives_1_78_times_the_aligned_eta2_at_25_percent():
    """The ratio of the two hand values at f = 0.25: 1.871428621098 / 1.049528621098
    = 1.78311."""
    ratio = eta2("shaqfeh_fredrickson", 0.25, 25.0, 1.0, C=ISOTROPIC) / eta2(
        "shaqfeh_fredrickson", 0.25, 25.0, 1.0, C=ALIGNED
    )
    assert ratio == pytest.approx(1.783113469683, rel=1e-10)


def _denominator(f, C):
    return np.log(1.0 / f) + np.log(np.log(1.0 / f)) + C


@pytest.mark.parametrize(("C", "rounded"), [(ISOTROPIC, 0.432153), (ALIGNED, 0.599513)])
def test_limit_is_the_root_of_the_denominator(C, rounded):
    """The denominator ``ln(1/f) + ln ln(1/f) + C`` decreases in f and reaches 0 at
    f* = 0.432153 (isotropic C) and 0.599513 (aligned C): here an independent brentq
    in f itself."""
    reference = brentq(lambda f: _denominator(f, C), 0.05, 0.95, xtol=1e-15, rtol=1e-15)
    limit = shaqfeh_fredrickson_limit(C)
    assert limit == pytest.approx(reference, rel=1e-12)
    assert round(limit, 6) == rounded
    assert abs(_denominator(limit, C)) < 1e-13


@pytest.mark.parametrize("C", [ISOTROPIC, ALIGNED])
def test_refused_at_and_beyond_the_limit_with_f_and_the_limit_named(C):
    """At f = f* and beyond, eta2 is refused with a message naming f, f* and C; just
    below f* it is positive and large (a pole like 1 / (f* - f))."""
    limit = shaqfeh_fredrickson_limit(C)
    for f in (limit, limit + 0.01, 0.9):
        with pytest.raises(ValueError) as error:
            eta2("shaqfeh_fredrickson", np.array([0.1, f]), 25.0, 1.0, C=C)
        message = str(error.value)
        assert message.startswith(f"volume_fraction = {f!r}: at or beyond the limit")
        assert f"limit f* = {limit:.6g}" in message and f"C = {C:.6g}" in message
    below = eta2("shaqfeh_fredrickson", limit * (1.0 - 1e-6), 25.0, 1.0, C=C)
    assert np.isfinite(below) and below > 1e6


def test_the_isotropic_limit_stops_a_case_before_it_runs():
    """press_rheometer_25 (isotropic C) at 45 % fibers: the case is refused at loading,
    naming 0.45 and f* = 0.432153."""
    with pytest.raises(CaseError, match=r"volume_fraction = 0\.45: at or beyond the limit "
                       r"f\* = 0\.432153 of C = -0\.6634"):  # fmt: skip
        load_case("press_rheometer_25", {"fibers.volume_fraction": 0.45})


def test_dinh_armstrong_equals_batchelor_identically():
    """``2 f rp^2 / (3 ln sqrt(pi/f)) = 4 f rp^2 / (3 ln(pi/f))`` for every f: the
    Dinh-Armstrong law with the aligned spacing 2h/d = sqrt(pi/f) is Batchelor's."""
    f = np.geomspace(1e-4, 0.9, 50)
    rp = np.linspace(5.0, 100.0, 50)
    np.testing.assert_allclose(
        eta2("dinh_armstrong", f, rp, 3.0), eta2("batchelor", f, rp, 3.0), rtol=1e-14
    )


def _case_tables() -> dict[str, tuple[dict, str]]:
    folder = resources.files("smcsim.cases")
    texts = {name: folder.joinpath(f"{name}.toml").read_text("utf-8") for name in
             builtin_case_names()}  # fmt: skip
    return {name: (tomllib.loads(text), text) for name, text in texts.items()}


def test_every_builtin_shaqfeh_fredrickson_case_states_its_constant_and_why():
    """Each built-in case with ``suspension = "shaqfeh_fredrickson"`` gives
    ``suspension_parameters.C`` explicitly in its TOML, one of the two published constants,
    with a comment line about C; the loaded case carries it."""
    users = {
        name: (data, text)
        for name, (data, text) in _case_tables().items()
        if data.get("fibers", {}).get("suspension") == "shaqfeh_fredrickson"
    }
    assert {"press_rheometer_25", "press_rheometer_50", "press_rheometer_75"} <= set(users)
    for name, (data, text) in users.items():
        stated = data["fibers"].get("suspension_parameters", {})
        assert "C" in stated, f"{name}: fibers.suspension_parameters.C is not stated"
        assert stated["C"] in (ALIGNED, ISOTROPIC), name
        assert re.search(r"^#.*Shaqfeh-Fredrickson C\b", text, flags=re.MULTILINE), name
        assert load_case(name).fibers.suspension_parameters["C"] == stated["C"]

"""smcsim.core.validate: every check, the one message style, NaN / inf, arrays."""

import re

import numpy as np
import pytest

from smcsim.core import validate

#: ``name = value: what is wrong (expected ...)``, the one message style.
STYLE = re.compile(
    r"^(?P<name>\S.*?) = (?P<value>.+?): (?P<problem>[^()]+) \(expected (?P<expected>.+)\)$"
)


def message_of(call) -> str:
    with pytest.raises(ValueError) as error:
        call()
    return str(error.value)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (
            lambda: validate.non_negative("press.profile speed", -0.001, "m/s"),
            "press.profile speed = -0.001 m/s: negative (expected >= 0 m/s)",
        ),
        (lambda: validate.positive("dt", 0.0, "s"), "dt = 0.0 s: zero (expected > 0 s)"),
        (lambda: validate.positive("dt", -2, "s"), "dt = -2.0 s: negative (expected > 0 s)"),
        (
            lambda: validate.finite("time", np.nan, "s"),
            "time = nan s: not a number (expected a finite number)",
        ),
        (
            lambda: validate.finite("force", -np.inf, "N"),
            "force = -inf N: not finite (expected a finite number)",
        ),
        (
            lambda: validate.positive("viscosity", np.inf, "Pa s"),
            "viscosity = inf Pa s: not finite (expected > 0 Pa s)",
        ),
        (
            lambda: validate.in_range("kappa", 1.5, lower=0.0, upper=1.0),
            "kappa = 1.5: too large (expected in [0, 1])",
        ),
        (
            lambda: validate.in_range("xi", -1.5, lower=-1.0, upper=1.0),
            "xi = -1.5: too small (expected in [-1, 1])",
        ),
        (
            lambda: validate.in_range(
                "threshold", 0.0, lower=0.0, upper=1.0, lower_closed=False, unit="m"
            ),
            "threshold = 0.0 m: zero (expected in (0, 1] m)",
        ),
        (
            lambda: validate.in_range("fraction", 1.0, upper=1.0, upper_closed=False),
            "fraction = 1.0: too large (expected < 1)",
        ),
        (
            lambda: validate.in_range("f", 0.79, lower=0.0, upper=np.pi / 4, upper_closed=False),
            "f = 0.79: too large (expected in [0, 0.785398))",
        ),
        (
            lambda: validate.positive("width", "wide", "m"),
            "width = 'wide': not a real number (expected > 0 m)",
        ),
        (
            lambda: validate.finite("rate", True),
            "rate = True: not a real number (expected a finite number)",
        ),
        (
            lambda: validate.increasing("times", [0.0, 1.0, 1.0, 2.0], "s"),
            "times[2] - times[1] = 0.0 s: not increasing (expected > 0 s)",
        ),
        (
            lambda: validate.increasing("t", [0.0, 0.0, -0.5], "s", strict=False),
            "t[2] - t[1] = -0.5 s: decreasing (expected >= 0 s)",
        ),
        (
            lambda: validate.increasing("t", [[0.0, 1.0]], "s"),
            "t.shape = (1, 2): wrong shape (expected (n,))",
        ),
        (
            lambda: validate.increasing("t", [0.0, np.nan], "s"),
            "t[1] = nan s: not a number (expected a finite number)",
        ),
        (
            lambda: validate.integer_in_range("n", 2.5, lower=0),
            "n = 2.5: not an integer (expected an integer >= 0)",
        ),
        (
            lambda: validate.integer_in_range("n", True, lower=0),
            "n = True: not an integer (expected an integer >= 0)",
        ),
        (
            lambda: validate.integer_in_range("cells", 0, lower=1),
            "cells = 0: too small (expected an integer >= 1)",
        ),
        (
            lambda: validate.integer_in_range("axis", 3, lower=0, upper=3, upper_closed=False),
            "axis = 3: too large (expected an integer in [0, 3))",
        ),
        (
            lambda: validate.boolean("ContactLaw.lubrication", 1),
            "ContactLaw.lubrication = 1: not a boolean (expected True or False)",
        ),
        (
            lambda: validate.one_of("packing", "cubic", ("square", "hexagonal")),
            "packing = 'cubic': unknown (expected one of square, hexagonal)",
        ),
        (
            lambda: validate.one_of("axis", 4, (0, 1, 2)),
            "axis = 4: not allowed (expected one of 0, 1, 2)",
        ),
        (
            lambda: validate.array_shape("points", np.zeros((4, 2)), ("n", 3)),
            "points.shape = (4, 2): wrong shape (expected (n, 3))",
        ),
        (
            lambda: validate.array_shape("A", np.zeros(3), (..., 3, 3)),
            "A.shape = (3,): wrong shape (expected (..., 3, 3))",
        ),
        (
            lambda: validate.finite_array("nodes", [[0.0, 0.0, 0.0], [1.0, 2.0, np.nan]], unit="m"),
            "nodes[1, 2] = nan m: not a number (expected a finite number)",
        ),
        (
            lambda: validate.finite_array("nodes", ["a", "b"]),
            "nodes.dtype = '<U1': not real numbers (expected a finite number)",
        ),
        (
            lambda: validate.positive("area", [1.0, 0.5, -1.0, 0.0], "m^2"),
            "area[2] = -1.0 m^2: negative (expected > 0 m^2)",
        ),
        (
            lambda: validate.integer_array(
                "pairs", [[0, 1], [2, 7]], lower=0, upper=4, upper_closed=False
            ),
            "pairs[1, 1] = 7: too large (expected an integer in [0, 4))",
        ),
        (
            lambda: validate.integer_array("pairs", np.zeros((2, 2))),
            "pairs.dtype = 'float64': not integers (expected an integer)",
        ),
        (
            lambda: validate.integer_array("pairs", np.zeros((2, 3), dtype=int), ("P", 2)),
            "pairs.shape = (2, 3): wrong shape (expected (P, 2))",
        ),
    ],
)
def test_message_names_field_value_problem_and_allowed_range(call, message):
    """Each check's message is exactly ``name = value unit: problem (expected ...)``."""
    text = message_of(call)
    assert text == message
    assert STYLE.match(text), text


def test_error_builds_the_same_style():
    error = validate.error("gaps", (0.005, 0.003, 0.004), "not monotone", "strictly monotone")
    assert isinstance(error, ValueError)
    assert str(error) == "gaps = (0.005, 0.003, 0.004): not monotone (expected strictly monotone)"
    assert STYLE.match(str(error))


def test_show_writes_numbers_as_python_numbers():
    assert validate.show(np.float64(0.1), "m") == "0.1 m"
    assert validate.show(np.int64(3)) == "3"
    assert validate.show(np.array([1.0, 2.5])) == "[1.0, 2.5]"
    assert validate.show((np.float64(1.0),)) == "(1.0,)"
    assert validate.show(np.bool_(True)) == "True"
    assert validate.show((0.0, 0.1), "m") == "(0.0, 0.1) m"
    assert validate.show(np.array([[1, 2]]), "m") == "[[1, 2]] m"
    assert validate.show(("a", 1.0), "m") == "('a', 1.0)"
    assert validate.show("x", "m") == "'x'"


def test_scalars_come_back_as_python_floats():
    for check in (validate.finite, validate.positive, validate.non_negative):
        value = check("x", np.float32(2.0))
        assert type(value) is float and value == 2.0
    assert type(validate.positive("x", 3)) is float
    assert type(validate.positive("x", np.array(3.0))) is float
    assert validate.integer_in_range("n", 3.0, lower=1) == 3
    assert type(validate.integer_in_range("n", np.int64(3), lower=1)) is int


def test_bounds_are_inclusive_or_exclusive_as_asked():
    assert validate.in_range("x", 0.0, lower=0.0, upper=1.0) == 0.0
    assert validate.in_range("x", 1.0, lower=0.0, upper=1.0) == 1.0
    with pytest.raises(ValueError, match=r"x = 0\.0: zero \(expected in \(0, 1\]\)"):
        validate.in_range("x", 0.0, lower=0.0, upper=1.0, lower_closed=False)
    with pytest.raises(ValueError, match=r"x = 1\.0: too large \(expected in \[0, 1\)\)"):
        validate.in_range("x", 1.0, lower=0.0, upper=1.0, upper_closed=False)
    assert validate.non_negative("x", 0.0) == 0.0
    assert validate.integer_in_range("i", 2, lower=0, upper=3, upper_closed=False) == 2


def test_infinity_only_where_a_closed_infinite_bound_admits_it():
    """``(0, inf]`` admits inf (a perfect gap conductance); no bound never does."""
    closed = validate.in_range("k_T", np.inf, lower=0.0, upper=np.inf, lower_closed=False)
    assert closed == np.inf
    with pytest.raises(ValueError, match=r"k_T = inf: not finite \(expected in \(0, inf\)\)"):
        validate.in_range(
            "k_T", np.inf, lower=0.0, upper=np.inf, lower_closed=False, upper_closed=False
        )
    with pytest.raises(ValueError, match="not finite"):
        validate.non_negative("x", np.inf)
    with pytest.raises(ValueError, match="not a number"):
        validate.in_range("k_T", np.nan, lower=0.0, upper=np.inf, lower_closed=False)


def test_arrays_keep_their_shape_and_name_the_first_bad_entry():
    values = validate.positive("width", [[1.0, 2.0], [3.0, 4.0]], "m")
    assert values.dtype == np.float64 and values.shape == (2, 2) and values.flags.c_contiguous
    assert validate.finite_array("a", 3.0).shape == ()
    assert validate.finite_array("a", np.zeros((0, 3)), ("n", 3)).shape == (0, 3)
    with pytest.raises(ValueError, match=r"^v\[0, 1\] = nan: not a number"):
        validate.in_range("v", [[0.5, np.nan], [-1.0, 0.5]], lower=0.0, upper=1.0)
    with pytest.raises(ValueError, match=r"^v\[1, 0\] = -1\.0: negative"):
        validate.in_range("v", [[0.5, 0.5], [-1.0, np.inf]], lower=0.0, upper=1.0)
    with pytest.raises(ValueError, match=r"^v\[3\] = inf: not finite"):
        validate.finite("v", [0.0, 1.0, 2.0, np.inf])


def test_integer_arrays():
    indices = validate.integer_array("cell", np.array([0, 3], dtype=np.int32), ("n",), lower=0)
    assert indices.dtype == np.int64
    empty = validate.integer_array("pairs", np.zeros((0, 2)), ("P", 2), lower=0)
    assert empty.shape == (0, 2) and empty.dtype == np.int64
    with pytest.raises(ValueError, match=r"^cell\[1\] = -1: negative \(expected an integer >= 0\)"):
        validate.integer_array("cell", [0, -1], lower=0)


def test_shapes_with_symbols_and_leading_axes():
    assert validate.array_shape("A", np.zeros((2, 5, 3, 3)), (..., 3, 3)).shape == (2, 5, 3, 3)
    assert validate.array_shape("A", np.zeros((3, 3)), (..., 3, 3)).shape == (3, 3)
    assert validate.array_shape("p", np.zeros((7, 3)), (None, 3)).shape == (7, 3)
    with pytest.raises(ValueError, match=r"wrong shape \(expected \(n, 3\)\)"):
        validate.array_shape("p", np.zeros((7, 3, 1)), ("n", 3))
    with pytest.raises(ValueError, match=r"p\.shape = \(3,\): wrong shape \(expected \(4,\)\)"):
        validate.array_shape("p", np.zeros(3), (4,))


def test_one_of_and_boolean_accept_their_values():
    assert validate.one_of("scheme", "backward_euler", ("backward_euler", "crank_nicolson")) == (
        "backward_euler"
    )
    assert validate.boolean("flag", np.bool_(False)) is False
    with pytest.raises(ValueError, match="not allowed"):
        validate.one_of("axis", True, (0, 1, 2))
    with pytest.raises(ValueError, match=r"= None: not allowed \(expected one of a, b\)"):
        validate.one_of("kind", None, ("a", "b"))
    with pytest.raises(ValueError, match=r"\[1\.0, 2\.0\]: not allowed"):
        validate.one_of("kind", np.array([1.0, 2.0]), ("a", "b"))


def test_increasing_returns_the_values_as_floats():
    times = validate.increasing("times", [0, 1, 3], "s")
    assert times.dtype == np.float64 and times.tolist() == [0.0, 1.0, 3.0]
    assert validate.increasing("t", [0.0, 0.0, 1.0], "s", strict=False).shape == (3,)
    assert validate.increasing("t", [2.0], "s").shape == (1,)

"""The safe expression compiler: what it evaluates, and what it refuses to compile."""

from __future__ import annotations

import math
import re

import pytest
from hypothesis import given
from hypothesis import strategies as st

from umci.expr import MAX_DEPTH, MAX_LENGTH, compile_expr


@pytest.mark.parametrize(
    ("text", "m", "expected"),
    [
        ("0", 10.0, 0.0),
        ("1e-6 + 2e-8*m", 100.0, 1e-6 + 2e-8 * 100.0),
        ("-m + 3", 1.0, 2.0),
        ("+m", 4.0, 4.0),
        ("(m + 1) * (m - 1) / 2", 3.0, 4.0),
        ("m ** 2", 3.0, 9.0),
        ("2 ** -m", 1.0, 0.5),
        ("exp(-m / 10)", 10.0, math.exp(-1.0)),
        ("log(m)", math.e, 1.0),
        ("log10(m)", 1000.0, 3.0),
        ("sqrt(m)", 16.0, 4.0),
        ("min(1, m / 100)", 250.0, 1.0),
        ("max(0, m - 5, 1)", 3.0, 1.0),
        ("abs(m - 10)", 4.0, 6.0),
        ("min(1, 1e-6 * exp(m / 500))", 0.0, 1e-6),
    ],
)
def test_valid_expressions_evaluate_like_python(text: str, m: float, expected: float) -> None:
    assert compile_expr(text)(m) == pytest.approx(expected)


def test_result_is_always_a_float() -> None:
    result = compile_expr("m")(3)
    assert isinstance(result, float)
    assert result == 3.0


def test_several_variables_are_positional_in_order() -> None:
    function = compile_expr("x - 2*y", variables=("x", "y"))
    assert function(10, 3) == 4.0


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("__import__('os').system('true')", "calling \"__import__('os').system\" is not"),
        ("__import__('os')", "calling '__import__' is not allowed"),
        ("m.real", "attribute access (.real)"),
        ("().__class__", "attribute access (.__class__)"),
        ("x + 1", "unknown name 'x'"),
        ("open", "unknown name 'open'"),
        ("exp", "a function must be called"),
        ("lambda: 1", "lambda is not allowed"),
        ("(lambda m: m)(1)", "calling 'lambda m: m' is not allowed"),
        ("m[0]", "indexing is not allowed"),
        ("m < 1", "comparison"),
        ("m and 1", "comparison or boolean logic"),
        ("1 if m else 2", "IfExp"),
        ("[m]", "List"),
        ("'text'", "constant 'text' is not allowed"),
        ("True", "constant True is not allowed"),
        ("m // 2", "the operator in 'm // 2' is not allowed"),
        ("m % 2", "the operator in 'm % 2' is not allowed"),
        ("~m", "the operator in '~m' is not allowed"),
        ("exp(m, base=2)", "plain positional arguments only"),
        ("max(*m)", "plain positional arguments only"),
        ("sqrt()", "needs at least one argument"),
        ("m = 1", "invalid expression syntax"),
        ("(m", "invalid expression syntax"),
        ("", "non-empty"),
        ("   ", "non-empty"),
        ("m + " * (MAX_LENGTH // 4) + "m", f"at most {MAX_LENGTH} characters"),
    ],
)
def test_rejected_expressions_name_what_is_not_allowed(text: str, needle: str) -> None:
    with pytest.raises(ValueError, match=re.escape(needle)):
        compile_expr(text)


def test_rejected_variable_names() -> None:
    with pytest.raises(ValueError, match="cannot be a variable name"):
        compile_expr("1", variables=("exp",))
    with pytest.raises(ValueError, match="cannot be a variable name"):
        compile_expr("1", variables=("_secret",))


def test_no_builtins_reach_the_compiled_function() -> None:
    # The whitelist already refuses these names; the empty builtins are the second wall.
    function = compile_expr("m")
    assert function.__globals__["__builtins__"] == {}


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        # 498 unary minuses: deeper than Python's recursion limit allows the checks.
        ("-" * 498 + "m", f"at most {MAX_DEPTH} levels deep"),
        ("exp(" * 60 + "m" + ")" * 60, f"at most {MAX_DEPTH} levels deep"),
        ("+".join(["m"] * 60), f"at most {MAX_DEPTH} levels deep"),
        # An integer literal floats cannot hold (float() overflows).
        ("0 * " + "9" * 450, "constant of 450 digits is too large"),
        ("-" + "1" * 400 + " + m", "constant of 400 digits is too large"),
    ],
)
def test_too_deep_or_too_large_is_a_value_error_not_a_crash(text: str, needle: str) -> None:
    with pytest.raises(ValueError, match=re.escape(needle)):
        compile_expr(text)


def test_the_deepest_and_largest_allowed_still_compile() -> None:
    assert compile_expr("-" * MAX_DEPTH + "m")(2.0) == 2.0
    assert compile_expr("+".join(["m"] * 40))(1.0) == 40.0
    assert compile_expr("1" + "0" * 300 + " * m")(0.0) == 0.0


def test_huge_powers_overflow_at_once_instead_of_computing_big_integers() -> None:
    function = compile_expr("9 ** 9 ** 9")
    with pytest.raises(OverflowError):
        function(0.0)


def test_negative_base_with_fractional_power_is_a_domain_error_not_complex() -> None:
    with pytest.raises(ValueError, match="domain"):
        compile_expr("(-m) ** 0.5")(4.0)


@given(
    a=st.floats(-1e6, 1e6, allow_nan=False),
    b=st.floats(-1e6, 1e6, allow_nan=False),
    m=st.floats(-1e3, 1e3, allow_nan=False),
)
def test_linear_expressions_match_python(a: float, b: float, m: float) -> None:
    function = compile_expr(f"{a!r} + {b!r} * m")
    assert function(m) == a + b * m

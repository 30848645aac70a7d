"""The symbolic derivation of §3.3.1, eq (3.11)–(3.17), with SymPy, and the code it generates.

Three markers, three unknown ranges. Two *templates* cover every three-marker split:

* ``"21"`` — the thesis' case: markers 1, 2 sit on one robot and are seen by the other robot's
  camera with ranges γ₁, γ₂; marker 3 sits on the observing robot and is seen back with range γ₃.
  The distance equations are (3.12a) (same side), (3.12b) and (3.12c) (mixed).
* ``"30"`` — classic P3P (the thesis' 0-3 split): all three markers on one robot, three
  same-side equations of the form (3.12a).

The 1-2 and 0-3 splits are the same templates with the two robots' roles swapped (the equations
only know "same side" and "mixed", not which robot is which), see :mod:`navlit.mutloc.solver`.

γ₂ is eliminated from (3.12a) and (3.12b) by the Sylvester determinant (3.15), a quartic
SD(γ₁, γ₃); γ₃ is eliminated from SD and (3.12c) by the 6×6 Sylvester determinant (3.17), which
leaves a polynomial of degree 8 in γ₁ whose coefficients are polynomials in the measured dot
products and squared norms. :func:`generate_source` turns those coefficients (after common
subexpression elimination) into the numba functions of :mod:`navlit.mutloc._octic`, which is
checked in; a test checks that regenerating reproduces it byte for byte.

Run ``python -m navlit.mutloc.derivation`` to rewrite ``_octic.py``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import sympy as sp

from ..results import atomic_write

__all__ = ["TEMPLATES", "MEASURED", "SAME_SIDE_COSINES", "GENERATED_ARGS", "Derivation", "stable_coefficients", "gammas", "measured_symbols", "distance_equations",
           "sylvester_matrix", "derive", "octic_coefficients", "generate_source", "GENERATED_PATH"]

#: template name -> the thesis' equations it uses
TEMPLATES = {"21": "eq (3.12a)-(3.12c): markers 1, 2 on one robot, marker 3 on the other",
             "30": "P3P: three markers on one robot, three equations like (3.12a)"}

#: the measured scalars each template's octic depends on, in the thesis' notation
#: (``p1p2`` = p̂₁ᵀp̂₂, ``q12_sq`` = ‖q₁ − q₂‖², ``p3_sq`` = ‖p₃‖², …)
MEASURED = {
    "21": ("p1p2", "q12_sq", "p2p3", "q2q3", "p3_sq", "q2_sq", "p1p3", "q1q3", "q1_sq"),
    "30": ("p1p2", "p2p3", "p1p3", "q12_sq", "q23_sq", "q13_sq"),
}

#: cosines between two bearings *of the same camera* are replaced, for the generated code, by
#: w = ‖p̂ᵢ − p̂ⱼ‖² = 2 (1 − p̂ᵢᵀp̂ⱼ): markers a few degrees apart have cosines within 1e-3 of 1,
#: and the expanded octic subtracts large powers of them (16 (1 − c²)² expanded loses 7 digits).
SAME_SIDE_COSINES = {"21": {"p1p2": "w12"}, "30": {"p1p2": "w12", "p2p3": "w23", "p1p3": "w13"}}

#: arguments of the generated functions
GENERATED_ARGS = {t: tuple(SAME_SIDE_COSINES[t].get(n, n) for n in names) for t, names in MEASURED.items()}

GENERATED_PATH = Path(__file__).with_name("_octic.py")


def gammas():
    """The unknown ranges γ₁, γ₂, γ₃ (eq 3.10)."""
    return sp.symbols("gamma_1 gamma_2 gamma_3")


def measured_symbols(template: str) -> dict[str, sp.Symbol]:
    """The measured quantities of ``template`` as real SymPy symbols, by name."""
    _check_template(template)
    latex = {"p1p2": r"\hat{p}_1^\top \hat{p}_2", "p2p3": r"\hat{p}_2^\top p_3", "p1p3": r"\hat{p}_1^\top p_3",
             "q2q3": r"q_2^\top \hat{q}_3", "q1q3": r"q_1^\top \hat{q}_3", "q12_sq": r"\|q_1 - q_2\|^2",
             "q23_sq": r"\|q_2 - q_3\|^2", "q13_sq": r"\|q_1 - q_3\|^2", "p3_sq": r"\|p_3\|^2",
             "q2_sq": r"\|q_2\|^2", "q1_sq": r"\|q_1\|^2"}
    if template == "30":
        latex.update(p2p3=r"\hat{p}_2^\top \hat{p}_3", p1p3=r"\hat{p}_1^\top \hat{p}_3")
    return {n: sp.Symbol(latex[n], real=True) for n in MEASURED[template]}


def _check_template(template):
    if template not in TEMPLATES:
        raise ValueError(f"template must be one of {sorted(TEMPLATES)}, got {template!r}")


def distance_equations(template: str = "21") -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """The squared distance equations (3.12a), (3.12b), (3.12c), each ``= 0``.

    For ``"21"``: ‖γ₁p̂₁ − γ₂p̂₂‖ = ‖q₁ − q₂‖, ‖γ₂p̂₂ − p₃‖ = ‖q₂ − γ₃q̂₃‖, ‖p₃ − γ₁p̂₁‖ = ‖γ₃q̂₃ − q₁‖
    (eq 3.11), squared and expanded with unit bearings.
    """
    g1, g2, g3 = gammas()
    m = measured_symbols(template)
    if template == "21":
        e_a = g1**2 + g2**2 - 2 * g1 * g2 * m["p1p2"] - m["q12_sq"]
        e_b = g2**2 - g3**2 - 2 * g2 * m["p2p3"] + 2 * g3 * m["q2q3"] + m["p3_sq"] - m["q2_sq"]
        e_c = g1**2 - g3**2 - 2 * g1 * m["p1p3"] + 2 * g3 * m["q1q3"] + m["p3_sq"] - m["q1_sq"]
    else:
        e_a = g1**2 + g2**2 - 2 * g1 * g2 * m["p1p2"] - m["q12_sq"]
        e_b = g2**2 + g3**2 - 2 * g2 * g3 * m["p2p3"] - m["q23_sq"]
        e_c = g1**2 + g3**2 - 2 * g1 * g3 * m["p1p3"] - m["q13_sq"]
    return e_a, e_b, e_c


def sylvester_matrix(f, g, x) -> sp.Matrix:
    """The Sylvester matrix of ``f`` and ``g`` in ``x`` (eq 3.15, 3.17): ``deg g`` shifted rows of
    ``f``'s coefficients above ``deg f`` shifted rows of ``g``'s, highest power first. Its
    determinant, the resultant, vanishes iff ``f`` and ``g`` share a root in ``x``."""
    F = sp.Poly(f, x).all_coeffs()
    G = sp.Poly(g, x).all_coeffs()
    m, n = len(F) - 1, len(G) - 1
    rows = [[0] * i + F + [0] * (n - 1 - i) for i in range(n)]
    rows += [[0] * i + G + [0] * (m - 1 - i) for i in range(m)]
    return sp.Matrix(rows)


@dataclass(frozen=True)
class Derivation:
    """Every intermediate object of §3.3.1 for one template."""

    template: str
    equations: tuple          # (3.12a), (3.12b), (3.12c)
    S1: sp.Matrix             # eq (3.15): Sylvester matrix eliminating γ₂
    SD: sp.Expr               # det S1, quartic in γ₃ (and γ₁)
    c: tuple                  # c₄ … c₀ of SD in γ₃ (eq 3.16)
    d: tuple                  # −1, d₁, d₀ of (3.12c) in γ₃ (eq 3.16)
    S2: sp.Matrix             # eq (3.17): Sylvester matrix eliminating γ₃
    octic: tuple              # coefficients of det S2 in γ₁, ascending powers k₀ … k₈


@functools.lru_cache(maxsize=None)
def derive(template: str = "21") -> Derivation:
    """Eliminate γ₂ then γ₃ by Sylvester determinants (eq 3.13–3.17). Cached: runs once.

    Used in §3.3.1, the derivation (book/mutloc/index).
    """
    _check_template(template)
    g1, g2, g3 = gammas()
    e_a, e_b, e_c = distance_equations(template)
    S1 = sylvester_matrix(e_a, e_b, g2)
    SD = sp.expand(S1.det(method="berkowitz"))
    c = tuple(sp.factor_terms(ci) for ci in sp.Poly(SD, g3).all_coeffs())
    d = tuple(sp.Poly(e_c, g3).all_coeffs())
    S2 = sylvester_matrix(SD, e_c, g3)
    P = sp.Poly(sp.expand(S2.det(method="berkowitz")), g1)
    coeffs = P.all_coeffs()[::-1]
    coeffs += [sp.Integer(0)] * (9 - len(coeffs))
    return Derivation(template, (e_a, e_b, e_c), S1, SD, c, d, S2, tuple(sp.expand(k) for k in coeffs))


def octic_coefficients(template: str = "21") -> tuple:
    """k₀ … k₈ of the degree-8 polynomial in γ₁ (eq 3.17), as expressions of the measured
    quantities :data:`MEASURED` (plain symbol names, as used by the generated code)."""
    der = derive(template)
    rename = {s: sp.Symbol(n, real=True) for n, s in measured_symbols(template).items()}
    return tuple(k.xreplace(rename) for k in der.octic)


@functools.lru_cache(maxsize=None)
def stable_coefficients(template: str = "21") -> tuple:
    """The octic's coefficients as the generated code evaluates them: same-side cosines written
    as c = 1 − w/2 (:data:`SAME_SIDE_COSINES`) and every coefficient factored, so that small
    quantities (1 − c², the Gram determinant of three bearings) are formed once and multiplied,
    not expanded into differences of large terms."""
    sub = {sp.Symbol(c, real=True): 1 - sp.Symbol(w, real=True) / 2 for c, w in SAME_SIDE_COSINES[template].items()}
    return tuple(sp.factor(sp.expand(k.xreplace(sub))) for k in octic_coefficients(template))


def _function_source(template: str) -> str:
    coeffs = stable_coefficients(template)
    names = GENERATED_ARGS[template]
    subs, reduced = sp.cse(coeffs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    lines = [
        "@numba.njit(cache=True)",
        f"def octic_{template}({', '.join(names)}):",
        f'    """Coefficients k0..k8 (ascending powers of gamma_1) of eq (3.17), template {template!r}."""',
    ]
    for sym, expr in subs:
        lines.append(f"    {sym} = {sp.pycode(expr)}")
    for i, expr in enumerate(reduced):
        lines.append(f"    k{i} = {sp.pycode(expr)}")
    lines.append("    return " + ", ".join(f"k{i}" for i in range(len(reduced))))
    return "\n".join(lines) + "\n"


def generate_source() -> str:
    """The full text of ``navlit/mutloc/_octic.py``.

    Used in §3.3.1 (book/mutloc/index): the page checks it against ``_octic.py``.
    """
    head = ('"""GENERATED by ``python -m navlit.mutloc.derivation`` from the SymPy derivation of eq (3.11)-(3.17);\n'
            'do not edit. ``tests/test_mutloc_derivation.py`` checks that regenerating reproduces this file."""\n\n'
            "import numba\n")
    return head + "".join("\n\n" + _function_source(t) for t in TEMPLATES)


def main() -> None:
    atomic_write(GENERATED_PATH, generate_source())  # never a half-written module, even if killed
    print(f"wrote {GENERATED_PATH}")


if __name__ == "__main__":
    main()

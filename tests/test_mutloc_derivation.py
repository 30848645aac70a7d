"""Chapter 3 derivation: the checked-in generated code is what the SymPy derivation produces,
Sylvester determinants are resultants, and symbolic and numeric coefficients agree."""

import numpy as np
import pytest
import sympy as sp

from navlit import mutloc as M
from navlit.mutloc import _octic, derivation as D


def test_regeneration_reproduces_the_checked_in_octic():
    assert D.generate_source() == D.GENERATED_PATH.read_text(), (
        "navlit/mutloc/_octic.py is stale: run `python -m navlit.mutloc.derivation`")


@pytest.mark.parametrize("template", sorted(D.TEMPLATES))
def test_sylvester_determinants_are_resultants(template):
    """Exactly, at random rational values of the measured quantities (SymPy's own resultant)."""
    der = D.derive(template)
    g1, g2, g3 = D.gammas()
    assert der.S1.shape == (4, 4) and der.S2.shape == (6, 6)
    octic = sum(k * g1**i for i, k in enumerate(der.octic))
    assert sp.Poly(octic, g1).degree() == 8
    r = np.random.default_rng(5)
    for _ in range(2):
        vals = {s: sp.Rational(int(r.integers(-50, 50)), int(r.integers(1, 20)))
                for s in D.measured_symbols(template).values()}
        e_a, e_b, e_c = (e.xreplace(vals) for e in der.equations)
        SD = sp.resultant(e_a, e_b, g2)
        assert sp.expand(der.SD.xreplace(vals) - SD) == 0
        assert sp.expand(octic.xreplace(vals) - sp.resultant(SD, e_c, g3)) == 0


def test_leading_coefficients():
    m = D.measured_symbols("21")
    assert sp.factor(D.derive("21").octic[8] - 16 * (1 - m["p1p2"] ** 2) ** 2) == 0
    m = D.measured_symbols("30")
    gram = sp.Matrix([[1, m["p1p2"], m["p1p3"]], [m["p1p2"], 1, m["p2p3"]], [m["p1p3"], m["p2p3"], 1]]).det()
    assert sp.expand(D.derive("30").octic[8] - 16 * gram**2) == 0
    assert all(D.derive("30").octic[i] == 0 for i in (1, 3, 5, 7))   # P3P: a quartic in γ₁²


@pytest.mark.parametrize("template", sorted(D.TEMPLATES))
def test_generated_code_matches_symbolic_coefficients(template, rng):
    expanded = D.octic_coefficients(template)
    stable = D.stable_coefficients(template)
    names = D.MEASURED[template]
    fn = getattr(_octic, f"octic_{template}")
    for _ in range(5):
        vals = dict(zip(names, rng.uniform(-1, 1, len(names))))
        sub = {sp.Symbol(n, real=True): sp.Float(v, 30) for n, v in vals.items()}
        want = np.array([float(k.xreplace(sub)) for k in expanded])
        wvals = {D.SAME_SIDE_COSINES[template].get(n, n): (2 * (1 - v) if n in D.SAME_SIDE_COSINES[template] else v)
                 for n, v in vals.items()}
        wsub = {sp.Symbol(n, real=True): sp.Float(v, 30) for n, v in wvals.items()}
        got_sym = np.array([float(k.xreplace(wsub)) for k in stable])
        got = np.array(fn(*[wvals[a] for a in D.GENERATED_ARGS[template]]))
        scale = np.abs(want).max()
        np.testing.assert_allclose(got_sym, want, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale)


def test_octic_vanishes_at_the_true_range(rng):
    rig = M.random_rig(rng, 2, 1)
    bp, bq = M.bearings(rig.uv_p, rig.K_p), M.bearings(rig.uv_q, rig.K_q)[0]
    q1, q2, p3 = rig.pts_q[0], rig.pts_q[1], rig.pts_p[0]
    k = _octic.octic_21(np.sum((bp[0] - bp[1]) ** 2), np.sum((q1 - q2) ** 2), bp[1] @ p3, q2 @ bq, p3 @ p3,
                        q2 @ q2, bp[0] @ p3, q1 @ bq, q1 @ q1)
    gamma1 = np.linalg.norm(rig.R.T @ (q1 - rig.t))   # distance of M1 from camera p
    scale = sum(abs(c) * gamma1**i for i, c in enumerate(k))
    assert abs(sum(c * gamma1**i for i, c in enumerate(k))) <= 1e-11 * scale


def test_bad_template():
    with pytest.raises(ValueError, match="template"):
        D.derive("12")

"""The committed symbolic/DERIVATION.md is the generated text."""

from pathlib import Path

import numpy as np
import pytest

from symbolic.report import DERIVATION_PATH, derivation_markdown, write_derivation


@pytest.mark.slow  # the whole sympy derivation and report: ~9 s
def test_committed_derivation_equals_regenerated(tmp_path, monkeypatch):
    import symbolic.report as report

    text = derivation_markdown()
    committed = Path(DERIVATION_PATH).read_text(encoding="utf-8")
    assert committed == text, (
        "symbolic/DERIVATION.md is stale: regenerate with "
        "python -c \"import symbolic.report as r; r.write_derivation()\"")
    # the writer produces exactly that text, atomically (no temp file left).
    # It generates the text by derivation_markdown, here the text above
    # (a second generation, with the derivations in memory, is 1.2-1.7 s of
    # sympy printing): the call is counted, the text must be written as is
    calls = []
    monkeypatch.setattr(report, "derivation_markdown",
                        lambda: calls.append(1) or text)
    out = write_derivation(tmp_path / "D.md")
    assert calls == [1]
    assert out.read_text(encoding="utf-8") == text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D.md"]


def test_derivation_shows_the_required_content():
    text = Path(DERIVATION_PATH).read_text(encoding="utf-8")
    for needle in ("## 5. Linearisation", "## 6. Rotating error frame",
                   "## 8. Lifting", "## 9. Characteristic",
                   "z^{d+m}(z-1)", "\\kappa(d+L)", "A_m = d + LN + i",
                   "$A_h = d$", "22360.68", "k_d^* = \\frac{G}{1 + G}",
                   "**Eq. (15)**", "**Eq. (16)**", "Section III remark"):
        assert needle in text, needle


def test_printed_nonlinear_rates_are_invariant_to_the_angles():
    """Section 4 prints the rates at psi = phi = 0: check the invariance
    (and the e-independence of the cone rate) at random angles numerically."""
    from symbolic.derive import SYMBOLS as S
    from symbolic.derive import normal_velocity

    rng = np.random.default_rng(3)
    vals = {S["c"]: 0.7, S["c_tau"]: 0.3, S["k_d"]: 0.4, S["F"]: 1.3,
            S["s"]: 2.0, S["gamma"]: 0.6, S["e_m"]: 0.37}
    for task, angle in (("path", "psi"), ("rcm", "phi")):
        v = normal_velocity(task, "perfect").subs(vals)
        ref = float(v.subs({S[angle]: 0, S["e"]: 0}))
        for a, e in rng.uniform(-1, 1, (4, 2)):
            got = float(v.subs({S[angle]: 3 * a, S["e"]: 0.2 * e}))
            assert got == pytest.approx(ref, rel=1e-12)


def test_write_derivation_is_atomic_and_readable(tmp_path, monkeypatch):
    """The writer leaves the file world-readable (0644, as the shipped-code
    writers of symbolic.cache; a bare mkstemp file is 0600) and, when the
    text cannot be written, the old file as it was and no temporary file."""
    import stat

    import symbolic.report as report

    target = tmp_path / "D.md"
    monkeypatch.setattr(report, "derivation_markdown", lambda: "new text\n")
    write_derivation(target)
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert target.read_text(encoding="utf-8") == "new text\n"
    monkeypatch.setattr(report, "derivation_markdown", lambda: "\ud800")  # not UTF-8
    with pytest.raises(UnicodeEncodeError):
        write_derivation(target)
    assert target.read_text(encoding="utf-8") == "new text\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D.md"]

"""The in-place forms of the delay-line kernels give the same bits as the
expressions they replace.

Reference: the expressions written out in this file in their order of
operations (fresh arrays, no ``out=``), on random inputs with signed zeros,
infinities and NaNs, real and complex, one point per row and several, and
single complex elements (numpy's in-place product of one complex element can
differ in the last bit from the out-of-place one: ``_p_and_dp`` takes the
general form there).
"""

import numpy as np

from analysis.polyring import _cis_small, _widest_cos
from analysis.polystab import _p_and_dp


def _ref_pow(z, k):
    # z**k by squaring in analysis.polystab._ipow's order (out of place)
    if k == 1:
        return z
    if k % 2 == 0:
        h = _ref_pow(z, k // 2)
        return h * h
    return _ref_pow(z, k - 1) * z


def _ref_p_and_dp(z, cv, exps):
    flat = z.ndim == 1
    acc = accd = None
    for j in range(1, len(exps)):
        g = int(exps[j - 1] - exps[j])
        c = cv[:, j] if flat else cv[:, j, None]
        if acc is None:
            if g == 1:
                accd, acc = np.ones_like(z), z + c
            else:
                zg1 = _ref_pow(z, g - 1)
                accd, acc = g * zg1, zg1 * z + c
        elif g == 1:
            accd, acc = accd * z + acc, acc * z + c
        else:
            zg1 = _ref_pow(z, g - 1)
            zg = zg1 * z
            t = acc * zg1
            t *= g  # (in place, as the general form: see the module docstring)
            accd, acc = accd * zg + t, acc * zg + c
    return acc, accd


def _specials(rng, a):
    a = a.copy()
    flat = a.reshape(-1)
    k = rng.choice(flat.size, max(1, flat.size // 8), replace=False)
    flat[k] = rng.choice([0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -1e-300], k.size)
    return a


def test_p_and_dp_delay_lines_bitwise():
    rng = np.random.default_rng(20261218)
    checked = 0
    for trial in range(600):
        nd = int(rng.integers(2, 60))
        top = int(rng.integers(0, min(4, nd - 1) + 1))
        exps = np.array(sorted({nd, 0, *range(nd - top, nd)}, reverse=True))
        m = int(rng.integers(1, 40))
        cv = rng.normal(size=(m, exps.size)) * 10.0 ** rng.uniform(-4, 2, (m, exps.size))
        cv[:, 0] = 1.0
        shape = (m,) if trial % 3 else (m, int(rng.integers(1, 4)))
        z = rng.normal(size=shape)
        if trial % 2:
            z = z + 1j * rng.normal(size=shape)
        if trial % 5 == 0:
            w = np.empty(shape, dtype=z.dtype)
            w.real = _specials(rng, z.real)
            if trial % 2:
                w.imag = _specials(rng, z.imag)
            z = w
        if trial % 7 == 0:  # a strided view
            z = np.stack([z, z], axis=-1)[..., 0]
        with np.errstate(all="ignore"):
            got = _p_and_dp(z, cv, exps)
            want = _ref_p_and_dp(z, cv, exps)
        for g, w in zip(got, want):
            assert g.dtype == w.dtype and g.shape == w.shape
            assert g.tobytes() == w.tobytes(), (exps, z)
        checked += 1
    assert checked == 600


def test_cis_small_and_widest_cos_bitwise():
    rng = np.random.default_rng(7)
    for _ in range(200):
        m = int(rng.integers(1, 30))
        x = _specials(rng, rng.normal(size=m) * 10.0 ** rng.uniform(-12, 0.3, m))
        with np.errstate(all="ignore"):
            c, s = _cis_small(x)
            x2 = x * x
            cw = 1.0 + x2 * (-1.0 / 2 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 + x2 * (
                1.0 / 40320 + x2 * (-1.0 / 3628800 + x2 / 479001600)))))
            sw = x * (1.0 + x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (
                1.0 / 362880 + x2 * (-1.0 / 39916800 + x2 / 6227020800))))))
            big = ~(np.abs(x) <= 1.0)
            cw[big], sw[big] = np.cos(x[big]), np.sin(x[big])
        assert c.tobytes() == cw.tobytes() and s.tobytes() == sw.tobytes()
        dT = int(rng.integers(1, 3))
        tc = np.column_stack([np.ones(m)] + [rng.normal(size=m) for _ in range(dT)])
        lb2 = np.log(rng.uniform(1e-6, 1.0, m) ** 2)
        e = int(rng.integers(2, 60))
        with np.errstate(all="ignore"):
            cg, rg, lg = _widest_cos(tc, dT, lb2, e, with_log=True)
            t1 = tc[:, 1]
            t2 = tc[:, 2] if dT == 2 else np.zeros(m)
            r = np.ones(m)
            for _ in range(3):
                r2 = r * r
                if dT == 2:
                    a = 4.0 * t2 * r2
                    bq = 2.0 * t1 * r * (r2 + t2)
                    k = (r2 - t2) ** 2 + t1 * t1 * r2
                else:
                    a = np.zeros(m)
                    bq = 2.0 * t1 * r
                    k = r2 + t1 * t1
                cv_ = -bq / np.where(a > 0, 2.0 * a, np.nan)
                cw = np.where(np.abs(cv_) < 1.0, cv_, np.where(bq < 0, 1.0, -1.0))
                Q = (a * cw + bq) * cw + k
                lw = (lb2 - np.log(Q)) / (2.0 * e)
                r = np.exp(lw)
        assert cg.tobytes() == cw.tobytes() and rg.tobytes() == r.tobytes()
        assert lg.tobytes() == lw.tobytes()

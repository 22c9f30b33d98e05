"""Zero phase error tracking feedforward, eqs. (19)-(20) (Tomizuka 1987).

P_o(z^-1) = z^-d B(z^-1) / A(z^-1), polynomials in ascending powers of z^-1.  B = B^a B^u:
B^a holds the acceptable zeros (cancelled), B^u the others (kept, mirrored):
    K_ff = z^d A(z^-1) B^u(z) / (B^a(z^-1) B^u(1)^2),
    P_o K_ff = B^u(z^-1) B^u(z) / B^u(1)^2 = |B^u(e^{jw})|^2 / B^u(1)^2   (real: zero phase).
A zero is unacceptable if it lies outside a circle of radius max_radius (unstable, on the circle,
or so slow that cancelling it rings) or within min_dist_minus1 of -1 (an oscillating inverse).
K_ff needs p = d + deg B^u future reference samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .repetitive import poly_response


def split_zeros(b, max_radius: float = 0.95, min_dist_minus1: float = 0.5, slow_real_max: float | None = None):
    """(B^a, B^u) with B = B^a B^u; b0 stays in B^a, B^u is monic in z^-1 (B^u = prod (1 - z_i z^-1)).

    slow_real_max: also accept real zeros in (0, slow_real_max): slow but not oscillatory, their
    inverse is a well-damped first-order recursion (a closed loop with integral action carries
    such a zero next to its slow pole)."""
    b = np.atleast_1d(np.asarray(b, float))
    if b.size == 0 or b[0] == 0:
        raise ValueError("B must start with b0 != 0 (put pure delays in d)")
    zeros = np.roots(b) if b.size > 1 else np.array([])
    bad = (np.abs(zeros) >= max_radius) | (np.abs(zeros + 1) <= min_dist_minus1)
    if slow_real_max is not None:
        slow = (np.abs(zeros.imag) <= 1e-12) & (zeros.real > 0) & (zeros.real < slow_real_max)
        bad &= ~slow
    # keep conjugate pairs together so both factors have real coefficients
    for i, z in enumerate(zeros):
        if abs(z.imag) > 1e-12:
            mate = np.argmin(np.abs(zeros - z.conj()))
            bad[i] = bad[mate] = bad[i] or bad[mate]
    b_a = b[0] * np.real(np.poly(zeros[~bad])) if np.any(~bad) else np.array([b[0]])
    b_u = np.real(np.poly(zeros[bad])) if np.any(bad) else np.array([1.0])
    return np.atleast_1d(b_a), np.atleast_1d(b_u)


@dataclass(frozen=True)
class ZpetcDesign:
    """K_ff = z^d A B^u(z) / (B^a B^u(1)^2): numerator taps num[i] on z^-(i - preview)."""

    d: int
    a: np.ndarray
    b: np.ndarray
    b_a: np.ndarray
    b_u: np.ndarray
    num: np.ndarray          # A(z^-1) B^u(z) / B^u(1)^2 as a z^-1 polynomial, advanced by `preview`
    preview: int             # p = d + deg B^u: future samples r[k+1..k+p] needed

    def k_ff(self, omega) -> np.ndarray:
        return poly_response(self.num, omega, self.preview) / poly_response(self.b_a, omega)

    def p_o(self, omega) -> np.ndarray:
        return poly_response(np.r_[np.zeros(self.d), self.b], omega) / poly_response(self.a, omega)

    def tracking_response(self, omega) -> np.ndarray:
        """P_o K_ff: real, |B^u|^2 / B^u(1)^2."""
        return self.p_o(omega) * self.k_ff(omega)


def design(b, a, d: int, max_radius: float = 0.95, min_dist_minus1: float = 0.5,
           slow_real_max: float | None = None) -> ZpetcDesign:
    """ZPETC for P_o = z^-d B / A (ascending z^-1 coefficients); slow_real_max as in split_zeros."""
    b = np.atleast_1d(np.asarray(b, float))
    a = np.atleast_1d(np.asarray(a, float))
    if a.size == 0 or a[0] == 0:
        raise ValueError("A must start with a non-zero coefficient")
    if int(d) != d or d < 0:
        raise ValueError(f"delay d must be a non-negative integer, got {d}")
    b, a = b / a[0], a / a[0]
    b_a, b_u = split_zeros(b, max_radius, min_dist_minus1, slow_real_max)
    bu1 = float(np.sum(b_u))
    if abs(bu1) < 1e-12:
        raise ValueError("B^u(1) = 0: the plant has a zero at z = 1 (no DC gain to invert)")
    num = np.convolve(b_u[::-1], a) / bu1 ** 2       # B^u(z) = z^{mu} * reversed taps in z^-1
    return ZpetcDesign(int(d), a, b, b_a, b_u, num, int(d) + b_u.size - 1)


def from_discrete_tf(num_z, den_z, **kw) -> ZpetcDesign:
    """Design from scipy-style descending-power z coefficients (e.g. cont2discrete output)."""
    num = np.trim_zeros(np.atleast_1d(np.asarray(num_z, float)).ravel(), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den_z, float)).ravel(), "f")
    if num.size == 0:
        raise ValueError("plant numerator is zero")
    if num.size > den.size:
        raise ValueError("plant must be proper")
    return design(num, den, den.size - num.size, **kw)


class ZpetcFeedforward:
    """Per-sample u_ff[k] from the preview r[k+1..k+p]; past samples come from earlier previews.

    w[k] = sum_i num_i r[k + p - i] needs r[k-n_a .. k+p]: the object keeps r[k], r[k-1], ... from
    earlier calls (preview[0] of step k-1 is r[k]), initialised to r_past at reset (reference at rest
    before the start).  Then B^a(z^-1) u = w runs as a recursion (B^a has stable zeros only).
    """

    def __init__(self, des: ZpetcDesign, r_past: float = 0.0):
        self.des = des
        self.p = max(des.preview, 1)
        self.reset(r_past)

    def reset(self, r_past: float = 0.0) -> None:
        nhist = self.des.num.size - self.des.preview        # r[k], r[k-1], ... needed
        self._hist = np.full(max(nhist, 0), float(r_past))   # newest first
        self._u = np.zeros(self.des.b_a.size - 1)             # u[k-1], u[k-2], ...

    def step(self, preview) -> float:
        r = np.asarray(preview, float)
        if r.shape != (self.p,):
            raise ValueError(f"preview must hold r[k+1..k+{self.p}] ({self.p} samples), got shape {r.shape}")
        des = self.des
        window = np.r_[r[::-1][self.p - des.preview:], self._hist]     # r[k+P], ..., r[k], r[k-1], ...
        w = float(des.num @ window[:des.num.size])
        ba = des.b_a
        u = (w - float(ba[1:] @ self._u)) / ba[0]
        if self._u.size:
            self._u = np.r_[u, self._u[:-1]]
        if self._hist.size:
            self._hist = np.r_[r[0], self._hist[:-1]]
        return u

    def apply(self, reference_periodic) -> np.ndarray:
        """Periodic steady-state u_ff for one period of a periodic reference (exact, by DFT)."""
        r = np.asarray(reference_periodic, float)
        n = r.size
        w = 2 * np.pi * np.arange(n // 2 + 1) / n
        return np.fft.irfft(np.fft.rfft(r) * self.des.k_ff(w), n)

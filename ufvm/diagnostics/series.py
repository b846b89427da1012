"""Time-series diagnostics of the travelling vortex (sections IV.A and IV.D).

* :func:`fit_line`            least squares y = a x + b with R^2
* :func:`convective_speed`    dX_c/dt by a linear fit of the centroid track (paper: ~14 % of
                               the peak inlet velocity)
* :func:`mean_height`         mean Y_c over an X window (paper: Y/h_jet = -0.27)
* :func:`decay_rate`          eps = dL_vx/dt, eq. 31, least-squares slope over a window
* :func:`decay_fit`           eq. 31 with the cell-crossing oscillation modelled (a Fourier
                               series in the core's cell phase) and a correlation-robust error
* :func:`cell_phase`, :func:`remove_cell_oscillation`, :func:`hac_stderr`   its parts
* :func:`peak_vorticity_increase`   W of eq. 29 (volumetric vs one-way run, common-X average)
* :func:`decay_rate_change`   E of eq. 32
* :class:`VortexTracker`      accumulates :func:`ufvm.diagnostics.vortex.measure_vortex`
                               snapshots step by step, re-seeding the window on the last centre

Windows are given in X (the centroid's streamwise position, metres from the inlet); the
paper averages while the vortex travels X = 5.2 h_jet .. 5.8 h_jet (h_jet = 0.1 m, Table IV).
Sign convention of E: docs/decisions.md "Diagnostics: signs of eps and E".  The cell-crossing
oscillation of L_vx and its estimators: docs/decisions.md "Vortex-tube study: L_vx across the
cells".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

H_JET = 0.1  # [m] jet height, Table IV
X_WINDOW = (5.2 * H_JET, 5.8 * H_JET)  # [m] averaging window of W and E (eqs 29, 32)


def fit_line(x, y):
    """Least-squares line y = slope x + intercept; returns (slope, intercept, R^2)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size < 2:
        raise ValueError("fit_line needs at least 2 points")
    slope, icpt = np.polyfit(x, y, 1)
    res = y - (slope * x + icpt)
    ss = ((y - y.mean()) ** 2).sum()
    r2 = 1.0 - (res**2).sum() / ss if ss > 0 else 1.0
    return float(slope), float(icpt), float(r2)


def _select(t, X=None, x_window=None, t_window=None):
    t = np.asarray(t, dtype=float)
    m = np.ones(t.shape, dtype=bool)
    if x_window is not None:
        if X is None:
            raise ValueError("an X window needs the X series")
        X = np.asarray(X, dtype=float)
        m &= (X >= x_window[0]) & (X <= x_window[1])
    if t_window is not None:
        m &= (t >= t_window[0]) & (t <= t_window[1])
    if m.sum() < 2:
        raise ValueError(f"fewer than 2 samples in the window (x_window={x_window}, t_window={t_window})")
    return m


def convective_speed(t, X, x_window=None, t_window=None):
    """Convective speed U_c = slope of a least-squares line X_c(t) over the window."""
    m = _select(t, X, x_window, t_window)
    return fit_line(np.asarray(t, float)[m], np.asarray(X, float)[m])[0]


def mean_height(Y, X=None, x_window=None):
    """Mean (and standard deviation) of Y_c over samples with X_c in ``x_window``: (mean, std)."""
    Y = np.asarray(Y, dtype=float)
    m = _select(np.zeros_like(Y), X, x_window) if x_window is not None else np.ones(Y.shape, bool)
    return float(Y[m].mean()), float(Y[m].std())


def decay_rate(t, L, X=None, x_window=None, t_window=None):
    """eps = dL_vx/dt (eq. 31): least-squares slope of L(t) over the samples in the window
    (the mean rate over the window).  Signed: a decaying L > 0 gives eps < 0."""
    m = _select(t, X, x_window, t_window)
    return fit_line(np.asarray(t, float)[m], np.asarray(L, float)[m])[0]


def cell_phase(X, cell, origin=0.0):
    """Where the core is within its cell along the travel: (X - origin)/cell mod 1, in [0, 1).
    On a uniform grid of spacing ``cell`` every cell-dependent error of a measurement about a
    translating core (the cells entering and leaving a disc, the peak cell) is a periodic
    function of this phase."""
    return np.mod((np.asarray(X, dtype=float) - origin) / float(cell), 1.0)


def _phase_columns(phase, harmonics):
    cols = []
    for k in range(1, int(harmonics) + 1):
        a = 2.0 * np.pi * k * phase
        cols += [np.cos(a), np.sin(a)]
    return cols


def hac_stderr(A, res, lag):
    """Standard errors of the least-squares coefficients of design A (n, p) with residuals res
    that are correlated in time: the Newey-West (Bartlett-kernel) estimate with ``lag``
    samples, (A'A)^-1 S (A'A)^-1 with S = sum_l w_l sum_t e_t e_{t-l} (a_t a_{t-l}' + ...),
    w_l = 1 - l/(lag+1).  lag = 0 is White's heteroscedasticity-robust error."""
    A = np.asarray(A, dtype=float)
    e = np.asarray(res, dtype=float)
    Ae = A * e[:, None]
    S = Ae.T @ Ae
    for k in range(1, int(lag) + 1):
        if k >= e.size:
            break
        G = Ae[k:].T @ Ae[:-k]
        S += (1.0 - k / (lag + 1.0)) * (G + G.T)
    Q = np.linalg.inv(A.T @ A)
    return np.sqrt(np.abs(np.diag(Q @ S @ Q)))


@dataclass
class DecayFit:
    """eq. 31 fitted over a window: ``eps`` the mean rate dL/dt; ``stderr`` its Newey-West
    error (residuals correlated over ``lag`` samples), ``stderr_ols`` the textbook error that
    takes the residuals as independent; ``harmonics`` of the cell-phase model (0: the plain
    line); the residual's rms and peak-to-peak; ``decay`` = |eps| x the window's duration."""

    eps: float
    stderr: float
    stderr_ols: float
    n: int
    harmonics: int
    lag: int
    residual_rms: float
    residual_ptp: float
    decay: float


def decay_fit(t, L, X=None, x_window=None, t_window=None, cell=None, harmonics=8, origin=0.0, lag=None):
    """eps = dL_vx/dt (eq. 31) over the window, by least squares of

        L(t) = a + eps (t - <t>) + sum_{k=1..harmonics} c_k cos(2 pi k phi) + s_k sin(2 pi k phi),

    phi = :func:`cell_phase` (X, cell, origin): the oscillation of the sum over the core cells
    (eq. 30) as the core crosses the cells is a periodic function of where the core is within
    its cell, so its part of L is fitted and left out of the rate.  ``cell=None`` (or
    ``harmonics=0``) fits the plain line, eps = :func:`decay_rate`.  The error: Newey-West with
    ``lag`` samples (default: two cell crossings when ``cell`` is given, else the usual
    4 (n/100)^(2/9)), because the residuals are not independent samples."""
    t = np.asarray(t, dtype=float)
    L = np.asarray(L, dtype=float)
    m = _select(t, X, x_window, t_window)
    tm, Lm = t[m], L[m]
    K = int(harmonics) if cell is not None else 0
    cols = [np.ones_like(tm), tm - tm.mean()]
    if K:
        if X is None:
            raise ValueError("the cell-phase model needs the X series")
        Xm = np.asarray(X, float)[m]
        n_cross = abs(Xm[-1] - Xm[0]) / float(cell)
        if n_cross < 2.0 or Xm.size < 4 * (2 * K + 2):
            raise ValueError(f"the window spans {n_cross:.3g} cell crossings in {Xm.size} samples: the cell-phase "
                             f"model of {K} harmonics needs >= 2 crossings and >= {4 * (2 * K + 2)} samples")
        cols += _phase_columns(cell_phase(Xm, cell, origin), K)
    A = np.column_stack(cols)
    if A.shape[0] <= A.shape[1]:
        raise ValueError(f"{A.shape[0]} samples for {A.shape[1]} coefficients")
    c, *_ = np.linalg.lstsq(A, Lm, rcond=None)
    res = Lm - A @ c
    n, p = A.shape
    if lag is None:
        if cell is not None and X is not None:
            Xm = np.asarray(X, float)[m]
            per = n * float(cell) / max(abs(Xm[-1] - Xm[0]), 1e-300)  # samples per cell crossing
            lag = int(np.ceil(2.0 * per))
        else:
            lag = int(np.floor(4.0 * (n / 100.0) ** (2.0 / 9.0)))
    lag = int(min(max(lag, 0), n - 1))
    ols = np.sqrt((res @ res) / (n - p) * np.linalg.inv(A.T @ A)[1, 1])
    se = hac_stderr(A, res, lag)[1]
    return DecayFit(float(c[1]), float(se), float(ols), int(n), K, lag, float(res.std()), float(np.ptp(res)),
                    float(abs(c[1]) * (tm[-1] - tm[0])))


def remove_cell_oscillation(t, y, X, cell, harmonics=8, degree=2, origin=0.0, x_window=None):
    """y minus its fitted cell-phase part (the same Fourier series as :func:`decay_fit`, beside
    a polynomial of ``degree`` in t for the slow change), on the samples with X in
    ``x_window`` (all when None): (mask of those samples, cleaned y there)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    m = _select(t, X, x_window) if x_window is not None else np.ones(t.shape, bool)
    tm = t[m] - t[m].mean()
    scale = max(np.ptp(tm), 1e-300)
    poly = [(tm / scale) ** k for k in range(int(degree) + 1)]
    per = _phase_columns(cell_phase(np.asarray(X, float)[m], cell, origin), harmonics)
    A = np.column_stack(poly + per)
    c, *_ = np.linalg.lstsq(A, y[m], rcond=None)
    return m, y[m] - (A[:, len(poly):] @ c[len(poly):] if per else 0.0)


def _common_x(x_window, n):
    return np.linspace(x_window[0], x_window[1], n)


def _interp_on(Xs, ys, xq):
    Xs = np.asarray(Xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    o = np.argsort(Xs)
    Xs, ys = Xs[o], ys[o]
    if xq[0] < Xs[0] - 1e-12 or xq[-1] > Xs[-1] + 1e-12:
        raise ValueError(f"series covers X = {Xs[0]:.4g}..{Xs[-1]:.4g}, window needs {xq[0]:.4g}..{xq[-1]:.4g}")
    return np.interp(xq, Xs, ys)


def peak_vorticity_increase(X_ref, wp_ref, X_vol, wp_vol, x_window=X_WINDOW, n=201, mode="ratio_of_means"):
    """W of eq. 29 [%]: relative increase of the peak vorticity of the volumetric-coupling run
    (hat omega_p) over the one-way run (omega_p).  Both series (X_c, omega_p) are interpolated
    onto a common X grid of ``n`` points spanning ``x_window`` and averaged there:
    ``mode="ratio_of_means"``: (<hat w> - <w>)/<w>;  ``"mean_of_ratio"``: <(hat w - w)/w>.
    (the vortex travels at nearly constant speed, so the X average is the time average.)"""
    xq = _common_x(x_window, n)
    a = _interp_on(X_ref, np.abs(wp_ref), xq)
    b = _interp_on(X_vol, np.abs(wp_vol), xq)
    if mode == "ratio_of_means":
        return float((b.mean() - a.mean()) / a.mean() * 100.0)
    if mode == "mean_of_ratio":
        return float(np.mean((b - a) / a) * 100.0)
    raise ValueError(f"unknown mode {mode!r} (ratio_of_means, mean_of_ratio)")


def decay_rate_change(t_ref, L_ref, X_ref, t_vol, L_vol, X_vol, x_window=X_WINDOW, cell=None, harmonics=8):
    """E of eq. 32 [%]: (hat eps - eps)/eps * 100 with eps (one-way run) and hat eps
    (volumetric run) the least-squares slopes dL_vx/dt of each run over the samples whose
    centroid lies in ``x_window``.  The ratio is invariant under L -> -L, so the sign of L
    (clockwise/ccw) does not matter; E > 0 means faster decay with volumetric coupling
    (|hat eps| > |eps| with eps, hat eps of the same sign).  With ``cell``, each rate is
    :func:`decay_fit`'s with the cell-crossing oscillation modelled (``harmonics``)."""
    if cell is None:
        e_ref = decay_rate(t_ref, L_ref, X_ref, x_window)
        e_vol = decay_rate(t_vol, L_vol, X_vol, x_window)
    else:
        e_ref = decay_fit(t_ref, L_ref, X_ref, x_window, cell=cell, harmonics=harmonics).eps
        e_vol = decay_fit(t_vol, L_vol, X_vol, x_window, cell=cell, harmonics=harmonics).eps
    if e_ref == 0:
        raise ZeroDivisionError("one-way decay rate is zero: E undefined")
    return float((e_vol - e_ref) / e_ref * 100.0)


class VortexTracker:
    """Accumulate vortex snapshots over a run.

    ``tracker.update(t, centroid, volume, omega, u)`` measures one step with
    :func:`ufvm.diagnostics.vortex.measure_vortex` (window seeded on the last centre, or on
    ``seed`` at the first call) and appends it; ``tracker.arrays()`` gives a dict of numpy
    arrays (t, xc, yc, omega_peak, l_vx, gamma, r_core)."""

    def __init__(self, window_radius, core_r, thickness, seed=None, rho=1000.0, sense=-1, walls=(),
                 wall_margin=0.0, bounds=None, plane=(0, 1), component=2, measure_core=True):
        self.kw = dict(window_radius=window_radius, core_r=core_r, thickness=thickness, rho=rho, sense=sense,
                       walls=walls, wall_margin=wall_margin, bounds=bounds, plane=plane, component=component,
                       measure_core=measure_core)
        self.seed = seed
        self.snapshots = []

    def update(self, t, centroid, volume, omega, u):
        from ufvm.diagnostics.vortex import measure_vortex

        s = measure_vortex(t, centroid, volume, omega, u, self.seed, **self.kw)
        self.seed = (s.xc, s.yc)
        self.snapshots.append(s)
        return s

    def arrays(self):
        if not self.snapshots:
            return {}
        keys = asdict(self.snapshots[0]).keys()
        return {k: np.array([getattr(s, k) for s in self.snapshots]) for k in keys}

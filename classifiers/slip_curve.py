"""The slip-vs-slope curve: Bayesian linear regression on Gaussian basis functions, refit online.

Slip paper Sec. 3.3.2, eqs. 4-7: the slip ratio ``t`` at slope ``x`` (degrees) is modelled as
``t = w^T phi(x) + eps`` with Gaussian basis functions ``phi_j(x) = exp(-(x - mu_j)^2 / (2 sigma^2))``
and ``w`` fitted by least squares. Choices made here, and why:

- **Basis.** ``M`` Gaussians with centres evenly spaced from the smallest to the largest slope seen
  (the largest centre *at* the largest slope seen, as the paper does), plus a constant column
  (Bishop's ``phi_0 = 1``), so that ``M = 1`` is a constant plus one bump, not a curve forced
  through zero.
- **Least squares, regularised by evidence.** Plain least squares on overlapping Gaussians is
  ill-conditioned; the weights get the isotropic Gaussian prior ``N(0, alpha^-1 I)`` of Bayesian
  linear regression and the noise precision is ``beta``. ``alpha`` and ``beta`` are set by
  maximising the marginal likelihood (evidence approximation, Bishop PRML Sec. 3.5.2), so the
  posterior mean is the least-squares fit with a data-driven ridge ``alpha / beta`` and there is
  no extra knob. The posterior gives the **predictive distribution** ``N(m^T phi(x),
  1/beta + phi(x)^T S phi(x))``: a mean slip and a standard deviation, from which a slip risk
  becomes a probability (``classifiers.slip_risk``).
- **M and sigma** by K-fold cross-validation (folds shuffled with ``random_state``) over
  ``n_basis_grid x sigma_grid_deg``, scored by held-out mean squared error; the *simplest* model
  within one standard error of the best wins (fewest basis functions, then the widest ones), so
  an irregular data set (the paper's gravel) is not overfitted.
- **Online refit.** The fit depends on the data only through the sufficient statistics
  ``Phi^T Phi``, ``Phi^T t``, ``t^T t`` and ``n`` for the current basis. :meth:`SlipCurve.learn_one`
  adds each new sample to them exactly (a rank-one update; the posterior is re-solved lazily on the
  next prediction), so the streamed fit equals the batch fit on the same samples. Samples are kept
  in a bounded window (``window`` newest samples, ``None`` for all): the evicted sample's
  contribution is subtracted exactly, so the curve follows ground whose behaviour changes
  (compaction, wear: the paper's future work) and memory stays bounded. The raw samples of the
  window are needed anyway, because a slope steeper (or shallower) than any seen re-places the
  centres, and then the statistics are rebuilt from the window. ``M`` and ``sigma`` are searched
  again by cross-validation on the window when the number of samples learned reaches
  ``min_samples``, then doubles (``2 min_samples``, ``4 min_samples``, ...), and every ``window``
  samples once the window is full.
- **Beyond the slopes seen.** Below the smallest slope seen the prediction holds the edge
  value. Above the largest it continues along the curve's gradient at that edge (or flat if the
  gradient is negative: slip grows with slope, so steeper ground is never predicted to slip
  *less* than the steepest seen), and its variance grows with the gradient's posterior variance
  times the distance squared: a rover meeting a steeper slope than it has ever climbed gets a
  rising slip and a widening band, not the last value with false confidence.
  ``slope_range_deg_`` says what the seen range is.

Model state (``get_state``/``from_state``) is plain JSON-able values plus numpy arrays: no pickle.
"""

from __future__ import annotations

import math
import numbers
from collections import deque

import numpy as np
from sklearn.exceptions import NotFittedError

from classifiers.params import ParamsMixin

__all__ = ["SlipCurve", "gaussian_design", "basis_centres", "evidence_posterior", "NotFittedError"]

_KIND = "SlipCurve"
_STATE_VERSION = 1
_BETA_MAX = 1e8  # noise std >= 1e-4 in slip ratio: keeps noiseless data from an infinite precision
_ALPHA_MIN, _ALPHA_MAX = 1e-8, 1e8
_MIN_SPAN_DEG = 1.0  # centres spread over at least this many degrees, even if all slopes are equal


def basis_centres(lo_deg: float, hi_deg: float, n_basis: int) -> np.ndarray:
    """``n_basis`` centres evenly spaced on [lo, hi], the last at ``hi`` (the largest slope seen).

    A range narrower than 1 degree is widened downwards (the largest centre stays at ``hi``).
    One basis function sits at ``hi``.
    """
    lo, hi = float(lo_deg), float(hi_deg)
    if hi - lo < _MIN_SPAN_DEG:
        lo = hi - _MIN_SPAN_DEG
    if n_basis == 1:
        return np.array([hi])
    return np.linspace(lo, hi, int(n_basis))


def gaussian_design(slope_deg, centres_deg, sigma_deg: float) -> np.ndarray:
    """Design matrix ``[1, phi_1(x), ..., phi_M(x)]`` (eq. 7 plus a constant column), shape (n, M + 1)."""
    x = np.asarray(slope_deg, dtype=np.float64).reshape(-1, 1)
    mu = np.asarray(centres_deg, dtype=np.float64).reshape(1, -1)
    out = np.empty((x.shape[0], mu.shape[1] + 1))
    out[:, 0] = 1.0
    np.exp(-((x - mu) ** 2) / (2.0 * float(sigma_deg) ** 2), out=out[:, 1:])
    return out


def evidence_posterior(PP, Pt, tt: float, n: float, max_iter: int = 100, tol: float = 1e-9):
    """Posterior of Bayesian linear regression with alpha, beta maximising the evidence.

    From the sufficient statistics ``PP = Phi^T Phi`` (D, D), ``Pt = Phi^T t`` (D,), ``tt = t^T t``
    and the sample count ``n`` (Bishop PRML eqs. 3.87-3.95: re-estimate ``gamma``, ``alpha =
    gamma / m^T m``, ``beta = (n - gamma) / E_D`` until they settle). Starts from alpha = 1e-2 and
    beta = 1 / var(t) every time, so the result depends on the statistics only (a resumed model
    gives the same numbers). Returns ``(m, S, alpha, beta)`` with ``S`` the posterior covariance.
    """
    PP = np.asarray(PP, dtype=np.float64)
    Pt = np.asarray(Pt, dtype=np.float64)
    n = float(n)
    mean_t = Pt[0] / n if n > 0 else 0.0  # column 0 is the constant: Pt[0] = sum t
    var_t = max(tt / n - mean_t**2, 1e-6) if n > 0 else 1.0
    alpha, beta = 1e-2, 1.0 / var_t
    lam, V = np.linalg.eigh(0.5 * (PP + PP.T))
    lam = np.maximum(lam, 0.0)
    Vt_Pt = V.T @ Pt
    for _ in range(max_iter):
        # m = beta (alpha I + beta PP)^-1 Pt, in PP's eigenbasis; E_D = |t - Phi m|^2 from the statistics
        d = alpha + beta * lam
        m_eig = beta * Vt_Pt / d
        e_d = max(tt - 2.0 * float(m_eig @ Vt_Pt) + float((lam * m_eig) @ m_eig), 0.0)
        gamma = float((beta * lam / d).sum())
        mm = float(m_eig @ m_eig)
        new_alpha = min(max(gamma / mm, _ALPHA_MIN), _ALPHA_MAX) if mm > 0 else _ALPHA_MAX
        new_beta = min((n - gamma) / e_d, _BETA_MAX) if e_d > 0 and n > gamma else _BETA_MAX
        done = abs(new_alpha - alpha) <= tol * alpha and abs(new_beta - beta) <= tol * beta
        alpha, beta = new_alpha, new_beta
        if done:
            break
    A_inv_diag = 1.0 / (alpha + beta * lam)
    m = V @ (beta * Vt_Pt * A_inv_diag)
    S = (V * A_inv_diag) @ V.T
    return m, S, float(alpha), float(beta)


def _kfold(n: int, n_folds: int, seed) -> list[np.ndarray]:
    order = np.random.default_rng(seed).permutation(n)
    return [np.sort(f) for f in np.array_split(order, n_folds)]


class SlipCurve(ParamsMixin):
    """Slip ratio as a function of slope (degrees) for one terrain; batch or online.

    Parameters
    ----------
    n_basis_grid : tuple of int
        Candidate numbers of Gaussian basis functions ``M`` (eq. 5).
    sigma_grid_deg : tuple of float
        Candidate basis widths ``sigma`` in degrees (eq. 7).
    cv_folds : int
        Folds of the cross-validated grid search (fewer when there are fewer samples).
    window : int or None
        Keep only the newest ``window`` samples (online forgetting); None keeps all.
    min_samples : int
        Samples needed before the curve predicts (and before the first grid search).
    random_state : int
        Seed of the cross-validation folds. The same samples and seed give the same curve.
    """

    def __init__(self, n_basis_grid=(1, 2, 3, 4, 5, 6, 8, 10), sigma_grid_deg=(0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0),
                 cv_folds: int = 5, window: int | None = None, min_samples: int = 10, random_state: int = 0):
        self.n_basis_grid = n_basis_grid
        self.sigma_grid_deg = sigma_grid_deg
        self.cv_folds = cv_folds
        self.window = window
        self.min_samples = min_samples
        self.random_state = random_state

    # -- scikit-learn parameter protocol --------------------------------------------------
    _PARAM_NAMES = ("n_basis_grid", "sigma_grid_deg", "cv_folds", "window", "min_samples", "random_state")

    def __repr__(self) -> str:
        return f"SlipCurve(window={self.window}, cv_folds={self.cv_folds}, random_state={self.random_state})"

    def _validate_params(self) -> None:
        def bad(name, expected):
            raise ValueError(f"SlipCurve {name} must be {expected}; got {getattr(self, name)!r}")

        grid = tuple(self.n_basis_grid)
        if not grid or any(not isinstance(m, numbers.Integral) or m < 1 for m in grid):
            bad("n_basis_grid", "a non-empty sequence of integers >= 1")
        sig = tuple(self.sigma_grid_deg)
        if not sig or any(not (isinstance(s, numbers.Real) and math.isfinite(s) and s > 0) for s in sig):
            bad("sigma_grid_deg", "a non-empty sequence of positive numbers (degrees)")
        if not isinstance(self.cv_folds, numbers.Integral) or self.cv_folds < 2:
            bad("cv_folds", "an integer >= 2")
        if self.window is not None and (not isinstance(self.window, numbers.Integral) or self.window < 2):
            bad("window", "None or an integer >= 2")
        if not isinstance(self.min_samples, numbers.Integral) or self.min_samples < 3:
            bad("min_samples", "an integer >= 3")
        if self.window is not None and self.window < self.min_samples:
            bad("window", f"at least min_samples ({self.min_samples})")
        if not isinstance(self.random_state, numbers.Integral):
            bad("random_state", "an integer")

    # -- state ------------------------------------------------------------------------------
    def _reset(self) -> None:
        self._validate_params()
        self.x_window_ = deque(maxlen=self.window)
        self.t_window_ = deque(maxlen=self.window)
        self.n_seen_ = 0
        self.next_search_at_ = int(self.min_samples)
        self.n_basis_ = int(sorted(self.n_basis_grid)[len(self.n_basis_grid) // 2])
        self.sigma_deg_ = float(sorted(self.sigma_grid_deg)[len(self.sigma_grid_deg) // 2])
        self.lo_deg_ = math.inf
        self.hi_deg_ = -math.inf
        self.centres_deg_ = np.zeros(0)
        self.cv_scores_ = None
        self._clear_stats()

    def _clear_stats(self) -> None:
        D = self.centres_deg_.size + 1
        self.PP_ = np.zeros((D, D))
        self.Pt_ = np.zeros(D)
        self.tt_ = 0.0
        self._posterior = None

    def _rebuild_stats(self) -> None:
        """Centres for the seen range and statistics of the whole window for them."""
        self.centres_deg_ = basis_centres(self.lo_deg_, self.hi_deg_, self.n_basis_)
        x = np.fromiter(self.x_window_, dtype=np.float64, count=len(self.x_window_))
        t = np.fromiter(self.t_window_, dtype=np.float64, count=len(self.t_window_))
        Phi = gaussian_design(x, self.centres_deg_, self.sigma_deg_)
        self.PP_ = Phi.T @ Phi
        self.Pt_ = Phi.T @ t
        self.tt_ = float(t @ t)
        self._posterior = None

    @property
    def n_samples_(self) -> int:
        """Samples in the window (what the curve is fitted to)."""
        return len(self.x_window_)

    @property
    def slope_range_deg_(self) -> tuple[float, float]:
        """Smallest and largest slope in the window (the curve's support)."""
        self._check_fitted()
        return (float(min(self.x_window_)), float(max(self.x_window_)))

    # -- learning -----------------------------------------------------------------------------
    @staticmethod
    def _check_xy(slope_deg, slip):
        x = np.asarray(slope_deg, dtype=np.float64).ravel()
        t = np.asarray(slip, dtype=np.float64).ravel()
        if x.shape != t.shape:
            raise ValueError(f"slope_deg and slip must have the same length; got {x.size} and {t.size}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(t))):
            raise ValueError("slope_deg and slip must be finite numbers")
        return x, t

    def fit(self, slope_deg, slip) -> "SlipCurve":
        """Fit to all samples at once (in order: with a ``window``, only the last ``window`` count)."""
        x, t = self._check_xy(slope_deg, slip)
        if x.size < self.min_samples:
            raise ValueError(f"SlipCurve.fit needs at least min_samples={self.min_samples} samples; got {x.size}")
        self._reset()
        self.x_window_.extend(x.tolist())
        self.t_window_.extend(t.tolist())
        self.n_seen_ = int(x.size)
        self.lo_deg_, self.hi_deg_ = float(min(self.x_window_)), float(max(self.x_window_))
        self._search()
        self._schedule_next_search()
        return self

    def learn_one(self, slope_deg: float, slip: float) -> "SlipCurve":
        """Add one streamed (slope, slip) sample; exact rank-one update of the fit."""
        x, t = float(slope_deg), float(slip)
        if not (math.isfinite(x) and math.isfinite(t)):
            raise ValueError(f"slope_deg and slip must be finite; got {slope_deg!r}, {slip!r}")
        if not hasattr(self, "x_window_"):
            self._reset()
        evicted = None
        if self.window is not None and len(self.x_window_) == self.window:
            evicted = (self.x_window_[0], self.t_window_[0])
        self.x_window_.append(x)
        self.t_window_.append(t)
        self.n_seen_ += 1
        if evicted is not None and evicted[0] in (self.lo_deg_, self.hi_deg_):
            lo, hi = float(min(self.x_window_)), float(max(self.x_window_))
        else:
            lo, hi = min(self.lo_deg_, x), max(self.hi_deg_, x)
        if self.n_seen_ >= self.next_search_at_:
            self.lo_deg_, self.hi_deg_ = lo, hi
            self._search()
            self._schedule_next_search()
        elif (lo, hi) != (self.lo_deg_, self.hi_deg_):
            self.lo_deg_, self.hi_deg_ = lo, hi
            self._rebuild_stats()
        else:
            changes = [(x, t, 1.0)] + ([(evicted[0], evicted[1], -1.0)] if evicted is not None else [])
            for xi, ti, sign in changes:
                phi = gaussian_design([xi], self.centres_deg_, self.sigma_deg_)[0]
                self.PP_ += sign * np.outer(phi, phi)
                self.Pt_ += sign * ti * phi
                self.tt_ += sign * ti * ti
            self._posterior = None
        return self

    def update(self, slope_deg, slip) -> "SlipCurve":
        """Learn a stream of samples in order (``learn_one`` for each)."""
        x, t = self._check_xy(slope_deg, slip)
        for xi, ti in zip(x.tolist(), t.tolist()):
            self.learn_one(xi, ti)
        return self

    def _schedule_next_search(self) -> None:
        nxt = 2 * self.n_seen_
        if self.window is not None:
            nxt = min(nxt, self.n_seen_ + self.window)
        self.next_search_at_ = int(max(nxt, self.n_seen_ + 1))

    def _search(self) -> None:
        """Choose M and sigma by cross-validation on the window, then rebuild the statistics."""
        x = np.fromiter(self.x_window_, dtype=np.float64, count=len(self.x_window_))
        t = np.fromiter(self.t_window_, dtype=np.float64, count=len(self.t_window_))
        n = x.size
        grid = [(int(m), float(s)) for m in sorted(set(self.n_basis_grid)) for s in sorted(set(self.sigma_grid_deg), reverse=True)]
        if n < self.min_samples:
            self._rebuild_stats()
            return
        folds = _kfold(n, min(int(self.cv_folds), n), self.random_state)
        train_masks = []
        for f in folds:
            mask = np.ones(n, dtype=bool)
            mask[f] = False
            train_masks.append(mask)
        mean_mse, se_mse = np.empty(len(grid)), np.empty(len(grid))
        for g, (m, s) in enumerate(grid):
            Phi = gaussian_design(x, basis_centres(self.lo_deg_, self.hi_deg_, m), s)
            sq = np.empty(n)
            for f, mask in zip(folds, train_masks):
                P = Phi[mask]
                w, _, _, _ = evidence_posterior(P.T @ P, P.T @ t[mask], float(t[mask] @ t[mask]), float(mask.sum()))
                sq[f] = (Phi[f] @ w - t[f]) ** 2
            fold_mse = np.array([sq[f].mean() for f in folds])
            mean_mse[g] = fold_mse.mean()
            se_mse[g] = fold_mse.std(ddof=1) / math.sqrt(len(folds)) if len(folds) > 1 else 0.0
        best = int(np.argmin(mean_mse))
        limit = mean_mse[best] + se_mse[best]
        chosen = next(g for g in range(len(grid)) if mean_mse[g] <= limit)  # grid: fewest M first, widest sigma first
        self.n_basis_, self.sigma_deg_ = grid[chosen]
        self.cv_scores_ = {"n_basis": [m for m, _ in grid], "sigma_deg": [s for _, s in grid],
                           "mse": mean_mse.tolist(), "se": se_mse.tolist()}
        self._rebuild_stats()

    # -- prediction ---------------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "x_window_") or len(self.x_window_) < self.min_samples:
            n = len(self.x_window_) if hasattr(self, "x_window_") else 0
            raise NotFittedError(f"This SlipCurve has {n} samples; it predicts after min_samples={self.min_samples}.")

    @property
    def is_fitted(self) -> bool:
        return hasattr(self, "x_window_") and len(self.x_window_) >= self.min_samples

    def _solve(self):
        if self._posterior is None:
            self._posterior = evidence_posterior(self.PP_, self.Pt_, self.tt_, float(len(self.x_window_)))
        return self._posterior

    @property
    def coef_(self) -> np.ndarray:
        """Posterior mean weights ``[w_0 (constant), w_1, ..., w_M]``."""
        self._check_fitted()
        return self._solve()[0].copy()

    @property
    def alpha_(self) -> float:
        """Prior precision of the weights (evidence maximum)."""
        self._check_fitted()
        return self._solve()[2]

    @property
    def noise_std_(self) -> float:
        """Standard deviation of the slip noise, ``beta^-1/2`` (evidence maximum)."""
        self._check_fitted()
        return 1.0 / math.sqrt(self._solve()[3])

    def predict(self, slope_deg, return_std: bool = False):
        """Mean slip at ``slope_deg`` (and the predictive standard deviation if ``return_std``).

        Below the smallest slope seen the curve holds its edge value; above the largest it is
        extended along its gradient there, never downwards (see the module docstring).
        """
        self._check_fitted()
        x = np.asarray(slope_deg, dtype=np.float64)
        shape = x.shape
        lo, hi = self.slope_range_deg_
        xr = x.ravel()
        xc = np.clip(xr, lo, hi)
        m, S, _, beta = self._solve()
        Phi = gaussian_design(xc, self.centres_deg_, self.sigma_deg_)
        mean = Phi @ m
        d = np.where(xr > hi, xr - hi, 0.0)
        beyond = d > 0
        if beyond.any():
            phi_hi = gaussian_design([hi], self.centres_deg_, self.sigma_deg_)[0]
            dphi = np.zeros_like(phi_hi)
            dphi[1:] = -(hi - self.centres_deg_) / self.sigma_deg_**2 * phi_hi[1:]
            grad = float(dphi @ m)
            mean = mean + max(grad, 0.0) * d
        mean = np.where(np.isnan(xr), np.nan, mean).reshape(shape)
        if not return_std:
            return mean
        var = 1.0 / beta + np.einsum("ij,jk,ik->i", Phi, S, Phi)
        if beyond.any():
            # var(f(hi) + g d) with the gradient g as uncertain as the posterior says
            var = var + 2.0 * d * float(phi_hi @ S @ dphi) + d**2 * float(dphi @ S @ dphi)
        std = np.sqrt(np.maximum(var, 0.0))
        return mean, np.where(np.isnan(xr), np.nan, std).reshape(shape)

    def score(self, slope_deg, slip) -> float:
        """Coefficient of determination R^2 of the mean prediction (scikit-learn's regressor score)."""
        x, t = self._check_xy(slope_deg, slip)
        resid = t - self.predict(x)
        tot = float(((t - t.mean()) ** 2).sum())
        return 1.0 - float((resid**2).sum()) / tot if tot > 0 else 0.0

    def curve_params(self) -> dict:
        """The fitted curve as plain numbers (for ``--json`` and reports)."""
        self._check_fitted()
        m, _, alpha, beta = self._solve()
        lo, hi = self.slope_range_deg_
        return {"n_basis": int(self.n_basis_), "sigma_deg": float(self.sigma_deg_),
                "centres_deg": self.centres_deg_.tolist(), "weights": m.tolist(), "alpha": alpha,
                "noise_std": 1.0 / math.sqrt(beta), "n_samples": self.n_samples_, "n_seen": int(self.n_seen_),
                "slope_range_deg": [lo, hi]}

    # -- persistence ------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Parameters and learned state as JSON-able values and numpy arrays (no pickle)."""
        params = self.get_params()
        params["n_basis_grid"] = [int(v) for v in params["n_basis_grid"]]
        params["sigma_grid_deg"] = [float(v) for v in params["sigma_grid_deg"]]
        state = {"kind": _KIND, "version": _STATE_VERSION, "params": params, "fitted": hasattr(self, "x_window_")}
        if not state["fitted"]:
            return state
        state.update({
            "x_window": np.array(self.x_window_, dtype=np.float64), "t_window": np.array(self.t_window_, dtype=np.float64),
            "n_seen": int(self.n_seen_), "next_search_at": int(self.next_search_at_), "n_basis": int(self.n_basis_),
            "sigma_deg": float(self.sigma_deg_), "lo_deg": float(self.lo_deg_), "hi_deg": float(self.hi_deg_),
            "centres_deg": self.centres_deg_.copy(), "PP": self.PP_.copy(), "Pt": self.Pt_.copy(), "tt": float(self.tt_),
        })
        return state

    @classmethod
    def from_state(cls, state: dict) -> "SlipCurve":
        """Rebuild a curve from :meth:`get_state`'s output; it predicts and learns on as the original would."""
        if state.get("kind") != _KIND or state.get("version") != _STATE_VERSION:
            raise ValueError(f"not a {_KIND} state of version {_STATE_VERSION}; got kind {state.get('kind')!r}, "
                             f"version {state.get('version')!r}")
        p = dict(state["params"])
        p["n_basis_grid"] = tuple(int(v) for v in p["n_basis_grid"])
        p["sigma_grid_deg"] = tuple(float(v) for v in p["sigma_grid_deg"])
        self = cls(**p)
        if not state["fitted"]:
            return self
        self._reset()
        self.x_window_.extend(np.asarray(state["x_window"], dtype=np.float64).tolist())
        self.t_window_.extend(np.asarray(state["t_window"], dtype=np.float64).tolist())
        self.n_seen_ = int(state["n_seen"])
        self.next_search_at_ = int(state["next_search_at"])
        self.n_basis_ = int(state["n_basis"])
        self.sigma_deg_ = float(state["sigma_deg"])
        self.lo_deg_, self.hi_deg_ = float(state["lo_deg"]), float(state["hi_deg"])
        self.centres_deg_ = np.array(state["centres_deg"], dtype=np.float64)
        self.PP_ = np.array(state["PP"], dtype=np.float64)
        self.Pt_ = np.array(state["Pt"], dtype=np.float64)
        self.tt_ = float(state["tt"])
        self._posterior = None
        return self

"""SlipCurve: Gaussian-basis Bayesian regression of slip on slope, batch and online."""

import json

import numpy as np
import pytest

from classifiers.slip_curve import NotFittedError, SlipCurve, basis_centres, evidence_posterior, gaussian_design


def soil_like(x):
    return 0.03 + 0.005 * x + 0.85 / (1.0 + np.exp(-(x - 17.0) / 1.5))


def samples(n, seed, law=soil_like, noise=0.035, hi=20.0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, hi, n)
    return x, law(x) + rng.normal(0.0, noise, n)


def test_largest_centre_at_largest_slope_seen():
    x, t = samples(200, 0)
    c = SlipCurve().fit(x, t)
    assert c.centres_deg_[-1] == pytest.approx(x.max())
    assert c.centres_deg_[0] == pytest.approx(x.min()) or c.n_basis_ == 1
    assert np.allclose(basis_centres(2.0, 8.0, 4), [2.0, 4.0, 6.0, 8.0])


def test_recovers_a_known_law_with_calibrated_uncertainty():
    x, t = samples(400, 1)
    c = SlipCurve(random_state=3).fit(x, t)
    grid = np.linspace(1.0, 19.0, 37)
    mean, std = c.predict(grid, return_std=True)
    assert np.max(np.abs(mean - soil_like(grid))) < 0.05
    assert c.noise_std_ == pytest.approx(0.035, rel=0.2)
    # about 95 % of fresh samples fall inside mean +- 2 std
    xt, tt = samples(2000, 2)
    m, s = c.predict(xt, return_std=True)
    inside = np.mean(np.abs(tt - m) <= 2 * s)
    assert 0.92 < inside < 0.98
    assert c.score(xt, tt) > 0.9


def test_posterior_mean_is_regularised_least_squares():
    # eq. 6 with the evidence ridge alpha / beta; and its residual is close to plain least squares
    rng = np.random.default_rng(4)
    x = rng.uniform(0, 10, 50)
    t = 0.1 + 0.04 * x + rng.normal(0, 0.02, 50)
    Phi = gaussian_design(x, basis_centres(x.min(), x.max(), 3), 2.0)
    m, S, alpha, beta = evidence_posterior(Phi.T @ Phi, Phi.T @ t, float(t @ t), 50)
    ridge = np.linalg.solve(Phi.T @ Phi + alpha / beta * np.eye(4), Phi.T @ t)
    assert np.allclose(m, ridge, rtol=1e-8, atol=1e-10)
    assert np.allclose(S, np.linalg.inv(alpha * np.eye(4) + beta * Phi.T @ Phi), rtol=1e-8, atol=1e-12)
    w_ls = np.linalg.lstsq(Phi, t, rcond=None)[0]
    rss_ls, rss = np.sum((Phi @ w_ls - t) ** 2), np.sum((Phi @ m - t) ** 2)
    assert rss_ls <= rss < 1.1 * rss_ls
    assert 1 / np.sqrt(beta) == pytest.approx(0.02, rel=0.3)


def test_grid_search_prefers_simple_models_on_linear_data_and_is_seeded():
    x, t = samples(300, 5, law=lambda x: 0.03 + 0.052 * x, noise=0.03, hi=12.0)
    a = SlipCurve(random_state=0).fit(x, t)
    b = SlipCurve(random_state=0).fit(x, t)
    assert (a.n_basis_, a.sigma_deg_) == (b.n_basis_, b.sigma_deg_)
    assert np.array_equal(a.predict(x), b.predict(x))
    sc = a.cv_scores_
    assert len(sc["mse"]) == len(a.n_basis_grid) * len(a.sigma_grid_deg)
    # one-standard-error rule: the first (fewest, widest) candidate within one SE of the best
    best = int(np.argmin(sc["mse"]))
    within = [g for g, e in enumerate(sc["mse"]) if e <= sc["mse"][best] + sc["se"][best]]
    assert (a.n_basis_, a.sigma_deg_) == (sc["n_basis"][within[0]], sc["sigma_deg"][within[0]])
    assert a.n_basis_ < max(a.n_basis_grid)
    grid = np.linspace(0.5, 11.5, 23)
    assert np.max(np.abs(a.predict(grid) - (0.03 + 0.052 * grid))) < 0.03


def test_online_equals_batch_for_fixed_hyperparameters():
    x, t = samples(150, 6)
    params = dict(n_basis_grid=(5,), sigma_grid_deg=(3.0,))
    batch = SlipCurve(**params).fit(x, t)
    online = SlipCurve(**params).update(x, t)
    grid = np.linspace(0, 20, 21)
    mb, sb = batch.predict(grid, return_std=True)
    mo, so = online.predict(grid, return_std=True)
    assert np.allclose(mb, mo, atol=1e-9) and np.allclose(sb, so, atol=1e-9)


def test_bounded_window_forgets_old_ground():
    # the ground changes: slip doubles; a windowed curve follows, an unbounded one averages
    x1, t1 = samples(300, 7, law=lambda x: 0.02 * x, noise=0.02, hi=10)
    x2, t2 = samples(300, 8, law=lambda x: 0.04 * x, noise=0.02, hi=10)
    small = dict(n_basis_grid=(2, 4), sigma_grid_deg=(3.0, 6.0))  # the search is not what is tested here
    win = SlipCurve(window=200, **small).update(x1, t1).update(x2, t2)
    allc = SlipCurve(**small).update(x1, t1).update(x2, t2)
    assert win.n_samples_ == 200 and win.n_seen_ == 600
    assert win.predict(np.array([8.0]))[0] == pytest.approx(0.32, abs=0.03)
    assert allc.predict(np.array([8.0]))[0] < 0.27
    # the downdated statistics equal statistics rebuilt from the window
    Phi = gaussian_design(np.array(win.x_window_), win.centres_deg_, win.sigma_deg_)
    assert np.allclose(win.PP_, Phi.T @ Phi) and np.allclose(win.Pt_, Phi.T @ np.array(win.t_window_))


def test_beyond_seen_range_extends_upwards_with_growing_doubt():
    x, t = samples(200, 9, law=lambda x: 0.03 + 0.052 * x, noise=0.03, hi=8.0)
    c = SlipCurve().fit(x, t)
    lo, hi = c.slope_range_deg_
    m, s = c.predict(np.array([lo - 3.0, lo, hi, hi + 2.0, hi + 4.0]), return_std=True)
    assert m[0] == pytest.approx(m[1])  # downhill of the data: held
    assert m[3] == pytest.approx(0.03 + 0.052 * (hi + 2.0), abs=0.05)  # uphill: along the gradient
    assert m[4] > m[3] > m[2] and s[4] > s[3] > s[2]
    # a curve that falls at its steep end is held there, never predicted to slip less
    xd, td = samples(200, 10, law=lambda x: 0.3 - 0.01 * x, noise=0.01, hi=8.0)
    cd = SlipCurve().fit(xd, td)
    edge = cd.predict(np.array([cd.slope_range_deg_[1]]))[0]
    assert cd.predict(np.array([20.0]))[0] == pytest.approx(edge)
    assert np.isnan(c.predict(np.array([np.nan]))[0])


def test_state_round_trip_is_json_and_arrays_and_resumes_exactly():
    x, t = samples(120, 10)
    a = SlipCurve(window=100, n_basis_grid=(3, 5), sigma_grid_deg=(2.0, 4.0)).update(x[:80], t[:80])
    state = a.get_state()
    plain = {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}
    json.dumps(plain)
    assert all(isinstance(v, np.ndarray) for k, v in state.items() if k not in plain)
    b = SlipCurve.from_state(state)
    a.update(x[80:], t[80:])
    b.update(x[80:], t[80:])
    grid = np.linspace(0, 20, 9)
    assert np.array_equal(a.predict(grid, return_std=True)[1], b.predict(grid, return_std=True)[1])
    assert np.array_equal(a.predict(grid), b.predict(grid))
    with pytest.raises(ValueError, match="SlipCurve state"):
        SlipCurve.from_state({"kind": "other"})


def test_params_validation_and_not_fitted():
    c = SlipCurve()
    assert c.get_params()["window"] is None
    c.set_params(window=50)
    assert c.window == 50
    with pytest.raises(ValueError, match="parameter must be one of"):
        c.set_params(bogus=1)
    with pytest.raises(NotFittedError):
        c.predict([1.0])
    with pytest.raises(ValueError, match="SlipCurve cv_folds must be"):
        SlipCurve(cv_folds=1).fit(*samples(20, 0))
    with pytest.raises(ValueError, match="at least min_samples"):
        SlipCurve().fit([1.0, 2.0], [0.1, 0.2])
    with pytest.raises(ValueError, match="finite"):
        SlipCurve().learn_one(float("nan"), 0.1)
    c = SlipCurve(min_samples=5)
    for i in range(4):
        c.learn_one(float(i), 0.1 * i)
    assert not c.is_fitted
    c.learn_one(4.0, 0.4)
    assert c.is_fitted

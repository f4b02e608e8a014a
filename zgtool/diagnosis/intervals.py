"""Parameter intervals that allow for model-form error, not only for the noise model.

A fit's parameters are wrong by more than the noise model says when the model is wrong in form:
the residual is then larger than the noise, correlated over seconds, and concentrated where the
parameter's information is. Three variances per parameter (normalised units, the fit's own),
the interval taken from the largest noise-type one plus the thrust curve's:

1. Fisher: (J^T J)^-1 / f, f the noise model's independent fraction, times the reduced chi^2 when
   the fit leaves more than the noise model allows (the flight-wide misfit).
2. Sandwich: (J^T J)^-1 S (J^T J)^-1 with S the heteroskedasticity and autocorrelation consistent
   estimate of the score's variance (Newey & West, Econometrica 55(3), 1987: Bartlett weights;
   the bandwidth by Andrews' AR(1) plug-in rule, Econometrica 59(3), 1991, eq. 6.4 and the
   Bartlett constant 1.1447), scaled to the fixed-b quantile (``fixed_b_factor``). The score of each time step sums the channels at that instant, so
   the misfit is weighed where the parameter draws its information, with its own correlation.
3. Thrust curve: the stand fit's local uncertainty (``noise.thrust_uncertainty_n``) is not noise
   but one unknown curve shared by every sample at the same command; treated as a Gaussian
   process over command (Gaussian bumps one kernel width apart, each with the local uncertainty
   as its standard deviation, shared by the four rotors), its effect on the parameters is
   propagated to first order: G = (J^T J)^-1 J^T B, variance diag(G G^T), B the bumps' change of
   the profiled residual (``Context.curve_columns``).

Calibrated as coverage on zgtool's own flights with nuisances perturbed within their uncertainty
(benchmarks/diagnose_coverage.py, the calibration's perturbations): with the Fisher variance
alone about 75 % of the parameters were inside their 95 % intervals (drag and inflow off by up
to 11 sigma on a bootstrapped stand curve); with the three, 69 of 72 (95.8 %).
"""

from __future__ import annotations

import math

import numpy as np

#: Bartlett kernel constant of Andrews' optimal bandwidth (Andrews 1991, sec. 6).
ANDREWS_BARTLETT = 1.1447
#: AR(1) coefficients are clipped to this magnitude in the plug-in rule (a unit root has no bandwidth).
MAX_RHO = 0.97


def time_scores(jac: np.ndarray, fun: np.ndarray, n_time: int, n_prior: int) -> np.ndarray:
    """(n_time, p) score of each time step: sum over channels of jac * residual (the vector is the
    channels' n_time samples each, then ``n_prior`` prior rows, which are not data)."""
    n_chan = (jac.shape[0] - n_prior) // n_time
    j = jac[:n_chan * n_time].reshape(n_chan, n_time, -1)
    r = fun[:n_chan * n_time].reshape(n_chan, n_time)
    return np.einsum("cnp,cn->np", j, r)


def andrews_bandwidth(g: np.ndarray) -> int:
    """Bartlett bandwidth (lags) for the score series ``g`` (n, p): each column fitted as AR(1),
    alpha(1) = sum 4 rho^2 s^4 / ((1 - rho)^6 (1 + rho)^2) / sum s^4 / (1 - rho)^4, bandwidth
    1.1447 (alpha(1) n)^(1/3) (Andrews 1991, eq. 6.4, equal weights)."""
    num = den = 0.0
    for col in g.T:
        x = col - col.mean()
        lagged = float(x[:-1] @ x[:-1])
        if lagged <= 0.0:
            continue
        rho = min(max(float(x[1:] @ x[:-1]) / lagged, -MAX_RHO), MAX_RHO)
        s2 = float(np.var(x[1:] - rho * x[:-1]))
        num += 4.0 * rho ** 2 * s2 ** 2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        den += s2 ** 2 / (1.0 - rho) ** 4
    alpha = num / den if den > 0.0 else 0.0
    return min(int(math.ceil(ANDREWS_BARTLETT * (alpha * g.shape[0]) ** (1.0 / 3.0))), g.shape[0] - 1)


def hac_meat(g: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West estimate of the variance of sum_t g_t: Bartlett weights 1 - l / (lags + 1)."""
    s = g.T @ g
    for lag in range(1, lags + 1):
        c = g[lag:].T @ g[:-lag]
        s += (1.0 - lag / (lags + 1.0)) * (c + c.T)
    return s


def fixed_b_factor(b: float) -> float:
    """Variance factor that turns the normal 95 % quantile into the fixed-b one of the Bartlett
    kernel at bandwidth share b = lags / n (Kiefer & Vogelsang, Econometric Theory 21(6), 2005:
    cv = 1.96 + 2.9694 b + 0.4160 b^2 - 0.5324 b^3): a bandwidth that is a fair share of the
    record leaves the HAC estimate itself uncertain, and the interval must allow for that."""
    b = min(max(b, 0.0), 1.0)
    return ((1.96 + 2.9694 * b + 0.4160 * b * b - 0.5324 * b ** 3) / 1.96) ** 2


def parameter_variance(jac: np.ndarray, fun: np.ndarray, n_time: int, n_prior: int, independent: float,
                       inflate: float, curve: np.ndarray | None) -> np.ndarray:
    """Variance of each normalised parameter (module docstring): the larger of the Fisher and the
    sandwich variance, plus the thrust curve's. ``curve``: (len(fun), M) the profiled residual's
    change per standard deviation of each thrust-curve bump, or None."""
    bread = np.linalg.pinv(jac.T @ jac)
    fisher = np.diag(bread) / independent * inflate
    g = time_scores(jac, fun, n_time, n_prior)
    lags = andrews_bandwidth(g)
    sandwich = np.diag(bread @ hac_meat(g, lags) @ bread) * fixed_b_factor(lags / n_time)
    var = np.maximum(fisher, sandwich)
    if curve is not None:
        gain = bread @ (jac.T @ curve)
        var = var + np.sum(gain * gain, axis=1)
    return np.clip(var, 0.0, None)

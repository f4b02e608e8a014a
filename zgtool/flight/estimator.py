"""Estimator of the 0-g loop's model: a Kalman filter fusing the accelerometer's body-z specific
force with the force model the feed-forward uses, during the boost and the coast.

Model of the measurement (body z, FRD, so a thrust T up gives -T/m):

    a_meas = (D (1 + d_drag) - T (1 + d_thrust)) / m + b + v,

D the modelled body-z drag force at the estimated airspeed, T the thrust the static curve gives
at the *measured* servo positions (so the servos' lag does not enter), and three slow states,
each a random walk: d_drag the relative error of the drag coefficient (C_d is not measured on
each build), d_thrust the relative error of the thrust curve (stand density, blade wear), b the
accelerometer's residual bias after the ground calibration. The measurement noise v is the
accelerometer's white noise plus the servo read-back noise carried through the curve's slope.
Linear in the states, so the filter is the plain Kalman filter (Kalman, "A new approach to linear
filtering and prediction problems", J. Basic Eng. 82(1), 1960; predict P += Q, update with
K = P H^T / (H P H^T + R), in Simon, Optimal State Estimation, Wiley 2006, sec. 5.1).

Observability: the boost, where T is full thrust and D grows from zero, separates d_drag and
d_thrust; in the coast T follows D (that is the loop's job), so there only their ratio is seen
(the states may wander together along the unseen direction without changing the feed-forward),
and b shows near the apex, where both forces are small. The random walks are set so that the
feed-forward keeps tracking a model that is wrong in shape over the coast's few seconds: walks
a third the size separate the states better on paper but left the reference mission's best 4 s
level higher (median of seeds 0-3: 3.1e-4 against 2.7e-4 g). The feed-forward then asks the static inversion for
T_ff = D (1 + d_drag) / (1 + d_thrust): the thrust that, through the curve as it really is,
cancels the drag as it really is; the loop's feedback is left with what the model cannot know
(gusts, rounding) and reads the accelerometer less its estimated bias.
"""

from __future__ import annotations

import math


#: Initial 1-sigma of the states: drag coefficient (the flight computer's DRAG_UNCERTAINTY is 2
#: sigma of 15 %), thrust curve (a stand fit at another density and day: 5 %), bias after the
#: ground calibration (m/s^2; what 5 s of countdown leaves, plus drift).
INITIAL_SIGMA = (0.15, 0.05, 2e-3)
#: Random-walk densities (per sqrt(s)): slow states, but allowed to move so that a model that is
#: wrong in shape (not only in scale) is tracked over the coast's few seconds.
WALK_PER_RTS = (0.01, 0.005, 1e-4)


#: Turbulence the drift is designed for (m/s, 1 sigma per horizontal axis): a calm test day's,
#: MIL-F-8785C's low-altitude sigma = 0.1 W20 with W20 = 3 m/s at 6 m (the Monte Carlo's gusts),
#: and its correlation time (s, first-order Gauss-Markov, as the Monte Carlo's). The apex meets
#: the air ~5 s after the hover: a gust of its own, so the drift can only aim at the mean wind.
TURBULENCE_SIGMA_MPS = 0.3
TURBULENCE_CORRELATION_S = 2.0


def mean_wind_sigma(turbulence_sigma_mps: float, correlation_s: float, span_s: float) -> float:
    """1-sigma error (m/s per axis) of the mean wind taken as the plain average of a span_s record
    of first-order Gauss-Markov gusts (autocovariance s^2 exp(-|t|/c)): the variance of a time
    average is (1/T) int_{-T}^{T} (1 - |t|/T) C(t) dt (Papoulis & Pillai, Probability, Random
    Variables and Stochastic Processes, 4th ed., 2002, sec. 12-1, ergodicity), here
    s^2 (2 c / T) (1 - (c / T)(1 - exp(-T / c))). 0.26 m/s over 2 s, 0.17 over 10 s."""
    if span_s <= 0.0:
        return turbulence_sigma_mps
    x = correlation_s / span_s
    return turbulence_sigma_mps * math.sqrt(2.0 * x * (1.0 - x * (1.0 - math.exp(-1.0 / x))))


def drift_fraction(estimate_mps: float, estimate_sigma_mps: float) -> float:
    """Fraction of the hover's mean-wind estimate to drift with. What matters is the airspeed at
    the apex, r = (1 - a) W + g_apex - a e for a drift a (W + e), the apex's gust g_apex and the
    estimate's error e independent, e of variance s^2 per axis: E|r|^2 = (1 - a)^2 |W|^2 +
    E|g_apex|^2 + 2 a^2 s^2, least at a = |W|^2 / (|W|^2 + 2 s^2). |W|^2 is unknown, but
    E|W_est|^2 = |W|^2 + 2 s^2, so a = 1 - 2 s^2 / |W_est|^2, kept >= 0: the positive-part
    James-Stein shrinkage (Efron & Morris, JASA 68, 1973). For s = 0.17 m/s (10 s of hover,
    mean_wind_sigma): no drift below 0.24 m/s, 94 % of a 1 m/s estimate, 99 % at 2."""
    spread = 2.0 * estimate_sigma_mps * estimate_sigma_mps
    if estimate_mps * estimate_mps <= spread:
        return 0.0
    return 1.0 - spread / (estimate_mps * estimate_mps)


class ZeroGModelEstimator:
    """States [d_drag, d_thrust, bias_mps2]; ``update`` once per control step in the boost and coast.

    The state and covariance are plain lists and the update is written out in scalar loops
    (``kalman_update``): the compiled closed loop (zgtool.sim.kernel.estimate_k) repeats the
    same sums in the same order, so the two agree to the last bit."""

    def __init__(self, mass_kg: float, dt: float, accel_sigma_mps2: float, thrust_sigma_n: float):
        self.mass = mass_kg
        self.x = [0.0, 0.0, 0.0]
        self.P = [[s * s if i == j else 0.0 for j in range(3)] for i, s in enumerate(INITIAL_SIGMA)]
        self.q_diag = [w * w * dt for w in WALK_PER_RTS]
        self.r_accel = accel_sigma_mps2 ** 2
        self.thrust_sigma_n = thrust_sigma_n

    @property
    def drag_error(self) -> float:
        return float(self.x[0])

    @property
    def thrust_error(self) -> float:
        return float(self.x[1])

    @property
    def bias_mps2(self) -> float:
        return float(self.x[2])

    def update(self, accel_z: float, drag_n: float, thrust_n: float) -> None:
        """One predict and update: ``drag_n`` the modelled body-z drag force (N, down +),
        ``thrust_n`` the curve's thrust at the measured servo positions (N, up +)."""
        m = self.mass
        h = (drag_n / m, -thrust_n / m, 1.0)
        r = self.r_accel + (self.thrust_sigma_n / m) ** 2
        kalman_update(self.x, self.P, self.q_diag, h, accel_z - (drag_n - thrust_n) / m, r)

    def feedforward_n(self, drag_n: float) -> float:
        """Thrust (model curve, N up) that cancels the drag as the filter believes it is."""
        return drag_n * (1.0 + self.x[0]) / max(1.0 + self.x[1], 0.5)

    def sigma(self) -> tuple[float, float, float]:
        return tuple(math.sqrt(max(self.P[i][i], 0.0)) for i in range(3))


def kalman_update(x: list[float], p: list[list[float]], q_diag, h, z: float, r: float) -> None:
    """One predict (P += diag(q)) and update of a 3-state filter with a scalar measurement z = h x
    + v, var(v) = r, in place: K = P h / (h P h + r), x += K (z - h x), and the Joseph form
    P = (I - K h) P (I - K h)^T + r K K^T, which keeps P symmetric and positive (Simon 2006,
    eq. 5.19)."""
    for i in range(3):
        p[i][i] += q_diag[i]
    y = z - (h[0] * x[0] + h[1] * x[1] + h[2] * x[2])
    ph = [p[i][0] * h[0] + p[i][1] * h[1] + p[i][2] * h[2] for i in range(3)]
    s = h[0] * ph[0] + h[1] * ph[1] + h[2] * ph[2] + r
    k = [ph[i] / s for i in range(3)]
    for i in range(3):
        x[i] += k[i] * y
    a = [[(1.0 if i == j else 0.0) - k[i] * h[j] for j in range(3)] for i in range(3)]
    b = [[a[i][0] * p[0][j] + a[i][1] * p[1][j] + a[i][2] * p[2][j] for j in range(3)] for i in range(3)]
    for i in range(3):
        for j in range(3):
            p[i][j] = b[i][0] * a[j][0] + b[i][1] * a[j][1] + b[i][2] * a[j][2] + r * k[i] * k[j]


class WindEstimator:
    """Horizontal wind from the lateral drag the accelerometer feels (the flight computer runs it
    in the hover and the coast, not the boost: see FORCE_FILTER_S below): thrust acts
    along body z only, so the body-x and -y specific force is the lateral drag,
    f = -rho (S C_d)_lat u_a |u_a| / (2 m), which inverts to the air-relative body velocity
    u_a = -sign(f) sqrt(2 m |f| / (rho (S C_d)_lat)); with the body-z airspeed taken as the ground
    speed (no vertical wind), rotated to NED, the wind is ground velocity less air velocity,
    low-passed over FILTER_S. The specific force is first low-passed over the much shorter
    FORCE_FILTER_S: long enough to tame the sensor's noise before the square root (an odd
    function, so zero-mean noise stays zero-mean), short against the boost's attitude changes,
    since a body-axis value that lags the rotation it is turned with turns 40 m/s of climb into
    a false wind (1 mrad is 0.04 m/s). Where ``average`` is asked (the hover), the unfiltered
    wind readings are also summed: their plain mean over the hover is the drift's estimate of the
    mean wind (``mean_ne``), which a low-pass, reading the gust of its last FILTER_S, is not."""

    FILTER_S = 0.5
    FORCE_FILTER_S = 0.05

    def __init__(self, mass_kg: float, lateral_cda_m2: float, dt: float):
        self.mass, self.cda = mass_kg, lateral_cda_m2
        self.alpha = 1.0 - math.exp(-dt / self.FILTER_S)
        self.alpha_force = 1.0 - math.exp(-dt / self.FORCE_FILTER_S)
        self.force_xy = (0.0, 0.0)
        self.wind_ne = (0.0, 0.0)
        self.samples = 0
        self.sum_ne = (0.0, 0.0)
        self.averaged = 0

    @property
    def mean_ne(self) -> tuple[float, float]:
        """Mean of the readings summed so far (N, E), m/s; the low-passed estimate without any."""
        if not self.averaged:
            return self.wind_ne
        return self.sum_ne[0] / self.averaged, self.sum_ne[1] / self.averaged

    def update(self, accel_xy, rotation, vel_ned, density: float, average: bool = False) -> None:
        if self.cda <= 0.0:
            return
        first = not self.samples
        a = 1.0 if first else self.alpha_force
        self.force_xy = tuple(f + a * (accel_xy[i] - f) for i, f in enumerate(self.force_xy))
        r = rotation
        w_body = r[2] * vel_ned[0] + r[5] * vel_ned[1] + r[8] * vel_ned[2]
        ua, va = (-math.copysign(math.sqrt(2.0 * self.mass * abs(f) / (density * self.cda)), f)
                  for f in self.force_xy)
        wind = [vel_ned[i] - (r[3 * i] * ua + r[3 * i + 1] * va + r[3 * i + 2] * w_body) for i in range(2)]
        a = 1.0 if first else self.alpha
        self.wind_ne = tuple(w + a * (wind[i] - w) for i, w in enumerate(self.wind_ne))
        self.samples += 1
        if average:
            self.sum_ne = (self.sum_ne[0] + wind[0], self.sum_ne[1] + wind[1])
            self.averaged += 1

"""PASS / FAIL / NOT VERIFIABLE for one duration requirement, from the measured level and the
noise floor together (issue 12), in words that carry the numbers that decided it.

The rules, in order:
1. the accelerometer failed its checks (dead, constant, clipped, not 1 g at rest): NOT VERIFIABLE;
2. the log is shorter than the requirement: FAIL;
3. the best level held for the required duration, B, is above the threshold by more than noise
   can explain (B > threshold + noise allowance): FAIL, whatever the floor (a log sitting at 1 g);
4. the threshold is under the noise floor: NOT VERIFIABLE (a level under the floor is not claimed);
5. the longest window under the threshold lasts the required duration: PASS; otherwise FAIL.

The noise allowance is how far white sensor noise alone can lift the level over one stretch of
the required duration. Per axis the filtered noise is Gaussian with sigma = floor / sqrt(3)
(the floor is the RMS of the 3-axis noise vector), so |n|^2 / sigma^2 is chi-square with 3
degrees of freedom; a stretch of T s low-passed to a noise bandwidth B holds about 2 B T
independent values (Nyquist: Bendat & Piersol, Random Data, 4th ed., section 8.2). The allowance
is the level that all of them stay under with probability 1 - 1e-3 (union bound), in floors:
k = sqrt(chi2.isf(1e-3 / (2 B T), 3) / 3); 2.8 floors for 4 s at the 5 Hz default.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

#: Probability that noise alone turns a true pass into a measured FAIL by rule 3.
FALSE_FAIL_PROBABILITY = 1.0e-3


def noise_allowance_g(floor_g: float, noise_bandwidth_hz: float, required_s: float) -> float:
    """Level (g) that the sensor noise stays under over ``required_s`` (module docstring)."""
    n_independent = max(1.0, 2.0 * noise_bandwidth_hz * required_s)
    k = np.sqrt(stats.chi2.isf(FALSE_FAIL_PROBABILITY / n_independent, 3) / 3.0)
    return float(k * floor_g)


def requirement_verdict(required_s: float, longest_s: float, threshold_g: float, floor_g: float,
                        duration_s: float, best_level_g: float | None = None, allowance_g: float = 0.0,
                        unverifiable: str | None = None) -> dict:
    """Pass/fail in words for one duration requirement at the scored threshold (rules above)."""
    head = f"{required_s:g} s at {threshold_g:.3g} g"
    measured = f"longest window {longest_s:.3f} s"
    if best_level_g is not None:
        measured += f", best level held {required_s:g} s {best_level_g:.3g} g"
    passed: bool | None
    if unverifiable:
        passed, why = None, f"{unverifiable}; {measured}"
    elif best_level_g is None and duration_s < required_s:
        passed, why = False, f"{measured}; the longest stretch scored ({duration_s:.3f} s, between gaps) is shorter"
    elif best_level_g is not None and best_level_g > threshold_g + allowance_g:
        passed = False
        why = (f"best level held {required_s:g} s is {best_level_g:.3g} g, above the threshold by more "
               f"than the sensor noise can add ({allowance_g:.2g} g from a noise floor of {floor_g:.2g} g); "
               f"longest window {longest_s:.3f} s")
    elif threshold_g < floor_g:
        passed, why = None, f"the threshold is below the sensor noise floor {floor_g:.2g} g; {measured}"
    elif longest_s >= required_s:
        passed, why = True, f"{measured}, margin {longest_s - required_s:+.3f} s (noise floor {floor_g:.2g} g)"
    else:
        passed, why = False, f"{measured}, short by {required_s - longest_s:.3f} s (noise floor {floor_g:.2g} g)"
    word = {True: "PASS", False: "FAIL", None: "NOT VERIFIABLE"}[passed]
    return {"required_s": required_s, "threshold_g": threshold_g, "passed": passed,
            "verdict": f"{word} ({head}): {why}", "best_level_g": best_level_g, "noise_allowance_g": allowance_g}

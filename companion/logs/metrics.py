"""Run metrics of ARCHITECTURE.md, computed from log messages.

The same function serves `selos-bridge simulate --json` (fed the messages the run logs),
`selos-companion report` and the benchmarks (fed a log read back), so offline, bridge and
companion runs are measured alike.

| key | meaning |
|---|---|
| completed | final waypoint reached before the run ended |
| mission_time_s | engagement to final waypoint (None if not completed) |
| xte_rms_m, xte_max_m | RMS / max distance to the polyline (zeroth waypoint first), over the run |
| energy_kj | integral of abs(tau_X u_r) + abs(tau_N r) (None without /sim/state) |
| saturation_fraction | share of time either input is at its limit (None without limits) |
| torque_reversals | full-scale yaw-torque reversals (`torque_reversals`; None without limits) |
| depth_rms_m, depth_max_m | RMS / max of depth - depth command (`/guidance/state`), over the |
| | run; None when the mission has no depths (docs/MODEL.md §10) |
| law, sideslip | what was run |

"The run" is engagement (the first guidance sample) to completion, or to the last sample
when the mission did not complete: once the mission is over, the vehicle stops and drifts,
which says nothing about path following.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: Relative tolerance for "at its limit": saturation clips to exactly the limit.
_SATURATION_RTOL = 1e-6


def distances_to_polyline(
    north_m: np.ndarray, east_m: np.ndarray, polyline_ne_m: Sequence[Sequence[float]]
) -> np.ndarray:
    """Distance of every point to the polyline (segments closed; a lone point if one)."""
    pts = np.asarray(polyline_ne_m, dtype=float).reshape(-1, 2)
    if len(pts) == 1:
        single: np.ndarray = np.hypot(north_m - pts[0, 0], east_m - pts[0, 1])
        return single
    best = np.full(north_m.shape, np.inf)
    for a, b in itertools.pairwise(pts):
        d = b - a
        length_sq = float(d @ d)
        pn = north_m - a[0]
        pe = east_m - a[1]
        if length_sq <= 0.0:
            dist = np.hypot(pn, pe)
        else:
            t = np.clip((pn * d[0] + pe * d[1]) / length_sq, 0.0, 1.0)
            dist = np.hypot(pn - t * d[0], pe - t * d[1])
        best = np.minimum(best, dist)
    return best


#: A full-scale torque reversal: |tau_N| >= this share of the limit ...
REVERSAL_FRACTION = 0.95
#: ... held for at least this long (shorter: the inner loop's chatter at a setpoint step) ...
REVERSAL_DWELL_S = 0.25
#: ... followed by the opposite limit within this time.
REVERSAL_WINDOW_S = 3.0


def torque_reversals(
    t_s: Sequence[float] | np.ndarray,
    tau_nm: Sequence[float] | np.ndarray,
    limit_nm: float,
    *,
    fraction: float = REVERSAL_FRACTION,
    dwell_s: float = REVERSAL_DWELL_S,
    window_s: float = REVERSAL_WINDOW_S,
) -> int:
    """How often the yaw torque goes from one limit to the other: the signature of a yaw
    limit cycle. A saturated episode is a run of samples at >= `fraction` of the limit
    with one sign, lasting >= `dwell_s` (each record holds its input until the next); a
    reversal is an episode followed within `window_s` by one of the opposite sign. A clean
    turn (full torque to start it, full opposite torque to stop it) is one reversal.
    """
    t = np.asarray(t_s, dtype=float)
    tau = np.asarray(tau_nm, dtype=float)
    if len(t) < 2 or not limit_nm > 0.0:
        return 0
    level = fraction * limit_nm
    sign = np.where(tau >= level, 1, np.where(tau <= -level, -1, 0))
    episodes: list[tuple[int, float, float]] = []  # (sign, start, end)
    start = 0
    for i in range(1, len(t) + 1):
        if i == len(t) or sign[i] != sign[start]:
            end = t[i] if i < len(t) else t[-1]
            if sign[start] != 0 and end - t[start] >= dwell_s - 1e-9:
                episodes.append((int(sign[start]), float(t[start]), float(end)))
            start = i
    return sum(
        1
        for a, b in itertools.pairwise(episodes)
        if a[0] != b[0] and b[1] - a[2] <= window_s + 1e-9
    )


def _trapezoid_weights(t_s: np.ndarray) -> np.ndarray:
    """Time weights of samples for a time average (trapezoid rule): an RMS over time, not
    over samples, so unevenly spaced samples (a companion's pose log) are not biased.
    Equal weights when the samples carry no time span."""
    if len(t_s) < 2 or t_s[-1] <= t_s[0]:
        return np.ones(len(t_s))
    gaps = np.diff(t_s)
    weights = np.zeros(len(t_s))
    weights[:-1] += 0.5 * gaps
    weights[1:] += 0.5 * gaps
    return weights


def _column(messages: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    values = [m[key] if m.get(key) is not None else math.nan for m in messages]
    return np.asarray(values, dtype=float)


def compute_metrics(
    *,
    path_ne_m: Sequence[Sequence[float]],
    guidance: Sequence[Mapping[str, Any]],
    sim_states: Sequence[Mapping[str, Any]] = (),
    positions: Sequence[tuple[float, float, float]] = (),
    tau_x_max_n: float | None = None,
    tau_n_max_nm: float | None = None,
    law: str | None = None,
    sideslip: bool | None = None,
) -> dict[str, Any]:
    """Metrics from the messages of one run.

    `guidance`: `/guidance/state` messages (t_s, finished, ...); `sim_states`: `/sim/state`
    messages (ground truth, with inputs); `positions`: (t_s, north_m, east_m) when there
    is no ground truth (companion logs: from `/vehicle/pose`).
    """
    if not guidance:
        raise ValueError("the run has no /guidance/state messages: no engagement to measure from")
    t_engage = float(guidance[0]["t_s"])
    t_complete = next((float(g["t_s"]) for g in guidance if g.get("finished")), None)
    t_end = t_complete if t_complete is not None else float(guidance[-1]["t_s"])

    if sim_states:
        t = _column(sim_states, "t_s")
        north = _column(sim_states, "north_m")
        east = _column(sim_states, "east_m")
    elif positions:
        arr = np.asarray(positions, dtype=float)
        t, north, east = arr[:, 0], arr[:, 1], arr[:, 2]
    else:
        raise ValueError("the run has neither /sim/state nor /vehicle/pose messages")
    window = (t >= t_engage - 1e-9) & (t <= t_end + 1e-9)
    if not window.any():
        raise ValueError("no position samples between engagement and the end of the run")
    dist = distances_to_polyline(north[window], east[window], path_ne_m)
    weights = _trapezoid_weights(t[window])
    metrics: dict[str, Any] = {
        "completed": t_complete is not None,
        "mission_time_s": None if t_complete is None else t_complete - t_engage,
        "xte_rms_m": float(math.sqrt(float(np.sum(weights * dist * dist) / np.sum(weights)))),
        "xte_max_m": float(np.max(dist)),
        "energy_kj": None,
        "saturation_fraction": None,
        "torque_reversals": None,
        "law": law,
        "sideslip": sideslip,
        "depth_rms_m": None,
        "depth_max_m": None,
    }
    tg = _column(guidance, "t_s")
    depth_error = _column(guidance, "depth_error_m")
    in_run = (tg >= t_engage - 1e-9) & (tg <= t_end + 1e-9) & np.isfinite(depth_error)
    if in_run.any():
        e = depth_error[in_run]
        w = _trapezoid_weights(tg[in_run])
        metrics["depth_rms_m"] = float(math.sqrt(float(np.sum(w * e * e) / np.sum(w))))
        metrics["depth_max_m"] = float(np.max(np.abs(e)))
    if sim_states:
        tw = t[window]
        tau_x = _column(sim_states, "tau_x_n")[window]
        tau_n = _column(sim_states, "tau_n_nm")[window]
        u_r = _column(sim_states, "u_r_m_s")[window]
        r = _column(sim_states, "r_rad_s")[window]
        # Each record holds the inputs applied from its time to the next record's.
        dt = np.diff(tw, append=tw[-1]) if len(tw) > 1 else np.zeros(1)
        power_w = np.abs(tau_x * u_r) + np.abs(tau_n * r)
        metrics["energy_kj"] = float(np.nansum(power_w * dt) / 1000.0)
        if tau_x_max_n is not None and tau_n_max_nm is not None and dt.sum() > 0:
            at_limit = (np.abs(tau_x) >= tau_x_max_n * (1 - _SATURATION_RTOL)) | (
                np.abs(tau_n) >= tau_n_max_nm * (1 - _SATURATION_RTOL)
            )
            metrics["saturation_fraction"] = float(np.sum(dt[at_limit]) / np.sum(dt))
        if tau_n_max_nm is not None:
            metrics["torque_reversals"] = torque_reversals(tw, tau_n, tau_n_max_nm)
    return metrics


def metrics_from_messages(
    info: Mapping[str, Any],
    path_ne_m: Sequence[Sequence[float]],
    guidance: Sequence[Mapping[str, Any]],
    sim_states: Sequence[Mapping[str, Any]] = (),
    positions: Sequence[tuple[float, float, float]] = (),
) -> dict[str, Any]:
    """The metrics from a run's messages, live or read back from a log.

    `info` is the run's `/run/info` message (law, sideslip, tau_x_max_n, tau_n_max_nm);
    missing keys give None metrics rather than errors.
    """
    return compute_metrics(
        path_ne_m=path_ne_m,
        guidance=guidance,
        sim_states=sim_states,
        positions=positions,
        tau_x_max_n=info.get("tau_x_max_n"),
        tau_n_max_nm=info.get("tau_n_max_nm"),
        law=info.get("law"),
        sideslip=info.get("sideslip"),
    )


#: Cross-track band that counts as "on the path" for the convergence time (m).
CONVERGENCE_BAND_M = 0.25


def convergence_time_s(
    guidance: Sequence[Mapping[str, Any]], band_m: float = CONVERGENCE_BAND_M
) -> float | None:
    """Time from engagement until the cross-track error on the first leg enters the band
    `band_m` and stays inside it until that leg ends (None if it never does).

    This is the path-convergence time the paper's §4 argues about: how fast a law brings a
    vehicle that starts off the path onto it.
    """
    if not guidance:
        return None
    t0 = float(guidance[0]["t_s"])
    first_leg = guidance[0]["leg"]
    entered: float | None = None
    for g in guidance:
        if g["leg"] != first_leg or g.get("finished"):
            break
        if abs(g["cross_track_m"]) <= band_m:
            if entered is None:
                entered = float(g["t_s"])
        else:
            entered = None
    return None if entered is None else entered - t0

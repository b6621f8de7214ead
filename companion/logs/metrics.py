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
from array import array
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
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
    # runs of one sign: [starts[k], ends[k]), each ending at the next run's first record
    # (the last at the last record)
    change = np.flatnonzero(sign[1:] != sign[:-1]) + 1
    starts = np.concatenate(([0], change))
    end_t = t[np.minimum(np.concatenate((change, [len(t)])), len(t) - 1)]
    keep = (sign[starts] != 0) & (end_t - t[starts] >= dwell_s - 1e-9)
    episodes = [  # (sign, start, end)
        (int(sign[k]), float(t[k]), float(end))
        for k, end in zip(starts[keep], end_t[keep], strict=True)
    ]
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
    """Metrics from the messages of one run: their columns, through `metrics_from_columns`.

    `guidance`: `/guidance/state` messages (t_s, finished, ...); `sim_states`: `/sim/state`
    messages (ground truth, with inputs); `positions`: (t_s, north_m, east_m) when there
    is no ground truth (companion logs: from `/vehicle/pose`).
    """
    if not guidance:
        raise ValueError("the run has no /guidance/state messages: no engagement to measure from")
    inputs: RunInputs | None = None
    if sim_states:
        t = _column(sim_states, "t_s")
        north = _column(sim_states, "north_m")
        east = _column(sim_states, "east_m")
        inputs = RunInputs(
            tau_x_n=_column(sim_states, "tau_x_n"),
            tau_n_nm=_column(sim_states, "tau_n_nm"),
            u_r_m_s=_column(sim_states, "u_r_m_s"),
            r_rad_s=_column(sim_states, "r_rad_s"),
        )
    elif positions:
        arr = np.asarray(positions, dtype=float)
        t, north, east = arr[:, 0], arr[:, 1], arr[:, 2]
    else:
        raise ValueError("the run has neither /sim/state nor /vehicle/pose messages")
    return metrics_from_columns(
        path_ne_m=path_ne_m,
        guidance_t_s=_column(guidance, "t_s"),
        t_complete_s=next((float(g["t_s"]) for g in guidance if g.get("finished")), None),
        depth_error_m=_column(guidance, "depth_error_m"),
        t_s=t,
        north_m=north,
        east_m=east,
        inputs=inputs,
        tau_x_max_n=tau_x_max_n,
        tau_n_max_nm=tau_n_max_nm,
        law=law,
        sideslip=sideslip,
    )


Column = Sequence[float] | np.ndarray


@dataclass(frozen=True, slots=True)
class RunInputs:
    """The inputs applied at each position sample (ground truth only), for the energy,
    saturation and torque-reversal metrics."""

    tau_x_n: Column
    tau_n_nm: Column
    u_r_m_s: Column
    r_rad_s: Column


def metrics_from_columns(
    *,
    path_ne_m: Sequence[Sequence[float]],
    guidance_t_s: Column,
    t_complete_s: float | None,
    depth_error_m: Column,
    t_s: Column,
    north_m: Column,
    east_m: Column,
    inputs: RunInputs | None = None,
    tau_x_max_n: float | None = None,
    tau_n_max_nm: float | None = None,
    law: str | None = None,
    sideslip: bool | None = None,
) -> dict[str, Any]:
    """The metrics of the module docstring from a run's columns, computed once.

    `guidance_t_s`, `depth_error_m`: one value per guidance sample (NaN: no depth error);
    `t_complete_s`: the first finished sample's time (None: not completed); `t_s`,
    `north_m`, `east_m`: the positions measured against the path, with the `inputs` applied
    at each when they are ground truth. An offline run passes its arrays as they are; a
    log's messages pass through `compute_metrics`.
    """
    tg = _floats(guidance_t_s)
    if not len(tg):
        raise ValueError("the run has no /guidance/state messages: no engagement to measure from")
    t_engage = float(tg[0])
    t_complete = t_complete_s
    t_end = t_complete if t_complete is not None else float(tg[-1])

    t = _floats(t_s)
    window = (t >= t_engage - 1e-9) & (t <= t_end + 1e-9)
    if not window.any():
        raise ValueError("no position samples between engagement and the end of the run")
    north = _floats(north_m)
    east = _floats(east_m)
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
    depth_error = _floats(depth_error_m)
    in_run = (tg >= t_engage - 1e-9) & (tg <= t_end + 1e-9) & np.isfinite(depth_error)
    if in_run.any():
        e = depth_error[in_run]
        w = _trapezoid_weights(tg[in_run])
        metrics["depth_rms_m"] = float(math.sqrt(float(np.sum(w * e * e) / np.sum(w))))
        metrics["depth_max_m"] = float(np.max(np.abs(e)))
    if inputs is not None:
        metrics.update(_input_metrics(t[window], inputs, window, tau_x_max_n, tau_n_max_nm))
    return metrics


def _floats(column: Column) -> np.ndarray:
    """A column as a float array (PERFORMANCE_NOTE: from a list of floats, `np.fromiter`
    takes two thirds of `np.asarray`'s time on an offline run's 100,000-step trace)."""
    if isinstance(column, np.ndarray):
        return column.astype(float, copy=False)
    if isinstance(column, array):  # doubles already: one copy through the buffer
        return np.array(column, dtype=float)
    return np.fromiter(column, dtype=float, count=len(column))


def _input_metrics(
    tw: np.ndarray,
    inputs: RunInputs,
    window: np.ndarray,
    tau_x_max_n: float | None,
    tau_n_max_nm: float | None,
) -> dict[str, Any]:
    """Energy, saturation and torque reversals over the window (times `tw`)."""
    tau_x = _floats(inputs.tau_x_n)[window]
    tau_n = _floats(inputs.tau_n_nm)[window]
    u_r = _floats(inputs.u_r_m_s)[window]
    r = _floats(inputs.r_rad_s)[window]
    # Each record holds the inputs applied from its time to the next record's.
    dt = np.diff(tw, append=tw[-1]) if len(tw) > 1 else np.zeros(1)
    power_w = np.abs(tau_x * u_r) + np.abs(tau_n * r)
    out: dict[str, Any] = {"energy_kj": float(np.nansum(power_w * dt) / 1000.0)}
    if tau_x_max_n is not None and tau_n_max_nm is not None and dt.sum() > 0:
        at_limit = (np.abs(tau_x) >= tau_x_max_n * (1 - _SATURATION_RTOL)) | (
            np.abs(tau_n) >= tau_n_max_nm * (1 - _SATURATION_RTOL)
        )
        out["saturation_fraction"] = float(np.sum(dt[at_limit]) / np.sum(dt))
    if tau_n_max_nm is not None:
        out["torque_reversals"] = torque_reversals(tw, tau_n, tau_n_max_nm)
    return out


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
    vehicle that starts off the path onto it. From `/guidance/state` messages; the samples
    themselves go to `convergence_time_of`.
    """
    return convergence_time_of(
        ((g["t_s"], g["leg"], bool(g.get("finished")), g["cross_track_m"]) for g in guidance),
        band_m,
    )


def convergence_time_of(
    samples: Iterable[tuple[float, int, bool, float]], band_m: float = CONVERGENCE_BAND_M
) -> float | None:
    """`convergence_time_s` of the guidance samples (t_s, leg, finished, cross_track_m), in
    order; read only up to the end of the first leg."""
    t0: float | None = None
    first_leg = 0
    entered: float | None = None
    for t_s, leg, finished, cross_track_m in samples:
        if t0 is None:
            t0 = float(t_s)
            first_leg = leg
        if leg != first_leg or finished:
            break
        if abs(cross_track_m) <= band_m:
            if entered is None:
                entered = float(t_s)
        else:
            entered = None
    return None if entered is None or t0 is None else entered - t0

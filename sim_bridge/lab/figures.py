"""`selos-bridge figures`: the paper's figures reproduced from our formulation.

| file | paper | what |
|---|---|---|
| fig2_radius.png | Fig. 2 | R and chi_d - alpha_k against abs(y_e), four schemes |
| fig3_paths.png | Fig. 3 | paths without current, with current and sideslip feedback, without it |
| fig5_speeds.png | Fig. 5 | ground speed U, surge u and sway v against their commands |
| fig6_heading_xte.png | Fig. 6 | heading against command, cross-track error |
| laws_paper.png | - | every law on the paper scenario: paths and distance-to-path RMS |
| realistic_yaw.png | - | 100 N m: the paper's crab feedback limit-cycles, the default does not |

The paper's figures use the paper's law (crab angle measured, (32)-(33), R_min and R_k as
given): `paper_scenario()`. The default law (docs/MODEL.md §8) is drawn only in
realistic_yaw.png, against the paper's.

Fig. 2 uses the paper's gains R_min = 3, a = 1, d = 0.05, c = 0.01, which violate the
admissibility bound of (30) (MODEL.md §3), so it calls the radius functions directly. The
exponential curve is the corrected closed form; the printed (26)-(28) is drawn dashed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from companion.core.guidance_params import CrabSource, Law
from companion.core.radius import (
    course_offset_rad,
    lookahead_from_radius,
    radius_exponential,
    radius_exponential_as_printed,
    radius_linear,
    radius_selos,
    radius_selos_continuous,
)
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.offline import OfflineRun, simulate
from sim_bridge.sim.scenario import Scenario, load_scenario

MISSIONS_DIR = Path(__file__).resolve().parents[2] / "missions"
FIG2_R_MIN_M = 3.0
FIG2_A = 1.0
FIG2_D_PER_M = 0.05
FIG2_C_M = 0.01


def fig2_curves(abs_y_m: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(R, chi_d - alpha_k in degrees) per scheme, with the paper's Fig. 2 gains."""
    schemes: dict[str, Callable[[float], float]] = {
        "linear": lambda y: radius_linear(y, FIG2_R_MIN_M),
        "exponential": lambda y: radius_exponential(y, FIG2_R_MIN_M, FIG2_D_PER_M),
        "exponential (as printed)": lambda y: radius_exponential_as_printed(
            y, FIG2_R_MIN_M, FIG2_D_PER_M
        ),
        "SELOS (29)": lambda y: radius_selos(y, FIG2_R_MIN_M, FIG2_A),
        "SELOS (30)": lambda y: radius_selos_continuous(y, FIG2_R_MIN_M, FIG2_A, FIG2_C_M),
    }
    curves = {}
    for name, fn in schemes.items():
        radius = np.array([fn(float(y)) for y in abs_y_m])
        angle = np.array(
            [
                math.degrees(course_offset_rad(float(y), lookahead_from_radius(float(r), float(y))))
                for y, r in zip(abs_y_m, radius)
            ]
        )
        curves[name] = (radius, angle)
    return curves


#: The failing run of docs/MODEL.md §8: paper mission, 100 N m, current from north.
REALISTIC_YAW_NM = 100.0
REALISTIC_CURRENT_DEG = 180.0


def paper_law(scenario: Scenario) -> Scenario:
    """The scenario with the paper's law: crab angle measured (32)-(33), no (A1)."""
    return scenario.with_guidance(crab_source=CrabSource.MEASURED, yaw_time_s=None)


def paper_scenario() -> Scenario:
    return paper_law(load_scenario(MISSIONS_DIR / "paper.yaml"))


def realistic_yaw_runs() -> tuple[OfflineRun, OfflineRun]:
    """(paper's law, default law) on the paper mission with 100 N m, current from north."""
    sc = load_scenario(
        MISSIONS_DIR / "paper.yaml",
        {"limits.tau_n_nm": REALISTIC_YAW_NM, "current.direction_deg": REALISTIC_CURRENT_DEG},
    )
    return simulate(paper_law(sc)), simulate(sc)


def _series(run: OfflineRun, key: str) -> np.ndarray:
    return np.array([m[key] for m in run.sim_states])


def write_figures(out_dir: Path) -> list[Path]:
    """Write every figure into `out_dir`; return the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        path = out_dir / name
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(path)

    save(_fig2_radius(plt), "fig2_radius.png")
    base = paper_scenario()
    with_current = simulate(base)
    save(_fig3_paths(plt, base, with_current), "fig3_paths.png")
    save(_fig5_speeds(plt, with_current, base.guidance.speed_m_s), "fig5_speeds.png")
    save(_fig6_heading_xte(plt, with_current), "fig6_heading_xte.png")
    save(_laws_paper(plt, base, np.array(with_current.path_ne_m)), "laws_paper.png")
    save(_realistic_yaw(plt), "realistic_yaw.png")
    return written


def _fig2_radius(plt: Any) -> Any:
    """Fig. 2: R and the approach angle against |y_e|, every scheme, the paper's gains."""
    y = np.linspace(0.0, 20.0, 801)
    curves = fig2_curves(y)
    fig, (ax_r, ax_a) = plt.subplots(1, 2, figsize=(11, 4.2))
    for name, (radius, angle) in curves.items():
        style = "--" if "printed" in name else "-"
        ax_r.plot(y, radius, style, label=name)
        ax_a.plot(y, angle, style, label=name)
    ax_r.plot(y, y, ":", color="grey", label="R = |y_e|")
    ax_r.set(xlabel="|y_e| [m]", ylabel="R [m]", title="Enclosure radius")
    ax_a.set(xlabel="|y_e| [m]", ylabel="chi_d - alpha_k [deg]", title="Approach angle")
    ax_r.legend(fontsize=8)
    ax_a.grid(True, alpha=0.3)
    ax_r.grid(True, alpha=0.3)
    fig.suptitle("Fig. 2: R_min = 3 m, a = 1, d = 0.05 1/m, c = 0.01 m")
    return fig


def _fig3_paths(plt: Any, base: Scenario, with_current: OfflineRun) -> Any:
    """Fig. 3: the paths without current, with it and sideslip feedback, without the feedback."""
    no_current = simulate(dataclasses.replace(base, current=CurrentModel(0.0, 0.0)))
    no_sideslip = simulate(base.with_guidance(sideslip=False))
    fig, ax = plt.subplots(figsize=(6.5, 6))
    path = np.array(with_current.path_ne_m)
    ax.plot(path[:, 1], path[:, 0], "k--o", lw=1, ms=4, label="path")
    for run, label in (
        (no_current, "no current, SF"),
        (with_current, "current, SF"),
        (no_sideslip, "current, no SF"),
    ):
        m = run.metrics()
        ax.plot(
            _series(run, "east_m"),
            _series(run, "north_m"),
            label=f"{label} (RMS {m['xte_rms_m']:.2f} m)",
        )
    ax.set(
        xlabel="east [m]", ylabel="north [m]", title="Fig. 3: SELOS (30), V_c = 1 m/s towards NE"
    )
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _fig5_speeds(plt: Any, run: OfflineRun, speed_d: float) -> Any:
    """Fig. 5: speeds of the run with current and sideslip feedback."""
    t = _series(run, "t_s")
    u = _series(run, "u_m_s")
    v = _series(run, "v_m_s")
    yaw = _series(run, "yaw_rad")
    cn = _series(run, "current_north_m_s")
    ce = _series(run, "current_east_m_s")
    v_c = -cn * np.sin(yaw) + ce * np.cos(yaw)
    tg = np.array([g["t_s"] for g in run.guidance])
    u_d = np.array([g["surge_cmd_m_s"] for g in run.guidance])
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(t, np.hypot(u, v), label="U (ground)")
    axes[0].axhline(speed_d, color="k", ls="--", lw=1, label="U_d")
    axes[1].plot(t, u, label="u (ground surge)")
    axes[1].step(tg, u_d, where="post", ls="--", label="u_d, paper (18)")
    axes[2].plot(t, v, label="v (ground sway)")
    axes[2].plot(t, v_c, ls="--", label="v_c (current, body)")
    for ax, unit in zip(axes, ("U", "u", "v")):
        ax.set_ylabel(f"{unit} [m/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Fig. 5: velocity tracking (surge saturates on the 4th leg)")
    return fig


def _fig6_heading_xte(plt: Any, run: OfflineRun) -> Any:
    """Fig. 6: heading and cross-track error of the same run."""
    t = _series(run, "t_s")
    yaw = _series(run, "yaw_rad")
    tg = np.array([g["t_s"] for g in run.guidance])
    psi_cmd = np.unwrap(np.array([g["heading_cmd_rad"] for g in run.guidance]))
    xte = np.array([g["cross_track_m"] for g in run.guidance])
    fig, (ax_h, ax_y) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    ax_h.plot(t, np.degrees(np.unwrap(yaw)), label="psi")
    ax_h.step(tg, np.degrees(psi_cmd), where="post", ls="--", label="psi_cmd = chi_d - beta_f")
    ax_h.set(ylabel="heading [deg]")
    ax_h.legend(fontsize=8)
    ax_y.plot(tg, xte)
    ax_y.set(xlabel="t [s]", ylabel="y_e [m]")
    for ax in (ax_h, ax_y):
        ax.grid(True, alpha=0.3)
    fig.suptitle("Fig. 6: heading tracking and cross-track error of the active leg")
    return fig


def _laws_paper(plt: Any, base: Scenario, path: np.ndarray) -> Any:
    """Every law on the paper scenario: paths and distance-to-path RMS."""
    laws = [
        (law, sideslip)
        for law in Law
        for sideslip in ((True, False) if law is Law.LLOS else (law.uses_ground_velocity,))
    ]
    fig, (ax_p, ax_b) = plt.subplots(1, 2, figsize=(12, 5.5))
    ax_p.plot(path[:, 1], path[:, 0], "k--o", lw=1, ms=4, label="path")
    labels, rms = [], []
    for law, sideslip in laws:
        r = simulate(base.with_guidance(law=law, sideslip=sideslip))
        m = r.metrics()
        label = law.value + ("" if sideslip or not law.uses_ground_velocity else " (no SF)")
        ax_p.plot(_series(r, "east_m"), _series(r, "north_m"), lw=1, label=label)
        labels.append(label + ("" if m["completed"] else " *"))
        rms.append(m["xte_rms_m"])
    ax_p.set(xlabel="east [m]", ylabel="north [m]", title="paths")
    ax_p.set_aspect("equal")
    ax_p.legend(fontsize=7)
    ax_p.grid(True, alpha=0.3)
    ax_b.barh(labels, rms)
    ax_b.set(xlabel="distance-to-path RMS [m]", title="paper scenario (* = not completed)")
    ax_b.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def _realistic_yaw(plt: Any) -> Any:
    """The paper's crab feedback and the default law with 100 N m of yaw torque."""
    before, after = realistic_yaw_runs()
    fig, axes = plt.subplots(4, 2, figsize=(13, 10), sharex=True, sharey="row")
    for col, (r, title) in enumerate(
        ((before, "paper (32)-(33): crab measured at the heading"), (after, "default"))
    ):
        m = r.metrics()
        t = _series(r, "t_s")
        tg = np.array([g["t_s"] for g in r.guidance])
        ax = axes[:, col]
        ax[0].plot(t, np.degrees(np.unwrap(_series(r, "yaw_rad"))), label="psi")
        ax[0].step(
            tg,
            np.degrees(np.unwrap([g["heading_cmd_rad"] for g in r.guidance])),
            where="post",
            ls="--",
            label="psi_cmd",
        )
        ax[0].set(ylabel="heading [deg]")
        ax[0].legend(fontsize=8, loc="upper right")
        ax[1].step(tg, np.degrees([g["sideslip_rad"] for g in r.guidance]), where="post")
        ax[1].set(ylabel="crab used [deg]")
        tau_n = _series(r, "tau_n_nm")
        ax[2].plot(t, tau_n, lw=0.5, label="tau_N")
        window = max(1, round(0.5 / r.scenario.sim.step_s))
        ax[2].plot(t, np.convolve(tau_n, np.ones(window) / window, "same"), label="0.5 s mean")
        ax[2].set(ylabel="tau_N [N m]")
        ax[2].legend(fontsize=8, loc="upper right")
        ax[3].plot(t, np.hypot(_series(r, "u_m_s"), _series(r, "v_m_s")))
        ax[3].set(ylabel="ground speed [m/s]", xlabel="t [s]")
        status = "completed" if m["completed"] else "NOT completed"
        ax[0].set_title(
            f"{title}\n{status}, RMS {m['xte_rms_m']:.2f} m, "
            f"{m['torque_reversals']} torque reversals",
            fontsize=10,
        )
        for a in ax:
            a.grid(True, alpha=0.3)
    fig.suptitle(
        f"Paper mission, tau_N max {REALISTIC_YAW_NM:.0f} N m, 1 m/s current towards "
        f"{REALISTIC_CURRENT_DEG:.0f} deg (the 3rd leg heads into it)"
    )
    fig.tight_layout()
    return fig

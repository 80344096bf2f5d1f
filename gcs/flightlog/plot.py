"""`gcs replay --plot`: paper-style figures of a logged flight (matplotlib, Agg backend).

Panels: position vs reference for N, E and D; attitude (roll/pitch/yaw of the state, and of the
attitude setpoint when the law outputs attitudes); the sliding surfaces s_x, s_y, s_z; and the
collective thrust (sent and before validation).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from flightdefs.rotations import euler_from_quat
from gcs.errors import UserError
from gcs.flightlog import schemas as sch
from gcs.flightlog.reader import LogReadResult

_MARGINS = {
    "left": 0.07,
    "right": 0.985,
    "bottom": 0.055,
    "top": 0.945,
    "wspace": 0.2,
    "hspace": 0.1,
}


def _arr(rows: list[Any]) -> np.ndarray:
    return np.array([[math.nan if x is None else x for x in r] for r in rows], dtype=float)


def plot_log(log: LogReadResult, out: Path) -> Path:
    """Write the figure to `out` (PNG, or any format matplotlib infers from the suffix)."""
    steps = [d for _, d in log.iter_json(sch.TOPIC_STEP)]
    steps = [d for d in steps if isinstance(d, dict) and "state" in d and "reference" in d]
    if not steps:
        raise UserError(f"{log.source}: no controller steps to plot")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([d["t_vehicle_s"] or math.nan for d in steps], dtype=float)
    pos = _arr([d["state"]["pos_ned_m"] for d in steps])
    ref = _arr([d["reference"]["pos_ned_m"] for d in steps])
    att = np.degrees([euler_from_quat(np.asarray(d["state"]["q_ned_frd"])) for d in steps])
    sp_att = [d["setpoint"] for d in steps if d["setpoint"].get("kind") == "attitude"]
    surf = _arr([d["diagnostics"]["sliding_surface"][:3] for d in steps])
    thrust = np.array([d["setpoint"]["thrust_n"] for d in steps], dtype=float)
    raw_thrust = np.array([d["raw_setpoint"]["thrust_n"] for d in steps], dtype=float)

    fig, axes = plt.subplots(3, 2, figsize=(12, 10), sharex=True)
    for k, (ax, name) in enumerate(zip(axes.flat[:3], ("north", "east", "down"), strict=True)):
        ax.plot(t, pos[:, k], lw=1.2, label="vehicle")
        ax.plot(t, ref[:, k], "k--", lw=1.2, label="reference", zorder=3)
        ax.set_ylabel(f"{name} [m]")
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
    ax = axes.flat[3]
    for k, name in enumerate(("roll", "pitch", "yaw")):
        ax.plot(t, att[:, k], lw=1.0, label=name)
    if len(sp_att) == len(steps):
        sp = np.degrees([euler_from_quat(np.asarray(s["q_ned_frd"])) for s in sp_att])
        for k in range(3):
            ax.plot(t, sp[:, k], "--", lw=0.8, color=f"C{k}")
    ax.set_ylabel("attitude [deg] (dashed: setpoint)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes.flat[4]
    for k, name in enumerate(("s_x", "s_y", "s_z")):
        ax.plot(t, surf[:, k], lw=1.0, label=name)
    ax.set_ylabel("sliding surfaces")
    ax.set_xlabel("vehicle time [s]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes.flat[5]
    ax.plot(t, raw_thrust, lw=0.8, alpha=0.6, label="law output")
    ax.plot(t, thrust, lw=1.2, label="sent (validated)")
    ax.set_ylabel("collective thrust [N]")
    ax.set_xlabel("vehicle time [s]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    law = steps[0].get("law", "?")
    fig.suptitle(f"{Path(log.source).name}: law {law}, {len(steps)} steps")
    # A layout fixed once (margins as tight_layout finds them for this grid), not re-flowed.
    fig.subplots_adjust(**_MARGINS)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out

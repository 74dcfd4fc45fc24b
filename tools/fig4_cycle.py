"""The bell's velocity over one cycle (the paper's Fig. 4), averaged over the last cycles of
runs, against the stroke: for comparing its shape with a real Aurelia's (README, "The bell
swims"). Each run's curve is its mean over the last ``--cycles`` cycles, the band their range;
the grey curve is the stroke's phase s(t) (1 at full contraction).

    .venv/bin/python tools/fig4_cycle.py runs/i12/w4_h4/run.h5 runs/i12/w4_h2/run.h5 \
        --cycles 5 --out docs/aurelia_cycle_velocity.png
"""
import argparse
import tomllib

import h5py
import numpy as np


def cycle_profile(path, cycles: int, samples: int = 200):
    """(phase (S,), mean velocity (S,), min (S,), max (S,), mean speed, label) of a run's last
    ``cycles`` whole cycles [m/s]."""
    with h5py.File(path, "r", locking=False) as f:
        scene = tomllib.loads(f.attrs["scene"])
        t, v, y = (f[f"steps/{k}"][:] for k in ("time", "body_v", "body_y"))
    bell = scene["bell"]
    period = bell["t_cont"] + bell["t_exp"]
    whole = int(np.floor(t[-1] / period + 1e-9))
    first = max(0, whole - cycles)
    phase = (np.arange(samples) + 0.5) / samples
    curves = np.array([np.interp((c + phase) * period, t, v) for c in range(first, whole)])
    speed = (np.interp(whole * period, t, y) - np.interp(first * period, t, y)) / (
        (whole - first) * period)
    nx, ny = scene["domain"]["resolution"]
    h = scene["domain"]["size"][0] / nx
    width = scene["domain"]["size"][0] / bell.get("diameter", 0.1)
    label = (f"{width:.3g} diameters wide, h = {1e3 * h:.3g} mm, cycles {first + 1}-{whole}, "
             f"mean {1e3 * speed:.2f} mm/s")
    return phase, curves.mean(0), curves.min(0), curves.max(0), speed, label, bell


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--cycles", type=int, default=5)
    parser.add_argument("--out", default="aurelia_cycle_velocity.png")
    args = parser.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from jellywarp.rbf import gait_phase

    fig, (ax, an) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    for k, path in enumerate(args.runs):
        phase, mean, lo, hi, speed, label, bell = cycle_profile(path, args.cycles)
        ax.fill_between(phase, 1e3 * lo, 1e3 * hi, color=f"C{k}", alpha=0.2)
        ax.plot(phase, 1e3 * mean, color=f"C{k}", label=label)
        an.plot(phase, mean / speed, color=f"C{k}", label=", ".join(label.split(", ")[:2]))
        period = bell["t_cont"] + bell["t_exp"]
    s = [gait_phase(p * period, bell["t_cont"], bell["t_exp"]) for p in phase]
    for a in (ax, an):
        a.axvline(bell["t_cont"] / period, color="grey", ls="--", lw=0.8)
        a.axhline(0, color="k", lw=0.5)
        a.set_xlabel("fraction of the cycle")
        twin = a.twinx()
        twin.plot(phase, s, color="0.6", lw=1)
        twin.set_ylim(0, 4)
        twin.set_yticks([])
    ax.set_ylabel("bell velocity [mm/s]")
    ax.set_title("velocity over the cycle (grey: stroke phase s)")
    ax.legend(fontsize=7, loc="upper right")
    an.set_ylabel("velocity / mean speed")
    an.set_title("the same, over each run's mean speed")
    an.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

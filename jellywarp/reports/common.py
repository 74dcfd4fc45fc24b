"""What the reports share (docs/design.md): the remap and lambda settings they compare, the
parsing of --settings and --resolutions, the grid of n nodes along a scene's longer side, the
untimed warm-up run before the timed ones, and the writing of their tables."""

import csv
from pathlib import Path

from jellywarp.run import run_scene
from jellywarp.scene import SceneError, load_scene

SETTINGS = (("mls2", "lattice"), ("mls2", "continuum"), ("shepard", "lattice"),
            ("shepard", "continuum"))


def square_resolution(scene, n: int) -> list[int]:
    """n nodes along the longer side, square cells."""
    sx, sy = scene.domain.size
    long = max(sx, sy)
    return [max(4, round(n * sx / long)), max(4, round(n * sy / long))]


def parse_settings(text: str):
    """--settings: "all" or remap/lambda pairs, comma-separated."""
    if text == "all":
        return SETTINGS
    out = []
    for item in text.split(","):
        remap, _, lam = item.partition("/")
        if (remap, lam) not in SETTINGS:
            raise SceneError(f"--settings {item}: expected remap/lambda with remap in mls2, "
                             "shepard and lambda in lattice, continuum")
        out.append((remap, lam))
    return out


def parse_sizes(text: str) -> list[int]:
    """--resolutions: distinct node counts of at least 4, comma-separated."""
    try:
        sizes = [int(s) for s in text.split(",")]
    except ValueError:
        raise SceneError(f"--resolutions {text}: expected integers like 32,64,100") from None
    if min(sizes) < 4 or len(set(sizes)) != len(sizes):
        raise SceneError(f"--resolutions {text}: distinct node counts of at least 4")
    return sizes


def warm_up(args, base, n: int) -> None:
    """One untimed step of the scene (``base``, as read) at n nodes along its longer side, so
    that Warp's kernel compilation (seconds on a fresh cache) is not charged to the first timed
    run."""
    scene = load_scene(args.scene, list(args.overrides) + [
        f"domain.resolution={square_resolution(base, n)}", "time.end=1e-12"])
    run_scene(scene, None, device=args.device, progress=False)


def write_csv(path: Path, rows: list, fieldnames=None) -> None:
    """Rows (dicts) as a CSV table with a header; columns those of the first row unless named
    (a row without one of them leaves it empty)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fieldnames or list(rows[0]), restval="")
        w.writeheader()
        w.writerows(rows)


def write_table(out: Path, name: str, text: str, rows: list, fieldnames=None) -> None:
    """A report's printed table as out/NAME.txt and its rows as out/NAME.csv."""
    (out / f"{name}.txt").write_text(text + "\n")
    write_csv(out / f"{name}.csv", rows, fieldnames)

"""Same answers before and after a refactor: every scene run at two commits with the same
overrides, their run.h5 (and checkpoint.npz) compared dataset by dataset.

    .venv/bin/python tools/same_answers.py [--old fe2d1bf] [--new HEAD|worktree]
        [--scenes GLOB ...] [--jobs 1] [--keep DIR] [--repeat-old] [--plan]

Each commit is exported with ``git archive`` into a temporary folder (so that edits made in the
working tree meanwhile do not disturb a run; ``--new worktree`` takes /work/main's working tree as
it is) and run as ``python -m jellywarp run SCENE --out DIR --quiet --set ...`` from that folder
with PYTHONPATH pointing at it (checked: ``import jellywarp`` must pick the folder's copy, not the
editable install). A commit whose kernels sit in a top-level ``kernels/`` (installed as
``jellywarp.kernels`` by a package-dir mapping, before the refactor) gets the link
``jellywarp/kernels -> ../kernels``.

Length of the runs: the scene files are loaded at the old commit (``jellywarp.run.creature_of``)
to learn each one's time step and step count; a scene longer than its allowance gets
``--set time.end=K*dt`` (K steps), identically on both sides, shown in the table. The allowance
is estimated from the node count: min(the scene's steps, max(--max-steps, what fits in
--cheap-seconds), max(--min-steps, what fits in --max-seconds)), run whole when that is 3/4 of it
or more; so a small stability case runs whole (its stop or its verdict included), a large grid a
few steps (``--plan`` lists them). A run always writes a frame at t = 0 and one at its last step
(a note warns of fewer than 2 frames). ``--set KEY=VALUE`` adds an override to
every scene (both sides), e.g. a coarser domain.resolution; it is printed in the table.

What must agree (else the scene "differs", exit 1):
  * the exit code and, when it is not 0, the last line of stderr and of stdout (the error or the
    STOPPED cause; the tree's folder, the output folder and the wall time masked);
  * every dataset of run.h5 and every array of checkpoint.npz: same names, dtype, shape and
    values, NaN equal to NaN (np.array_equal(equal_nan=True)); except the step record
    ``solver_residual`` (and the ``max_solver_residual`` attribute), which may differ per step
    by |a - b| <= 1e-6 max(|a|, |b|), or both below 1e-14; the largest relative difference seen
    is printed (the column "resid rel"; pairs both below 1e-14 left out);
  * every attribute of every object of run.h5, after masking the two trees' folders and the
    output folders in strings, except the attributes allowed to differ: wall times, timings,
    versions, dates, paths, hostnames (see ALLOWED_WORDS), and those only on the new side. Every
    attribute difference is printed, allowed or not, for a human to judge.
The old and new stdout are compared too (wall time and paths masked): a difference is a note only.

Both sides get the same environment: one BLAS/OpenMP thread (unless set already), the same
Warp kernel cache (WARP_CACHE_PATH if set, else Warp's default: it is content-hashed, so the two
commits share the modules whose source did not change), the same seed (0).

``--repeat-old`` runs the old commit twice first: the two must be identical, else the comparison
of that scene is not meaningful (counted apart, exit 1). ``--plan`` prints the overrides only.
"""

import argparse
import fnmatch
import glob
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np

REPO = Path(__file__).resolve().parent.parent
DEFAULT_SCENES = ("scenes/*.toml", "scenes/stability/*.toml")
RESIDUAL_REL = 1e-6
RESIDUAL_ABS = 1e-14
# an attribute whose name has one of these words (split at _ . - and spaces) may differ
ALLOWED_WORDS = {"wall", "elapsed", "timing", "timings", "timer", "seconds", "duration", "date",
                 "dates", "datetime", "timestamp", "created", "modified", "host", "hostname",
                 "node", "path", "paths", "dir", "folder", "cwd", "user", "version", "versions",
                 "pid"}
ALLOWED_SUFFIXES = ("_s", "_ms", "_version", "_time_s")
# rough cost of one step on one CPU core: a fixed part [s] (launches, Python) and a part per node
# [s], for a bell step (its factorisation every step) and a fluid one
STEP_COST, BELL_COST, FLUID_COST = 8e-3, 20e-6, 3e-6


def step_cost(info: dict) -> float:
    return STEP_COST + info["nodes"] * (BELL_COST if info["bell"] else FLUID_COST)


# ---------------------------------------------------------------------------------------------
# trees: a commit exported, or the working tree


def git(*args, cwd=REPO, check=True) -> str:
    out = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True)
    if check and out.returncode != 0:
        raise SystemExit(f"git {' '.join(args)}: {out.stderr.strip()}")
    return out.stdout.strip()


class Tree:
    """A source tree to run: ``label`` (old/new), ``rev`` as asked, ``root`` its folder."""

    def __init__(self, label: str, rev: str, root: Path, describe: str, exported: bool):
        self.label, self.rev, self.root, self.describe, self.exported = \
            label, rev, root, describe, exported

    def env(self, python_path_only=False) -> dict:
        env = dict(os.environ)
        env["PYTHONPATH"] = str(self.root)
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, "1")
        env.pop("PYTHONSTARTUP", None)
        return env


def make_tree(label: str, rev: str, parent: Path, python: str) -> Tree:
    """Export ``rev`` under ``parent/label`` (or take the working tree for rev 'worktree') and
    check that it imports its own jellywarp and jellywarp.kernels."""
    if rev == "worktree":
        dirty = git("status", "--short", "--untracked-files=no")
        head = git("rev-parse", "--short", "HEAD")
        describe = (f"working tree of {REPO} (HEAD {head}, "
                    f"{len(dirty.splitlines())} modified tracked file(s))")
        tree = Tree(label, rev, REPO, describe, exported=False)
    else:
        sha = git("rev-parse", "--verify", f"{rev}^{{commit}}")
        subject = git("log", "-1", "--format=%s", sha)
        root = parent / label
        root.mkdir(parents=True)
        archive = subprocess.Popen(["git", "archive", "--format=tar", sha], cwd=REPO,
                                   stdout=subprocess.PIPE)
        untar = subprocess.run(["tar", "-x", "-C", str(root)], stdin=archive.stdout)
        archive.stdout.close()
        if archive.wait() != 0 or untar.returncode != 0:
            raise SystemExit(f"git archive {sha} | tar -x -C {root}: failed")
        if not (root / "jellywarp" / "kernels").exists() and (root / "kernels").is_dir():
            (root / "jellywarp" / "kernels").symlink_to(Path("..") / "kernels")
        describe = f"{sha[:10]} {subject[:70]}"
        tree = Tree(label, rev, root, describe, exported=True)
    probe = subprocess.run(
        [python, "-c", "import jellywarp, jellywarp.kernels, os; "
         "print(os.path.realpath(jellywarp.__file__)); "
         "print(os.path.realpath(jellywarp.kernels.__file__))"],
        cwd=tree.root, env=tree.env(), capture_output=True, text=True)
    found = probe.stdout.split()
    want = os.path.realpath(tree.root)
    if probe.returncode != 0 or len(found) != 2 or \
            not all(p.startswith(want + os.sep) for p in found):
        raise SystemExit(f"{label} ({rev}): import jellywarp does not pick {tree.root}: "
                         f"{probe.stdout.strip()} {probe.stderr.strip()[-500:]}")
    return tree


# ---------------------------------------------------------------------------------------------
# the plan: each scene's time step and step count, at the old commit

PROBE = r"""
import json, sys
from jellywarp.scene import load_scene
from jellywarp.run import creature_of
overrides = json.loads(sys.argv[1])
for path in sys.argv[2:]:
    info = {"path": path}
    try:
        s = load_scene(path, overrides)
        c = creature_of(s)
        nodes = 1
        for r in s.domain.resolution:
            nodes *= int(r)
        info.update(ok=True, dt=float(c.dt), steps=int(c.steps), end=float(s.time.end),
                    frame_interval=float(s.output.frame_interval), nodes=nodes,
                    resolution=list(s.domain.resolution), bell=s.bell is not None)
    except Exception as err:
        info.update(ok=False, error=f"{type(err).__name__}: {err}")
    print("PLAN " + json.dumps(info), flush=True)
"""


def probe_scenes(tree: Tree, paths: list, overrides: list, python: str) -> dict:
    if not paths:
        return {}
    out = subprocess.run([python, "-c", PROBE, json.dumps(overrides), *paths], cwd=tree.root,
                         env=tree.env(), capture_output=True, text=True)
    found = {}
    for line in out.stdout.splitlines():
        if line.startswith("PLAN "):
            info = json.loads(line[5:])
            found[info["path"]] = info
    if out.returncode != 0:
        print(f"warning: the plan probe at {tree.label} exited {out.returncode}: "
              f"{last_line(out.stderr)}", file=sys.stderr)
    return found


def plan_scene(info: dict, args) -> tuple[list, int | None, str]:
    """(the overrides of the length, the steps planned, a note)."""
    if info is None or not info.get("ok"):
        return [], None, "not loadable at the old commit: run as is"
    cost = step_cost(info)
    allowed = min(info["steps"], max(args.max_steps, int(args.cheap_seconds / cost)),
                  max(args.min_steps, int(args.max_seconds / cost)))
    if allowed >= 0.75 * info["steps"]:   # no cut of a few steps off the end
        return [], info["steps"], ""
    end = allowed * info["dt"]
    return [f"time.end={end!r}"], allowed, f"of {info['steps']} steps"


# ---------------------------------------------------------------------------------------------
# running

MASK_WALL = re.compile(r"wall time [0-9.]+ s \([0-9.]+ ms/step\)")


def last_line(text: str) -> str:
    """The last non-empty line that is not a Warp banner or warning."""
    for line in reversed(text.splitlines()):
        s = line.strip()
        if s and not s.startswith(("Warp ", "Module ")):
            return s
    return ""


class Masker:
    """Replaces the folders of the trees and of the outputs in strings."""

    def __init__(self):
        self.pairs = []

    def add(self, path, token: str) -> None:
        for p in {str(path), os.path.realpath(path)}:
            self.pairs.append((p, token))
        self.pairs.sort(key=lambda pt: -len(pt[0]))   # longest first

    def extend(self, other: "Masker") -> None:
        self.pairs = sorted(self.pairs + other.pairs, key=lambda pt: -len(pt[0]))

    def __call__(self, text: str) -> str:
        for p, token in self.pairs:
            text = text.replace(p, token)
        return MASK_WALL.sub("wall time <masked>", text)


def run_one(tree: Tree, scene: str, overrides: list, out: Path, python: str, timeout: float):
    """Run ``scene`` at ``tree`` into ``out``: dict(rc, stdout, stderr, seconds)."""
    cmd = [python, "-m", "jellywarp", "run", scene, "--out", str(out), "--quiet"]
    for o in overrides:
        cmd += ["--set", o]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=tree.root, env=tree.env(), capture_output=True, text=True,
                           timeout=timeout)
        rc, so, se = p.returncode, p.stdout, p.stderr
    except subprocess.TimeoutExpired as err:
        rc = "timeout"
        so = err.stdout.decode() if isinstance(err.stdout, bytes) else (err.stdout or "")
        se = err.stderr.decode() if isinstance(err.stderr, bytes) else (err.stderr or "")
    seconds = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    (out.parent / f"{out.name}.stdout.txt").write_text(so)
    (out.parent / f"{out.name}.stderr.txt").write_text(se)
    (out.parent / f"{out.name}.command.txt").write_text(
        f"cd {tree.root} && PYTHONPATH={tree.root} " + " ".join(cmd) + "\n")
    return dict(rc=rc, stdout=so, stderr=se, seconds=seconds, out=out, cmd=cmd)


# ---------------------------------------------------------------------------------------------
# comparing


def allowed_attribute(name: str) -> bool:
    base = name.rsplit("/", 1)[-1].lower()
    words = set(re.split(r"[_.\-\s]+", base))
    return bool(words & ALLOWED_WORDS) or base.endswith(ALLOWED_SUFFIXES)


def is_residual(name: str) -> bool:
    return "solver_residual" in name.rsplit("/", 1)[-1]


def residual_check(a: np.ndarray, b: np.ndarray) -> tuple[bool, float]:
    """Per element |a - b| <= 1e-6 max(|a|, |b|) or both below 1e-14 (NaN equal to NaN):
    (all within, the largest relative difference)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        same = (a == b) | (np.isnan(a) & np.isnan(b))
        diff = np.abs(a - b)
        scale = np.maximum(np.abs(a), np.abs(b))
        tiny = (np.abs(a) < RESIDUAL_ABS) & (np.abs(b) < RESIDUAL_ABS)
        ok = same | tiny | (diff <= RESIDUAL_REL * scale)
        # pairs both below the absolute floor pass whatever their ratio: not counted
        rel = np.where(same | tiny, 0.0, np.where(scale > 0, diff / scale, np.inf))
    rel = rel[~np.isnan(rel)] if rel.size else rel
    worst = float(rel.max()) if rel.size else 0.0
    if not np.isfinite(worst):
        worst = math.inf
    return bool(ok.all()), worst


def arrays_equal(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def _plain(value, mask):
    """An attribute or array value made comparable: strings masked."""
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, str):
        return mask(value)
    arr = np.asarray(value)
    if arr.dtype.kind in "OSU":
        return [_plain(v, mask) for v in arr.ravel().tolist()] + [arr.shape]
    return arr


def values_equal(a, b, mask) -> bool:
    pa, pb = _plain(a, mask), _plain(b, mask)
    if isinstance(pa, np.ndarray) and isinstance(pb, np.ndarray):
        return pa.dtype == pb.dtype and pa.shape == pb.shape and arrays_equal(pa, pb)
    return type(pa) is type(pb) and pa == pb


def short(value, width=60) -> str:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    text = repr(value) if not isinstance(value, str) else value
    text = text.replace("\n", "\\n")
    return text if len(text) <= width else text[:width - 3] + "..."


def string_diff(a: str, b: str) -> str:
    """The first differing lines of two multi-line strings."""
    la, lb = a.splitlines(), b.splitlines()
    for k in range(max(len(la), len(lb))):
        x = la[k] if k < len(la) else "<none>"
        y = lb[k] if k < len(lb) else "<none>"
        if x != y:
            return f"line {k + 1}: old {x!r} new {y!r}"
    return "same lines"


class Comparison:
    """What a file comparison found."""

    def __init__(self):
        self.counts = {"h5": 0, "npz": 0}
        self.failures = []         # differences that fail the scene
        self.allowed = []          # attribute differences allowed
        self.remarks = []          # equal but not bitwise, and the like
        self.residual = None       # largest relative difference of solver_residual

    def residual_seen(self, rel: float) -> None:
        self.residual = rel if self.residual is None else max(self.residual, rel)

    @property
    def same(self) -> bool:
        return not self.failures


def _compare_attrs(where: str, attrs_a, attrs_b, mask, cmp: Comparison) -> None:
    names = sorted(set(attrs_a) | set(attrs_b))
    for name in names:
        full = f"{where}@{name}"
        if name not in attrs_b:
            (cmp.allowed if allowed_attribute(name) else cmp.failures).append(
                f"attribute {full} only on the old side ({short(attrs_a[name])})")
            continue
        if name not in attrs_a:
            cmp.allowed.append(f"new attribute {full} = {short(attrs_b[name])}")
            continue
        a, b = attrs_a[name], attrs_b[name]
        if is_residual(name):
            try:
                ok, rel = residual_check(np.asarray(a), np.asarray(b))
            except (TypeError, ValueError):
                ok, rel = values_equal(a, b, mask), None
            if rel is not None and rel > 0:
                cmp.residual_seen(rel)
            if not ok:
                cmp.failures.append(f"attribute {full}: old {short(a)} new {short(b)} "
                                    f"(relative difference {rel:.3g})")
            elif rel:
                cmp.allowed.append(f"attribute {full}: old {short(a)} new {short(b)} "
                                   f"(relative {rel:.3g}, within {RESIDUAL_REL:g})")
            continue
        if values_equal(a, b, mask):
            if not values_equal(a, b, lambda s: s):
                cmp.remarks.append(f"attribute {full} differs only by the folders")
            continue
        detail = f"old {short(a)} new {short(b)}"
        pa, pb = _plain(a, mask), _plain(b, mask)
        if isinstance(pa, str) and isinstance(pb, str) and ("\n" in pa or "\n" in pb):
            detail = string_diff(pa, pb)
        if allowed_attribute(name):
            cmp.allowed.append(f"attribute {full} (allowed to differ): {detail}")
        else:
            cmp.failures.append(f"attribute {full}: {detail}")


def _compare_arrays(name: str, a: np.ndarray, b: np.ndarray, mask, cmp: Comparison) -> None:
    if a.dtype != b.dtype or a.shape != b.shape:
        cmp.failures.append(f"{name}: old {a.dtype}{list(a.shape)} new {b.dtype}{list(b.shape)}")
        return
    if a.dtype.kind in "OSU":
        if not values_equal(a, b, mask):
            cmp.failures.append(f"{name}: strings differ")
        return
    if is_residual(name):
        ok, rel = residual_check(a, b)
        cmp.residual_seen(rel)
        if not ok:
            bad = int(np.count_nonzero(~_within(a, b)))
            cmp.failures.append(f"{name}: {bad} of {a.size} values beyond {RESIDUAL_REL:g} "
                                f"relative (largest {rel:.3g})")
        return
    if arrays_equal(a, b):
        if a.tobytes() != b.tobytes():
            cmp.remarks.append(f"{name}: equal but not bitwise (signed zeros or NaN payloads)")
        return
    with np.errstate(invalid="ignore"):
        differs = ~((a == b) | ((np.isnan(a) & np.isnan(b)) if a.dtype.kind in "fc" else False))
    count = int(np.count_nonzero(differs))
    detail = f"{count} of {a.size} values differ"
    if a.dtype.kind in "fciu" and count:
        first = np.argwhere(differs)[0]
        idx = tuple(int(i) for i in first)
        detail += f", first at {list(idx)}: old {a[idx]!r} new {b[idx]!r}"
        if a.dtype.kind in "fc":
            with np.errstate(invalid="ignore", divide="ignore"):
                d = np.abs(a.astype(np.float64) - b.astype(np.float64))
                s = np.maximum(np.abs(a), np.abs(b))
                rel = np.where(s > 0, d / s, 0.0)[differs]
            rel = rel[np.isfinite(rel)]
            if rel.size:
                detail += f"; largest relative difference {rel.max():.3g}"
    cmp.failures.append(f"{name}: {detail}")


def _within(a, b):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return ((a == b) | (np.isnan(a) & np.isnan(b))
                | ((np.abs(a) < RESIDUAL_ABS) & (np.abs(b) < RESIDUAL_ABS))
                | (np.abs(a - b) <= RESIDUAL_REL * np.maximum(np.abs(a), np.abs(b))))


def compare_h5(path_a: Path, path_b: Path, mask, cmp: Comparison) -> None:
    """Every object of two run.h5 files: datasets' values and every object's attributes."""
    try:
        fa = h5py.File(path_a, "r")
    except OSError as err:
        cmp.failures.append(f"{path_a.name} at old does not open: {err}")
        return
    try:
        fb = h5py.File(path_b, "r")
    except OSError as err:
        fa.close()
        cmp.failures.append(f"{path_b.name} at new does not open: {err}")
        return
    with fa, fb:
        objects_a, objects_b = {"/": fa}, {"/": fb}
        # (visititems stops at a callback's first value other than None)
        fa.visititems(lambda n, o: objects_a.__setitem__(n, o))
        fb.visititems(lambda n, o: objects_b.__setitem__(n, o))
        for name in sorted(set(objects_a) | set(objects_b)):
            if name not in objects_b:
                cmp.failures.append(f"{name}: only on the old side")
                continue
            if name not in objects_a:
                cmp.failures.append(f"{name}: only on the new side")
                continue
            oa, ob = objects_a[name], objects_b[name]
            da, db = isinstance(oa, h5py.Dataset), isinstance(ob, h5py.Dataset)
            if da != db:
                cmp.failures.append(f"{name}: a {'dataset' if da else 'group'} on the old side, "
                                    f"a {'dataset' if db else 'group'} on the new")
                continue
            if da:
                _compare_arrays(name, np.asarray(oa[()]), np.asarray(ob[()]), mask, cmp)
                cmp.counts["h5"] += 1
            _compare_attrs(name, dict(oa.attrs), dict(ob.attrs), mask, cmp)


def compare_npz(path_a: Path, path_b: Path, mask, cmp: Comparison) -> None:
    try:
        za, zb = np.load(path_a, allow_pickle=False), np.load(path_b, allow_pickle=False)
    except Exception as err:
        cmp.failures.append(f"{path_a.name}: does not load ({err})")
        return
    with za, zb:
        for key in sorted(set(za.files) | set(zb.files)):
            if key not in za.files or key not in zb.files:
                side = "old" if key in za.files else "new"
                cmp.failures.append(f"{path_a.name}:{key}: only on the {side} side")
                continue
            a, b = za[key], zb[key]
            if a.dtype.kind == "U" and a.shape == () and key == "meta":
                cmp.counts["npz"] += 1
                try:   # JSON metadata: compare its fields, so that the difference is named
                    ma, mb = json.loads(mask(str(a))), json.loads(mask(str(b)))
                except ValueError:
                    ma, mb = mask(str(a)), mask(str(b))
                if ma != mb:
                    if isinstance(ma, dict) and isinstance(mb, dict):
                        for k in sorted(set(ma) | set(mb)):
                            if ma.get(k) != mb.get(k):
                                x, y = ma.get(k, "<none>"), mb.get(k, "<none>")
                                detail = (string_diff(x, y) if isinstance(x, str)
                                          and isinstance(y, str) else f"old {short(x)} new "
                                          f"{short(y)}")
                                cmp.failures.append(f"{path_a.name}:meta.{k}: {detail}")
                    else:
                        cmp.failures.append(f"{path_a.name}:meta differs")
                continue
            _compare_arrays(f"{path_a.name}:{key}", a, b, mask, cmp)
            cmp.counts["npz"] += 1


def compare_outputs(ra: dict, rb: dict, mask) -> Comparison:
    """Two runs of one scene: exit codes, last lines, run.h5, checkpoint.npz, other files."""
    cmp = Comparison()
    for side, r in (("old", ra), ("new", rb)):
        if r["rc"] == "timeout":
            cmp.failures.append(f"the {side} run timed out after {r['seconds']:.0f} s "
                                "(--timeout)")
    if ra["rc"] != rb["rc"]:
        cmp.failures.append(f"exit code old {ra['rc']} new {rb['rc']} (new: "
                            f"{mask(last_line(rb['stderr']) or last_line(rb['stdout']))!r})")
    elif ra["rc"] != 0:
        for stream in ("stderr", "stdout"):
            la, lb = mask(last_line(ra[stream])), mask(last_line(rb[stream]))
            if la != lb:
                cmp.failures.append(f"last line of {stream}: old {la!r} new {lb!r}")
    oa, ob = mask(ra["stdout"]).splitlines(), mask(rb["stdout"]).splitlines()
    if oa != ob and not cmp.failures:
        diff = next((f"old {x!r} new {y!r}" for x, y in zip(oa + ["<none>"] * len(ob),
                                                            ob + ["<none>"] * len(oa))
                     if x != y), "")
        cmp.remarks.append(f"stdout differs (not failed): {diff}")
    files_a = {p.name for p in ra["out"].iterdir()} if ra["out"].is_dir() else set()
    files_b = {p.name for p in rb["out"].iterdir()} if rb["out"].is_dir() else set()
    for name in ("run.h5", "checkpoint.npz"):
        if (name in files_a) != (name in files_b):
            cmp.failures.append(f"{name} written only on the {'old' if name in files_a else 'new'}"
                                " side")
        elif name in files_a:
            (compare_h5 if name.endswith(".h5") else compare_npz)(
                ra["out"] / name, rb["out"] / name, mask, cmp)
    others = (files_a | files_b) - {"run.h5", "checkpoint.npz"}
    for name in sorted(others):
        if name not in files_a or name not in files_b:
            cmp.remarks.append(f"file {name} only on the {'old' if name in files_a else 'new'} "
                               "side (not compared)")
        elif (ra["out"] / name).read_bytes() != (rb["out"] / name).read_bytes():
            cmp.remarks.append(f"file {name} differs (not compared further)")
    return cmp


# ---------------------------------------------------------------------------------------------


def scene_paths(trees: list, patterns: list) -> dict:
    """{scene path relative to the tree: [labels of the trees that have it]}, in order."""
    found = {}
    for tree in trees:
        for pattern in patterns:
            for p in sorted(glob.glob(pattern, root_dir=tree.root)):
                if p.endswith(".toml"):
                    found.setdefault(p, [])
                    if tree.label not in found[p]:
                        found[p].append(tree.label)
    return found


def scene_id(path: str) -> str:
    p = path[len("scenes/"):] if path.startswith("scenes/") else path
    return re.sub(r"[^A-Za-z0-9_.+-]", "__", p[:-5] if p.endswith(".toml") else p)


def table(rows: list, headers: list) -> str:
    widths = [max(len(str(h)), *(len(str(r[k])) for r in rows)) if rows else len(str(h))
              for k, h in enumerate(headers)]
    widths[-1] = 0   # the note runs free
    line = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()
    return "\n".join([line(headers), line(["-" * max(w, len(h)) for w, h in
                                           zip(widths, headers)])] + [line(r) for r in rows])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.splitlines()[1:]))
    ap.add_argument("--old", default="fe2d1bf", help="the reference commit (default fe2d1bf)")
    ap.add_argument("--new", default="HEAD", help="commit to check, or 'worktree' for the "
                    f"working tree of {REPO} as it is (default HEAD)")
    ap.add_argument("--scenes", nargs="+", default=list(DEFAULT_SCENES), metavar="GLOB",
                    help="scene files, globs relative to the repository root (default "
                    + " ".join(DEFAULT_SCENES) + ")")
    ap.add_argument("--exclude", nargs="+", default=[], metavar="GLOB",
                    help="scene paths to leave out (fnmatch patterns)")
    ap.add_argument("--jobs", type=int, default=1, help="scenes run at once (default 1)")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR",
                    help="keep the exported trees, outputs and logs in DIR (default: a temporary "
                    "folder, removed at the end)")
    ap.add_argument("--repeat-old", action="store_true",
                    help="run the old commit twice first: both must be identical")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for every scene, on both sides (e.g. a coarser "
                    "domain.resolution)")
    ap.add_argument("--max-steps", type=int, default=40, help="steps a scene runs at most, "
                    "unless it fits in --cheap-seconds (default 40)")
    ap.add_argument("--cheap-seconds", type=float, default=4.0, help="a scene estimated to run "
                    "this long or less [s, one core] runs whole (default 4)")
    ap.add_argument("--max-seconds", type=float, default=10.0, help="estimated stepping time a "
                    "scene is cut to [s, one core], at least --min-steps (default 10)")
    ap.add_argument("--min-steps", type=int, default=4, help="steps a cut scene runs at least "
                    "(default 4)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per run (default 900)")
    ap.add_argument("--python", default=None, help="interpreter (default REPO/.venv/bin/python, "
                    "else this one)")
    ap.add_argument("--plan", action="store_true", help="print each scene's overrides and stop")
    ap.add_argument("--verbose", action="store_true", help="print every difference, allowed or "
                    "not, of every scene (default: at most 12 lines a scene)")
    # debugging: an override on the new side only, to see a difference caught
    ap.add_argument("--new-set", dest="new_overrides", action="append", default=[],
                    help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    python = args.python or (str(REPO / ".venv/bin/python")
                             if (REPO / ".venv/bin/python").exists() else sys.executable)

    if args.keep:
        work = args.keep.resolve()
        if work.exists() and any(work.iterdir()):
            raise SystemExit(f"--keep {work}: the folder exists and is not empty")
        work.mkdir(parents=True, exist_ok=True)
    else:
        work = Path(tempfile.mkdtemp(prefix="jw-same-answers-"))
    t_start = time.perf_counter()
    try:
        return _main(args, python, work)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
        else:
            print(f"kept in {work}")
        print(f"({time.perf_counter() - t_start:.0f} s)", file=sys.stderr)


def _main(args, python: str, work: Path) -> int:
    trees_dir = work / "trees"
    old = make_tree("old", args.old, trees_dir, python)
    new = make_tree("new", args.new, trees_dir, python)
    print(f"old: {args.old} = {old.describe}")
    print(f"new: {args.new} = {new.describe}")
    cache = os.environ.get("WARP_CACHE_PATH", "Warp's default")
    env = old.env()
    print(f"python {python}; Warp kernel cache {cache}; threads OMP/OPENBLAS/MKL "
          f"{env['OMP_NUM_THREADS']}/{env['OPENBLAS_NUM_THREADS']}/{env['MKL_NUM_THREADS']}; "
          f"seed 0; every scene gets --quiet" + (f"; --set {' --set '.join(args.overrides)}"
                                                 " on every scene" if args.overrides else ""))
    if args.new_overrides:
        print(f"DEBUG: the new side only also gets --set {' --set '.join(args.new_overrides)}")
    base_mask = Masker()
    for tree in (old, new):
        base_mask.add(tree.root, "<TREE>")
    base_mask.add(work, "<WORK>")

    found = scene_paths([old, new], args.scenes)
    found = {p: s for p, s in found.items()
             if not any(fnmatch.fnmatch(p, x) for x in args.exclude)}
    if not found:
        print("no scene matched " + " ".join(args.scenes))
        return 1
    on_old = [p for p, sides in found.items() if "old" in sides]
    plan = probe_scenes(old, on_old, args.overrides, python)
    # a scene only on the new side, or one the old commit refuses: its length from the new one
    retry = [p for p in found if not plan.get(p, {}).get("ok")]
    for path, info in probe_scenes(new, retry, args.overrides, python).items():
        if info.get("ok") or path not in plan:
            plan[path] = info

    jobs = []
    for path, sides in found.items():
        length, steps, why = plan_scene(plan.get(path), args)
        info = plan.get(path) or {}
        if not info.get("ok", False) and info.get("error"):
            why = f"refused at planning: {info['error'][:70]}"
        jobs.append(dict(path=path, sides=sides, overrides=list(args.overrides) + length,
                         planned=steps, why=why, info=info))
    if args.plan:
        for j in jobs:
            i = j["info"]
            est = step_cost(i) * j["planned"] if i.get("ok") else 0.0
            print(f"{j['path']:48} {' '.join(j['overrides']) or '-':28} "
                  f"steps {j['planned'] if j['planned'] is not None else '?':>5} "
                  f"(~{est:4.1f} s stepping) {j['why']}")
        return 0

    lock = threading.Lock()
    done = [0]

    def do(job):
        sid = scene_id(job["path"])
        result = dict(job=job)
        if set(job["sides"]) != {"old", "new"}:
            result["missing"] = "old" if "old" not in job["sides"] else "new"
        else:
            runs = {}
            order = (["old", "old2"] if args.repeat_old else ["old"]) + ["new"]
            mask = Masker()
            for side in order:
                mask.add(work / side / sid, "<OUT>")
            mask.extend(base_mask)
            for side in order:
                tree = new if side == "new" else old
                extra = args.new_overrides if side == "new" else []
                runs[side] = run_one(tree, job["path"], job["overrides"] + extra,
                                     work / side / sid, python, args.timeout)
            result["runs"] = runs
            result["mask"] = mask
            result["cmp"] = compare_outputs(runs["old"], runs["new"], mask)
            if args.repeat_old:
                result["repeat"] = compare_outputs(runs["old"], runs["old2"], mask)
        with lock:
            done[0] += 1
            verdict = ("missing on " + result["missing"] if "missing" in result else
                       "identical" if result["cmp"].same else "DIFFERS")
            secs = (" " + "/".join(f"{r['seconds']:.1f}" for r in result["runs"].values()) + " s"
                    if "runs" in result else "")
            print(f"[{done[0]}/{len(jobs)}] {job['path']}: {verdict}{secs}", file=sys.stderr,
                  flush=True)
        return result

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(pool.map(do, jobs))

    rows, details = [], []
    identical = differ = missing = unrepro = 0
    for res in results:
        job = res["job"]
        over = " ".join(job["overrides"]) or "-"
        if job["why"] and job["overrides"]:
            over += f" ({job['why']})"
        if "missing" in res:
            note = f"scene file only on the {'old' if res['missing'] == 'new' else 'new'} side"
            rows.append([job["path"], over, "-", "-", "not compared", "-", "-", note])
            if res["missing"] == "new":
                differ += 1   # a scene that disappeared is a change
            else:
                missing += 1
            continue
        cmp, runs = res["cmp"], res["runs"]
        ra = runs["old"]
        steps = "-"
        h5 = ra["out"] / "run.h5"
        frames = None
        if h5.is_file():
            try:
                with h5py.File(h5, "r") as f:
                    steps = int(f.attrs["steps"]) if "steps" in f.attrs else \
                        (f["steps/time"].shape[0] if "steps/time" in f else "-")
                    frames = f["frames/time"].shape[0] if "frames/time" in f else None
            except OSError:
                pass
        notes = []
        mask = res["mask"]
        if ra["rc"] != 0 and cmp.same:
            word = "refused" if ra["rc"] == 2 else "stopped" if ra["rc"] == 1 else \
                f"exit {ra['rc']}"
            notes.append(f"{word}: same message" + (", same files" if h5.is_file() else "")
                         + f" ({short(mask(last_line(ra['stderr']) or last_line(ra['stdout'])), 70)})")
        if frames is not None and frames < 2:
            notes.append(f"only {frames} frame(s)")
        if cmp.failures:
            notes.append(cmp.failures[0] + (f" (+{len(cmp.failures) - 1} more)"
                                            if len(cmp.failures) > 1 else ""))
        if cmp.allowed:
            notes.append(f"{len(cmp.allowed)} allowed attribute difference(s)")
        repro_ok = True
        if "repeat" in res:
            rep = res["repeat"]
            repro_ok = rep.same
            notes.append("old repeat: " + ("identical" if rep.same else
                                           f"NOT REPRODUCIBLE ({rep.failures[0]})"))
        resid = "-" if cmp.residual is None else f"{cmp.residual:.2g}"
        verdict = "yes" if cmp.same else "NO"
        if cmp.same and not repro_ok:
            verdict = "yes?"
            unrepro += 1
        identical += cmp.same
        differ += not cmp.same
        secs = "/".join(f"{r['seconds']:.0f}" for r in runs.values())
        rows.append([job["path"], over, steps, f"{cmp.counts['h5']}+{cmp.counts['npz']}", verdict, resid, secs,
                     "; ".join(notes) or "-"])
        lines = ([f"  FAIL  {x}" for x in cmp.failures] + [f"  allow {x}" for x in cmp.allowed]
                 + [f"  note  {x}" for x in cmp.remarks])
        if "repeat" in res:
            lines += [f"  old-repeat FAIL {x}" for x in res["repeat"].failures]
        if lines:
            limit = None if args.verbose else 12
            shown = lines[:limit]
            if limit and len(lines) > limit:
                shown.append(f"  ... {len(lines) - limit} more (--verbose; --keep DIR keeps "
                             "the files)")
            details.append(f"{job['path']}:\n" + "\n".join(shown))

    print()
    print(table(rows, ["scene", "overrides", "steps", "h5+npz", "identical?", "resid rel",
                       "s " + "/".join(["old", "old2", "new"] if args.repeat_old
                                       else ["old", "new"]), "note"]))
    if details:
        print("\ndifferences (FAIL: fails the scene; allow: allowed to differ, for a human to "
              "judge; note: not compared or equal):")
        print("\n".join(details))
    worst = [r["cmp"].residual for r in results if "cmp" in r and r["cmp"].residual is not None]
    if worst:
        print(f"\nlargest relative difference of solver_residual over all scenes: "
              f"{max(worst):.3g} (allowed {RESIDUAL_REL:g})")
    extra = ""
    if missing:
        extra += f", {missing} only on the new side (not compared)"
    if args.repeat_old:
        extra += f", {unrepro} not reproducible at the old commit"
    total = identical + differ
    print(f"{total} scenes: {identical} identical, {differ} differ{extra}")
    return 1 if differ or unrepro else 0


if __name__ == "__main__":
    sys.exit(main())

"""Scenes: TOML files read with tomllib into frozen dataclasses, checked before any work is done.

Every key has a type, a default and an allowed range or set of names (the ``check`` of its
field). An unknown key, a wrong type or an out-of-range value raises :class:`SceneError`, whose
message names the key, the value and what is allowed; the CLI turns it into exit status 2.
"""

import dataclasses
import json
import math
import re
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class SceneError(ValueError):
    """A scene that cannot be run; the message says which key and what is allowed."""


def _key(default, doc, *, lo=None, hi=None, lo_open=False, choices=None, empty=False):
    """A scene key: default, one-line doc, allowed range [lo, hi] ((lo, hi] if lo_open) or names;
    ``empty``: a list key that may be empty."""
    return field(default=default, metadata=dict(doc=doc, lo=lo, hi=hi, lo_open=lo_open,
                                                choices=choices, empty=empty))


@dataclass(frozen=True)
class Domain:
    size: tuple[float, float] = _key((1.0, 1.0), "box size [m]", lo=0.0, lo_open=True)
    origin: tuple[float, float] = _key((0.0, 0.0), "lower-left corner of the box [m]")
    resolution: tuple[int, int] = _key((50, 50), "nodes along x and y", lo=4, hi=4096)
    periodic: tuple[bool, bool] = _key((False, False), "periodic along x, along y")
    left_velocity: tuple[float, float] = _key((0.0, 0.0), "velocity of the left wall [m/s]")
    right_velocity: tuple[float, float] = _key((0.0, 0.0), "velocity of the right wall [m/s]")
    bottom_velocity: tuple[float, float] = _key((0.0, 0.0), "velocity of the bottom wall [m/s]")
    top_velocity: tuple[float, float] = _key((0.0, 0.0), "velocity of the top wall [m/s]")

    def wall_velocities(self) -> dict:
        """Side name ("left", "right", "bottom", "top") -> that wall's velocity (ux, uy) [m/s]."""
        return {s: getattr(self, f"{s}_velocity") for s in ("left", "right", "bottom", "top")}


@dataclass(frozen=True)
class Fluid:
    density: float = _key(1000.0, "density rho [kg/m^3]", lo=0.0, lo_open=True)
    viscosity: float = _key(1.0e-6, "kinematic viscosity nu [m^2/s]", lo=0.0)
    body_force: tuple[float, float] = _key((0.0, 0.0), "body force per unit mass [m/s^2]")


@dataclass(frozen=True)
class Initial:
    velocity: str = _key("rest", "initial velocity field: rest, taylor_green, or uniform "
                         "(amplitude along x)", choices=("rest", "taylor_green", "uniform"))
    amplitude: float = _key(1.0, "velocity amplitude of the initial field [m/s]", lo=0.0)


@dataclass(frozen=True)
class Method:
    remap: str = _key("mls2", "Eulerian remap: mls2 (quadratic moving least squares) or "
                      "shepard (the paper's)", choices=("mls2", "shepard"))
    laplacian_lambda: str = _key("lattice", "lambda of eq. 5: lattice (sum w r^2 / sum w) or "
                                 "continuum (the paper's 31/140 r_e^2)",
                                 choices=("lattice", "continuum"))
    effective_radius: float = _key(2.1, "base effective radius r_e [node spacings]",
                                   lo=1.2, hi=5.0)
    remap_radius: float = _key(2.1, "radius of the remap weights [node spacings]", lo=1.2, hi=5.0)
    max_radius_ratio: float = _key(1.5, "largest r_e over the base r_e when a node has few "
                                   "neighbours", lo=1.0, hi=3.0)
    wall_interpolation: str = _key("shepard", "how the wall elements carry the node pressure "
                                   "that pushes a body: shepard (normalised eq. 2 weights over "
                                   "the water nodes that see the element, the adjoint of its "
                                   "flux's) or linear (moving least squares, exact for linear "
                                   "fields; the flux keeps Shepard's)",
                                   choices=("shepard", "linear"))
    body_wall: str = _key("no_slip", "a body's wall in the remap: no_slip (its wall elements are "
                          "samples of the wall's velocity) or slip (no samples: only the normal "
                          "velocity is held, by the pressure's wall flux)",
                          choices=("no_slip", "slip"))
    inactive_band: float = _key(0.3, "nodes closer than this to a body's contour are inactive, "
                                "like the nodes under it [node spacings] (MPS operators are "
                                "singular for close pairs)", lo=0.0, hi=1.0, lo_open=True)


@dataclass(frozen=True)
class Solver:
    name: str = _key("umfpack", "pressure solver backend", choices=("umfpack",))


@dataclass(frozen=True)
class Time:
    end: float = _key(1.0, "simulated time [s]", lo=0.0, lo_open=True)
    dt: float = _key(0.0, "fixed time step [s]; 0 chooses it from cfl and viscous_number", lo=0.0)
    cfl: float = _key(0.5, "CFL number for the automatic time step", lo=0.0, hi=1.0, lo_open=True)
    viscous_number: float = _key(0.2, "nu dt / h^2 for the automatic time step (the explicit "
                                 "viscous term is stable to about 0.45 with the lattice lambda, "
                                 "0.34 with the continuum one)", lo=0.0, hi=0.3, lo_open=True)
    max_cfl: float = _key(1.0, "a step whose CFL number exceeds this stops the run", lo=0.0,
                          lo_open=True)
    velocity_scale: float = _key(0.0, "velocity for the automatic time step [m/s]; 0 takes the "
                                 "largest of the initial field, the walls and the Poiseuille "
                                 "centre velocity", lo=0.0)


@dataclass(frozen=True)
class Output:
    frame_interval: float = _key(0.1, "simulated time between frames written [s]", lo=0.0,
                                 lo_open=True)


@dataclass(frozen=True)
class Validation:
    reference: str = _key("none", "reference solution for reports and tests",
                          choices=("none", "still_water", "taylor_green", "poiseuille", "ghia"))


@dataclass(frozen=True)
class Bell:
    kinematics: str = _key("thin_plate", "the stroke: thin_plate (the rest contour of diameter, "
                           "height and thickness moved by the thin-plate map of the control "
                           "points, the paper's) or file (contours replayed from "
                           "bell.kinematics_file)", choices=("thin_plate", "file"))
    kinematics_file: str = _key("", "with bell.kinematics = file: an NPZ or CSV file of the "
                                "contour at phases of the cycle (README, \"Replayed "
                                "kinematics\"); relative to the scene file's folder")
    diameter: float = _key(0.10, "exumbrella diameter across the margin [m]", lo=0.0, lo_open=True)
    height: float = _key(0.03, "exumbrella height, margin to apex [m]", lo=0.0, lo_open=True)
    thickness: float = _key(0.008, "bell thickness, exumbrella to subumbrella [m]", lo=0.0,
                            lo_open=True)
    nodes: int = _key(40, "nodes of the closed contour", lo=8, hi=4096)
    position: tuple[float, float] = _key((0.1, 0.06), "margin centre in the box at rest [m]")
    t_cont: float = _key(0.39, "contraction time [s]", lo=0.0, lo_open=True)
    t_exp: float = _key(0.61, "expansion time [s]", lo=0.0, lo_open=True)
    rest_controls: tuple[tuple[float, float], ...] = _key(
        ((0.05, 0.0), (-0.05, 0.0)), "control points q_i at rest, in the bell frame (margin "
        "centre at the origin) [m]")
    contracted_controls: tuple[tuple[float, float], ...] = _key(
        ((0.035, 0.012), (-0.035, 0.012)), "the same points d_i at full contraction [m]")
    steps_per_cycle: int = _key(40, "time steps per contraction-expansion cycle (the paper's "
                                "sub-steps); more are taken when the wall would move more than "
                                "time.cfl spacings in one, or viscosity needs it", lo=2, hi=100000)
    auto_substeps: bool = _key(True, "cut each step into sub-steps when the wall would move "
                               "more than time.cfl spacings in one (false: one step each, as "
                               "the paper)")
    follow: bool = _key(True, "the node grid follows the bell by whole rows, so it can swim "
                        "farther than the box")
    drive: str = _key("implicit", "what moves the bell: implicit (the pressure solved implicitly "
                      "in the bell's velocity, with the added mass) or paper (eqs. 10-12, "
                      "explicit)", choices=("implicit", "paper"))
    sound_speed: float = _key(1.0, "c of eq. 12's artificial viscosity [m/s]", lo=0.0)
    pressure_force: str = _key("wall", "the pressure force of the implicit drive: wall (the "
                               "pressure interpolated to the wall elements, -P n ds) or "
                               "reaction (minus the momentum the projection gives the water "
                               "through the body's cut pairs: Newton's third law, exactly)",
                               choices=("wall", "reaction"))
    wall_tangential: str = _key("discard", "the tangential velocity of the wall samples that "
                                "carry no-slip into the remap: discard (the paper's: only the "
                                "normal deformation velocity, the re-inserted nodes' sliding "
                                "dropped) or material (the tangential velocity of the bell's "
                                "material points under the thin-plate map)",
                                choices=("discard", "material"))


@dataclass(frozen=True)
class Fitness:
    w_v: float = _key(0.4, "weight of the distance swum D [1/m] in eq. 13")
    w_b: float = _key(0.3, "weight of the bending energy E^b (dimensionless) in eq. 13")
    w_e: float = _key(0.3, "weight of the energy lost to the water E^l [m/J] in eq. 13")
    normalise: str = _key("initial", "how `jellywarp evolve` scales eq. 13's terms: initial (each "
                          "divided by the initial creature's, so the weights choose a mode of "
                          "movement) or none (SI units); `run` reports eq. 13 in SI units",
                          choices=("initial", "none"))


@dataclass(frozen=True)
class Evolve:
    controls: tuple[int, ...] = _key((), "indices into bell.contracted_controls of the free "
                                     "control points (with evolve.mirror, a point's mirror image "
                                     "moves with it); [] (the default): all of them", lo=0,
                                     empty=True)
    mirror: bool = _key(True, "a mirror-symmetric pair of control points (about x = 0) is one "
                        "gene, so the bell stays symmetric")
    timing: str = _key("t_cont", "which times evolve: t_cont (t_exp held), period (t_cont, the "
                       "period held), both (t_cont and t_exp), none",
                       choices=("t_cont", "period", "both", "none"))
    control_range: float = _key(0.01, "half-width of the box around the initial contracted "
                                "control points that their genes may take [m]", lo=0.0,
                                lo_open=True)
    t_cont_range: tuple[float, float] = _key((0.2, 0.6), "range of t_cont [s]", lo=0.0,
                                             lo_open=True)
    t_exp_range: tuple[float, float] = _key((0.3, 1.0), "range of t_exp [s]", lo=0.0,
                                            lo_open=True)
    distortion: float = _key(0.3, "the initial population: the initial creature with each gene "
                             "moved by up to this fraction of its range, at random", lo=0.0,
                             hi=1.0, lo_open=True)
    optimizer: str = _key("ga", "ga (the paper's genetic algorithm with simulated-annealing "
                          "selection) or cmaes", choices=("ga", "cmaes"))
    population: int = _key(10, "creatures per generation", lo=2, hi=4096)
    generations: int = _key(30, "most generations", lo=1, hi=100000)
    cycles: int = _key(2, "swimming cycles each creature is scored on, from rest", lo=1,
                       hi=10000)
    tolerance: float = _key(0.1, "stop when the population's fitness lies within this fraction: "
                            "best - worst <= tolerance x abs(best) (the paper's 10%)", lo=0.0)
    crossover: float = _key(0.9, "ga: probability that a pair of parents crosses over (uniform, "
                            "gene by gene)", lo=0.0, hi=1.0)
    mutation: float = _key(0.1, "ga: standard deviation of a gene's Gaussian mutation, as a "
                           "fraction of its range", lo=0.0, hi=1.0)
    temperature: float = _key(1.0, "ga: initial temperature of the Boltzmann trials, in units "
                              "of the initial population's fitness standard deviation", lo=0.0)
    cooling: float = _key(0.85, "ga: the temperature is multiplied by this every generation",
                          lo=0.0, hi=1.0, lo_open=True)
    sigma: float = _key(0.3, "cmaes: initial step size, as a fraction of the genes' ranges",
                        lo=0.0, hi=1.0, lo_open=True)


@dataclass(frozen=True)
class Render:
    width: int = _key(640, "image width [pixels]", lo=8, hi=16384)
    height: int = _key(360, "image height [pixels]", lo=8, hi=16384)
    spp: int = _key(4, "samples per pixel (jittered, for anti-aliasing)", lo=1, hi=4096)
    max_depth: int = _key(6, "most interfaces a camera ray passes through", lo=1, hi=64)
    segments: int = _key(64, "angles of the revolved mesh", lo=3, hi=4096)
    fov: float = _key(40.0, "vertical field of view [degrees]", lo=1.0, hi=170.0)
    camera_distance: float = _key(0.18, "camera distance from the bell's centre [m]", lo=0.0,
                                  lo_open=True)
    camera_elevation: float = _key(15.0, "camera height angle above the bell [degrees]",
                                   lo=-89.0, hi=89.0)
    camera_azimuth: float = _key(0.0, "camera angle about the bell's axis [degrees]")
    follow: bool = _key(True, "the camera follows the bell's centre (false: its first place)")
    ior_water: float = _key(1.33, "index of refraction of the water", lo=1.0, hi=4.0)
    ior_bell: float = _key(1.45, "index of refraction of the bell", lo=1.0, hi=4.0)
    absorption: tuple[float, float, float] = _key((40.0, 15.0, 8.0), "Beer-Lambert absorption "
                                                  "of the bell, red, green, blue [1/m]", lo=0.0)
    top_color: tuple[float, float, float] = _key((0.30, 0.55, 0.75), "background above (linear "
                                                 "RGB)", lo=0.0)
    bottom_color: tuple[float, float, float] = _key((0.01, 0.04, 0.10), "background below "
                                                    "(linear RGB)", lo=0.0)
    sun_direction: tuple[float, float, float] = _key((0.3, 1.0, 0.2), "direction toward the sun")
    sun_color: tuple[float, float, float] = _key((1.5, 1.4, 1.2), "sun radiance (linear RGB; 0 "
                                                 "for none)", lo=0.0)
    perturbation: float = _key(0.0, "relative size of the seeded random bumps of the bell "
                               "(the paper's; 0 = off)", lo=0.0, hi=0.5)
    seed: int = _key(0, "seed of the perturbations and tentacles", lo=0)
    veins: int = _key(0, "radial canals drawn in the bell (0 = none)", lo=0, hi=64)
    vein_strength: float = _key(3.0, "extra absorption on a canal, relative", lo=0.0)
    tentacles: int = _key(0, "tentacles hanging from the margin, following the flow (0 = none)",
                          lo=0, hi=256)
    tentacle_length: float = _key(0.06, "tentacle length [m]", lo=0.0, lo_open=True)
    tentacle_radius: float = _key(0.0008, "tentacle radius [m]", lo=0.0, lo_open=True)
    fps: float = _key(20.0, "frames per second of the video", lo=0.1, hi=240.0)


@dataclass(frozen=True)
class Scene:
    name: str = _key("scene", "a name for the run")
    domain: Domain = field(default_factory=Domain)
    fluid: Fluid = field(default_factory=Fluid)
    initial: Initial = field(default_factory=Initial)
    method: Method = field(default_factory=Method)
    solver: Solver = field(default_factory=Solver)
    time: Time = field(default_factory=Time)
    output: Output = field(default_factory=Output)
    validation: Validation = field(default_factory=Validation)
    fitness: Fitness = field(default_factory=Fitness)
    bell: Bell | None = field(default=None, metadata=dict(
        doc="the jellyfish; a scene without [bell] is fluid only"))
    render: Render | None = field(default=None, metadata=dict(
        doc="how `jellywarp render` draws the run; absent: these defaults"))
    evolve: Evolve | None = field(default=None, metadata=dict(
        doc="how `jellywarp evolve` evolves the bell's stroke; absent: these defaults"))


def _check_value(name: str, value, typ, meta):
    """Convert and check one value against its annotated type and allowed range."""
    origin = typing.get_origin(typ)
    if origin is tuple and typing.get_args(typ)[-1] is Ellipsis:
        item = typing.get_args(typ)[0]
        if not isinstance(value, (list, tuple)) or not (value or meta.get("empty")):
            raise SceneError(f"{name} = {_show(value)}: expected a non-empty list")
        return tuple(_check_value(f"{name}[{k}]", v, item, meta) for k, v in enumerate(value))
    if origin is tuple:
        args = typing.get_args(typ)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise SceneError(f"{name} = {_show(value)}: expected a list of {len(args)} "
                             f"{args[0].__name__} values")
        return tuple(_check_value(f"{name}[{k}]", v, a, meta) for k, (v, a) in
                     enumerate(zip(value, args)))
    if typ is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{name} = {_show(value)}: expected true or false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise SceneError(f"{name} = {_show(value)}: expected a string")
        if meta.get("choices") and value not in meta["choices"]:
            raise SceneError(f"{name} = {_show(value)}: allowed values are "
                             + ", ".join(meta["choices"]))
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            typ is int and not isinstance(value, int)):
        expected = "an integer" if typ is int else "a number"
        raise SceneError(f"{name} = {_show(value)}: expected {expected}")
    value = typ(value)
    if typ is float and not math.isfinite(value):
        raise SceneError(f"{name} = {_show(value)}: expected a finite number")
    lo, hi, lo_open = meta.get("lo"), meta.get("hi"), meta.get("lo_open")
    if (lo is not None and (value < lo or (lo_open and value == lo))) or (
            hi is not None and value > hi):
        low = "" if lo is None else f"{'>' if lo_open else '>='} {lo}"
        high = "" if hi is None else f"<= {hi}"
        raise SceneError(f"{name} = {_show(value)}: allowed range is "
                         + " and ".join(s for s in (low, high) if s))
    return value


def _show(value) -> str:
    return json.dumps(value) if isinstance(value, (str, bool)) else repr(value)


def _section_type(typ):
    """``Bell | None`` -> Bell; any other annotation unchanged."""
    args = [a for a in typing.get_args(typ) if a is not type(None)]
    if len(args) == 1 and dataclasses.is_dataclass(args[0]):
        return args[0]
    return typ


def _build(cls, data: dict, prefix: str):
    if not isinstance(data, dict):
        raise SceneError(f"[{prefix}] must be a table, got {_show(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"[{prefix}]" if prefix else "the top level"
        raise SceneError(f"unknown key {prefix + '.' if prefix else ''}{unknown[0]} in {where}; "
                         f"allowed keys: {', '.join(fields)}")
    kwargs = {}
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else key
        typ = _section_type(hints[key])
        if dataclasses.is_dataclass(typ):
            kwargs[key] = _build(typ, value, name)
        else:
            kwargs[key] = _check_value(name, value, typ, fields[key].metadata)
    return cls(**kwargs)


def parse_override(text: str) -> tuple[list[str], object]:
    """``section.key=value`` -> (["section", "key"], value); value is TOML, else a bare string."""
    if "=" not in text:
        raise SceneError(f"--set {text}: expected section.key=value")
    path, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return path.strip().split("."), value


def load_scene(path, overrides: typing.Sequence[str] = ()) -> Scene:
    """Read, override and check a scene file."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"scene file {path} not found")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{path}: not valid TOML ({err})") from None
    bell = data.get("bell")
    if isinstance(bell, dict) and isinstance(bell.get("kinematics_file"), str) \
            and bell["kinematics_file"]:   # the scene's own file names it from its folder
        bell["kinematics_file"] = str((path.parent / bell["kinematics_file"]).resolve())
    for text in overrides:
        keys, value = parse_override(text)
        table = data
        for k in keys[:-1]:
            table = table.setdefault(k, {})
            if not isinstance(table, dict):
                raise SceneError(f"--set {text}: {k} is not a section")
        table[keys[-1]] = value
    return check_scene(data)


def with_values(scene: Scene, values: dict) -> Scene:
    """A copy of ``scene`` with each ``section.key`` of ``values`` set, checked again."""
    data = tomllib.loads(scene_to_toml(scene))
    for key, value in values.items():
        *sections, name = key.split(".")
        table = data
        for section in sections:
            table = table.setdefault(section, {})
        table[name] = value
    return check_scene(data)


def with_value(scene: Scene, key: str, value) -> Scene:
    """A copy of ``scene`` with ``section.key`` set to ``value``, checked again."""
    return with_values(scene, {key: value})


def check_scene(data: dict) -> Scene:
    """Build a Scene from a dict, then check what needs several keys at once."""
    scene = _build(Scene, data, "")
    d = scene.domain
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", scene.name) or scene.name.startswith("."):
        raise SceneError(f"name = {_show(scene.name)}: use letters, digits, '_', '-' and '.' "
                         "(it names the output folder)")
    if scene.initial.velocity == "taylor_green" and not all(d.periodic):
        raise SceneError('initial.velocity = "taylor_green" needs domain.periodic = [true, true]')
    if scene.initial.velocity == "uniform" and not d.periodic[0]:
        raise SceneError('initial.velocity = "uniform" needs domain.periodic = [true, ...]')
    hx, hy = (d.size[a] / d.resolution[a] for a in range(2))
    if abs(hx - hy) > 1e-9 * max(hx, hy):
        raise SceneError(f"domain.size = {list(d.size)} with domain.resolution = "
                         f"{list(d.resolution)} gives cells of {hx:.4g} x {hy:.4g} m: the MPS "
                         "operators need square cells (size[0] / resolution[0] = size[1] / "
                         "resolution[1])")
    layers = ghost_layers(scene.method)
    for axis, sides in ((0, ("left", "right")), (1, ("bottom", "top"))):
        for s in sides:
            v = getattr(d, f"{s}_velocity")
            if any(v) and d.periodic[axis]:
                raise SceneError(f"domain.{s}_velocity is set but that side is periodic")
            if v[axis] != 0.0:
                raise SceneError(f"domain.{s}_velocity = {list(v)}: a wall may move only along "
                                 "itself")
        if not d.periodic[axis] and d.resolution[axis] < layers:
            raise SceneError(f"domain.resolution[{axis}] = {d.resolution[axis]}: a walled axis "
                             f"needs at least {layers} nodes with these method radii (the ghost "
                             "layers mirror that many)")
        if scene.fluid.body_force[axis] != 0.0 and not d.periodic[axis]:
            name = "xy"[axis]
            raise SceneError(f"fluid.body_force = {list(scene.fluid.body_force)}: a force along "
                             f"{name} needs domain.periodic along {name} (walls normal to a body "
                             "force would need a hydrostatic pressure condition, not modelled; "
                             "in a closed box it only adds a hydrostatic pressure)")
    if scene.bell is not None:
        _check_bell(scene)
    else:
        time_step(scene)
    if scene.evolve is not None:
        _check_evolve(scene)
    _check_reference(scene)
    return scene


def stored_scene(tree: dict) -> Scene:
    """A scene read back from a run's file, to draw or render it: checked as a scene file but
    for its validation reference (what the run compared against, which reading does not need
    and an older file may name in a way this version refuses)."""
    tree = dict(tree, validation=dict(tree.get("validation", {}), reference="none"))
    return check_scene(tree)


def _check_reference(scene: Scene) -> None:
    """What a run will compare against must fit the scene: checked before any work."""
    kind, d = scene.validation.reference, scene.domain
    if kind == "ghia":
        from jellywarp.reference import GHIA_U, cavity_reynolds
        moving = [s for s, v in d.wall_velocities().items() if s != "top" and any(v)]
        if any(d.periodic) or moving or d.top_velocity[0] == 0.0 or d.size[0] != d.size[1] \
                or scene.fluid.viscosity == 0.0:
            raise SceneError("validation.reference = ghia compares with the lid-driven cavity "
                             "of Ghia et al.: a square box, walls all round, the top one moving "
                             "along x (domain.top_velocity), the others at rest, a viscous "
                             "fluid")
        re = cavity_reynolds(scene)
        if re not in GHIA_U:
            raise SceneError(f"validation.reference = ghia: Ghia et al. tabulate Re = "
                             f"{', '.join(map(str, GHIA_U))}, and this scene's Re = U L / nu "
                             f"(domain.top_velocity, domain.size, fluid.viscosity) is {re}; set "
                             "validation.reference = \"none\" or a tabulated Re")
    elif kind == "poiseuille":
        axis = [a for a in range(2) if d.periodic[a]]
        if len(axis) != 1 or scene.fluid.body_force[axis[0]] == 0.0 \
                or scene.fluid.viscosity == 0.0 or any(map(any, d.wall_velocities().values())):
            raise SceneError("validation.reference = poiseuille compares with body-force-driven "
                             "channel flow: exactly one periodic axis (domain.periodic), a body "
                             "force along it (fluid.body_force), walls at rest "
                             "(domain.*_velocity) and a viscous fluid (fluid.viscosity)")
    elif kind == "taylor_green" and (scene.initial.velocity != "taylor_green"
                                     or scene.initial.amplitude == 0.0 or not all(d.periodic)
                                     or any(scene.fluid.body_force)):
        raise SceneError("validation.reference = taylor_green compares with the decaying "
                         "Taylor-Green vortex: set initial.velocity = \"taylor_green\" and "
                         "initial.amplitude > 0, in a box periodic both ways (domain.periodic) "
                         "without a body force (fluid.body_force)")


def _check_bell(scene: Scene) -> None:
    """The bell can exist, its control points pair up, and it fits the box with room to move."""
    from jellywarp.bell import BellError, BellKinematics, BellShape, rest_contour, self_intersects
    b = scene.bell
    if b.kinematics == "file":
        _check_replay(scene)
        return
    if b.kinematics_file:
        raise SceneError(f"bell.kinematics_file = {_show(b.kinematics_file)} is set but "
                         f"bell.kinematics = {_show(b.kinematics)}: set bell.kinematics = "
                         "\"file\" to replay it")
    if len(b.rest_controls) != len(b.contracted_controls):
        raise SceneError(f"bell.rest_controls has {len(b.rest_controls)} points and "
                         f"bell.contracted_controls {len(b.contracted_controls)}: they must pair up")
    try:
        contour = rest_contour(BellShape(b.diameter, b.height, b.thickness, b.nodes))
    except BellError as err:
        raise SceneError(str(err)) from None
    _check_fits(scene, np.vstack([contour, b.contracted_controls]))
    try:
        kinematics = BellKinematics(b)
    except ValueError as err:
        raise SceneError(f"bell.rest_controls / bell.contracted_controls: {err}") from None
    for s in np.linspace(0.0, 1.0, 21):
        if self_intersects(kinematics.contour_at_phase(s)):
            raise SceneError(f"bell.contracted_controls = {[list(c) for c in b.contracted_controls]}"
                             f": the stroke folds the contour on itself (at {s:.2f} of the full "
                             "contraction); move the contracted points less far")


def _check_replay(scene: Scene) -> None:
    """A replayed stroke's file can be read and replayed, and its body fits the box."""
    from jellywarp.replay import KinematicsFileError, ReplayKinematics
    b = scene.bell
    if not b.kinematics_file:
        raise SceneError('bell.kinematics = "file" needs bell.kinematics_file (an NPZ or CSV '
                         "file of contours)")
    if b.wall_tangential == "material":
        raise SceneError('bell.wall_tangential = "material" needs the thin-plate map to say '
                         'where the material points go; a replayed stroke (bell.kinematics = '
                         '"file") has none: use "discard"')
    try:
        kinematics = ReplayKinematics(b)
    except KinematicsFileError as err:
        raise SceneError(str(err)) from None
    _check_fits(scene, np.vstack([kinematics.contour_at_phase(p)
                                  for p in np.linspace(0.0, 1.0, 21)]))


def _check_fits(scene: Scene, points: np.ndarray) -> None:
    """The body's points (n, 2) in its frame, placed at bell.position, fit inside the box with
    the ghost layers to spare."""
    b, d = scene.bell, scene.domain
    points = points + b.position
    h = d.size[0] / d.resolution[0]
    room = ghost_layers(scene.method) * h
    lo, hi = np.array(d.origin) + room, np.array(d.origin) + np.array(d.size) - room
    if np.any(points.min(axis=0) < lo) or np.any(points.max(axis=0) > hi):
        raise SceneError(f"bell.position = {list(b.position)}: the bell (x {points[:, 0].min():.4g}"
                         f" to {points[:, 0].max():.4g}, y {points[:, 1].min():.4g} to "
                         f"{points[:, 1].max():.4g} m) does not fit the box with {room:.3g} m to "
                         "spare on each side")


def _check_evolve(scene: Scene) -> None:
    """[evolve] needs a bell, valid control indices and ranges."""
    e = scene.evolve
    if scene.bell is None:
        raise SceneError("[evolve] evolves a bell's stroke: the scene needs a [bell] section")
    if scene.bell.kinematics == "file":
        raise SceneError('[evolve] evolves the thin-plate stroke\'s control points: a replayed '
                         'stroke (bell.kinematics = "file") has none to evolve')
    n = len(scene.bell.contracted_controls)
    for k in e.controls:
        if k >= n:
            raise SceneError(f"evolve.controls = {list(e.controls)}: index {k} is past the "
                             f"{n} points of bell.contracted_controls")
    for name in ("t_cont_range", "t_exp_range"):
        lo, hi = getattr(e, name)
        if not lo < hi:
            raise SceneError(f"evolve.{name} = {[lo, hi]}: the lower end must be below the upper")
    free = {"t_cont": ("t_cont",), "period": ("t_cont",), "both": ("t_cont", "t_exp"),
            "none": ()}[e.timing]
    for name in free:
        value, (lo, hi) = getattr(scene.bell, name), getattr(e, f"{name}_range")
        if not lo <= value <= hi:
            raise SceneError(f"bell.{name} = {value} lies outside evolve.{name}_range = "
                             f"{[lo, hi]}: the initial creature must be within its bounds")
    if e.timing == "period":
        period = scene.bell.t_cont + scene.bell.t_exp
        if not period - e.t_cont_range[1] > 0:
            raise SceneError(f"evolve.t_cont_range = {list(e.t_cont_range)} with the period "
                             f"{period} held: t_exp = period - t_cont must stay positive")


def ghost_layers(method: Method) -> int:
    """Rings of ghost points around the box: the widest radius in spacings, plus one."""
    return int(math.ceil(max(method.effective_radius * method.max_radius_ratio,
                             method.remap_radius) - 1e-9)) + 1


def velocity_scale(scene: Scene) -> float:
    """A velocity for the automatic time step [m/s]."""
    if scene.time.velocity_scale > 0:
        return scene.time.velocity_scale
    d, f = scene.domain, scene.fluid
    u = 0.0
    if scene.initial.velocity == "taylor_green":
        u = scene.initial.amplitude * max(1.0, d.size[1] / d.size[0])
    elif scene.initial.velocity == "uniform":
        u = scene.initial.amplitude
    for v in d.wall_velocities().values():
        u = max(u, math.hypot(*v))
    force = math.hypot(*f.body_force)
    walled = [d.size[a] for a in range(2) if not d.periodic[a]]
    if force > 0 and f.viscosity > 0 and walled:
        u = max(u, force * min(walled) ** 2 / (8.0 * f.viscosity))
    return u


def time_step(scene: Scene) -> float:
    """Time step [s]: time.dt, or min(cfl h / U, viscous_number h^2 / nu) with U from
    :func:`velocity_scale`."""
    if scene.time.dt > 0:
        return scene.time.dt
    h = scene.domain.size[0] / scene.domain.resolution[0]
    limits = []
    u = velocity_scale(scene)
    if u > 0:
        limits.append(scene.time.cfl * h / u)
    if scene.fluid.viscosity > 0:
        limits.append(scene.time.viscous_number * h * h / scene.fluid.viscosity)
    if not limits:
        raise SceneError("time.dt = 0.0: no velocity scale and no viscosity to choose a time "
                         "step from; set time.dt or time.velocity_scale")
    return min(limits)


def scene_to_toml(scene: Scene) -> str:
    """The resolved scene as TOML text (every key, defaults included); loads back equal."""
    lines = [f"name = {_toml_value(scene.name)}"]
    for f in dataclasses.fields(scene):
        value = getattr(scene, f.name)
        if not dataclasses.is_dataclass(value):
            continue
        lines.append(f"\n[{f.name}]")
        for sub in dataclasses.fields(value):
            lines.append(f"{sub.name} = {_toml_value(getattr(value, sub.name))}")
    return "\n".join(lines) + "\n"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def describe_keys() -> str:
    """Markdown table of every scene key, its default and its meaning (for the README)."""
    rows = ["| key | default | meaning |", "| --- | --- | --- |"]
    hints = typing.get_type_hints(Scene)
    for f in dataclasses.fields(Scene):
        section = _section_type(hints[f.name])
        if not dataclasses.is_dataclass(section):
            rows.append(f"| `{f.name}` | `{_toml_value(f.default)}` | {f.metadata['doc']} |")
            continue
        if f.default is None:
            rows.append(f"| `[{f.name}]` | absent | {f.metadata['doc']} |")
        for sub in dataclasses.fields(section):
            rows.append(f"| `{f.name}.{sub.name}` | `{_toml_value(sub.default)}` | "
                        f"{sub.metadata['doc']} |")
    return "\n".join(rows)

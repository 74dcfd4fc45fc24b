"""What a scene's keys must be, alone and together: each value against its type and range
(``check_value``), and the checks of several keys at once that ``check_scene`` runs: the validation
reference, the bell (thin-plate or replayed) and its room in the box, the evolution's genes
(docs/design.md).
"""

import json
import math
import typing

import numpy as np

from jellywarp.bell import BellError, BellKinematics, BellShape, rest_contour, self_intersects
from jellywarp.errors import SceneError
from jellywarp.numerics import ghost_layers, node_spacing
from jellywarp.reference import GHIA_U, cavity_reynolds
from jellywarp.replay import KinematicsFileError, ReplayKinematics
from jellywarp.rigid import contour_of, path_range, read_table
from jellywarp.scene.schema import Scene


def show_value(value) -> str:
    """A value as a SceneError's message shows it (strings and booleans as TOML does)."""
    return json.dumps(value) if isinstance(value, (str, bool)) else repr(value)


def check_value(name: str, value, typ, meta):
    """Convert and check one value against its annotated type and allowed range."""
    origin = typing.get_origin(typ)
    if origin is tuple and typing.get_args(typ)[-1] is Ellipsis:
        item = typing.get_args(typ)[0]
        if not isinstance(value, (list, tuple)) or not (value or meta.get("empty")):
            raise SceneError(f"{name} = {show_value(value)}: expected a non-empty list")
        return tuple(check_value(f"{name}[{k}]", v, item, meta) for k, v in enumerate(value))
    if origin is tuple:
        args = typing.get_args(typ)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise SceneError(f"{name} = {show_value(value)}: expected a list of {len(args)} "
                             f"{args[0].__name__} values")
        return tuple(check_value(f"{name}[{k}]", v, a, meta) for k, (v, a) in
                     enumerate(zip(value, args)))
    if typ is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{name} = {show_value(value)}: expected true or false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise SceneError(f"{name} = {show_value(value)}: expected a string")
        if meta.get("choices") and value not in meta["choices"]:
            raise SceneError(f"{name} = {show_value(value)}: allowed values are "
                             + ", ".join(meta["choices"]))
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            typ is int and not isinstance(value, int)):
        expected = "an integer" if typ is int else "a number"
        raise SceneError(f"{name} = {show_value(value)}: expected {expected}")
    value = typ(value)
    if typ is float and not math.isfinite(value):
        raise SceneError(f"{name} = {show_value(value)}: expected a finite number")
    lo, hi, lo_open = meta.get("lo"), meta.get("hi"), meta.get("lo_open")
    if (lo is not None and (value < lo or (lo_open and value == lo))) or (
            hi is not None and value > hi):
        low = "" if lo is None else f"{'>' if lo_open else '>='} {lo}"
        high = "" if hi is None else f"<= {hi}"
        raise SceneError(f"{name} = {show_value(value)}: allowed range is "
                         + " and ".join(s for s in (low, high) if s))
    return value


def check_reference(scene: Scene) -> None:
    """What a run will compare against must fit the scene: checked before any work."""
    kind, d = scene.validation.reference, scene.domain
    if kind == "ghia":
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


def check_solver(scene: Scene) -> None:
    """A far field factored once needs a body and a grid that follows it."""
    if scene.solver.name == "umfpack_schur" and (scene.bell is None or not scene.bell.follow):
        raise SceneError("solver.name = \"umfpack_schur\" factors the part of eq. 9 that the "
                         "bell never reaches once per run: it needs a [bell] with bell.follow = "
                         "true (else the band around the body moves); use solver.name = "
                         "\"umfpack\"")


def check_bell(scene: Scene) -> None:
    """The bell can exist, its control points pair up, and it fits the box with room to move."""
    b = scene.bell
    check_coupling(scene)
    if scene.method.coupling == "penalization":
        raise SceneError("method.coupling = \"penalization\" holds rigid bodies only, and the "
                         "[bell] deforms: use method.coupling = \"cut\"")
    if scene.method.wall_viscosity != "remap" and b.drive == "paper":
        raise SceneError(f"method.wall_viscosity = \"{scene.method.wall_viscosity}\" with "
                         "bell.drive = \"paper\": the eqs. 10-12 force drives the bell with "
                         "its own viscous term, so the pairs' force would act on the water "
                         "alone; use bell.drive = \"implicit\"")
    if b.kinematics == "file":
        check_replay(scene)
        return
    if b.kinematics_file:
        raise SceneError(f"bell.kinematics_file = {show_value(b.kinematics_file)} is set but "
                         f"bell.kinematics = {show_value(b.kinematics)}: set bell.kinematics = "
                         "\"file\" to replay it")
    if len(b.rest_controls) != len(b.contracted_controls):
        raise SceneError(f"bell.rest_controls has {len(b.rest_controls)} points and "
                         f"bell.contracted_controls {len(b.contracted_controls)}: they must pair up")
    try:
        contour = rest_contour(BellShape(b.diameter, b.height, b.thickness, b.nodes))
    except BellError as err:
        raise SceneError(str(err)) from None
    check_fits(scene, np.vstack([contour, b.contracted_controls]))
    try:
        kinematics = BellKinematics(b)
    except ValueError as err:
        raise SceneError(f"bell.rest_controls / bell.contracted_controls: {err}") from None
    for s in np.linspace(0.0, 1.0, 21):
        if self_intersects(kinematics.contour_at_phase(s)):
            raise SceneError(f"bell.contracted_controls = {[list(c) for c in b.contracted_controls]}"
                             f": the stroke folds the contour on itself (at {s:.2f} of the full "
                             "contraction); move the contracted points less far")


def check_replay(scene: Scene) -> None:
    """A replayed stroke's file can be read and replayed, and its body fits the box."""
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
    check_fits(scene, np.vstack([kinematics.contour_at_phase(p)
                                  for p in np.linspace(0.0, 1.0, 21)]))


def check_fits(scene: Scene, points: np.ndarray, section: str = "bell") -> None:
    """The body's points (n, 2) in its frame, placed at its section's position ([bell] or
    [body]), fit inside the box with the ghost layers to spare (SBP_ROOM spacings with the SBP
    projection)."""
    b, d = getattr(scene, section), scene.domain
    points = points + b.position
    h = node_spacing(scene)
    room, why = ghost_layers(scene.method) * h, ""
    if scene.method.pressure_rows == "sbp":       # its least-squares rows must not reach a side
        room, why = max(room, SBP_ROOM * h), f" ({SBP_ROOM:g} spacings with the SBP projection)"
    lo, hi = np.array(d.origin) + room, np.array(d.origin) + np.array(d.size) - room
    if np.any(points.min(axis=0) < lo) or np.any(points.max(axis=0) > hi):
        raise SceneError(f"{section}.position = {list(b.position)}: the {section} (x "
                         f"{points[:, 0].min():.4g}"
                         f" to {points[:, 0].max():.4g}, y {points[:, 1].min():.4g} to "
                         f"{points[:, 1].max():.4g} m) does not fit the box with {room:.3g} m to "
                         f"spare on each side{why}")


# spacings a body keeps from the box's sides under method.pressure_rows = "sbp": the weights'
# band of 4 h about the body and their pairs' reach of 3.1 h (jellywarp.sbp.gradient), and a
# little more (E's stencils can widen the band)
SBP_ROOM = 7.5


def check_sbp(scene: Scene) -> None:
    """What method.pressure_rows = sbp (jellywarp.sbp) needs: the cut coupling, the implicit
    drive with the wall's pressure force and eq. 2's base radius (its pairs are 2.1 spacings);
    the body itself the batch asks for."""
    m, name = scene.method, "method.pressure_rows = \"sbp\""
    if m.coupling != "cut":
        raise SceneError(f"{name} is a treatment beside a cut body: it needs method.coupling = "
                         "\"cut\"")
    if scene.bell and (scene.bell.drive != "implicit" or scene.bell.pressure_force != "wall"):
        raise SceneError(f"{name} moves the bell by its own implicit drive and wall force: it "
                         "needs bell.drive = \"implicit\" and bell.pressure_force = \"wall\"")
    if m.effective_radius != 2.1:
        raise SceneError(f"{name} builds its pairs at eq. 2's base radius of 2.1 spacings: "
                         f"method.effective_radius = {m.effective_radius:g} is not yet taken")


def check_coupling(scene: Scene) -> None:
    """What method.coupling = penalization, method.remap = mls2_increment,
    method.projection = reflect and method.pressure_rows = fit can hold: a rigid body the grid
    does not follow, free only when neutrally buoyant and without gravity; the increment remap
    beside a cut body only with the closed wall gradient and the viscous pairs (so not with the
    fit rows, whose projection amplifies a mode by the wall as the cut gradient's does); the
    reflection with cut bodies, an implicit drive and no weight to reflect; the fit rows beside
    a cut body, reading their own wall pressure."""
    m, b = scene.method, scene.body
    if m.projection == "reflect":
        if m.coupling == "penalization" and b:
            raise SceneError("method.projection = \"reflect\" needs method.coupling = \"cut\" "
                             "beside a body (the penalized body's velocity is not reflected)")
        if scene.bell and scene.bell.drive == "paper":
            raise SceneError("method.projection = \"reflect\" needs bell.drive = \"implicit\" "
                             "(the eqs. 10-12 force is explicit, not a projection)")
        if b and b.motion == "free" and scene.fluid.body_force[1] != 0.0:
            raise SceneError("method.projection = \"reflect\" with a free body under "
                             "fluid.body_force along y: its weight and buoyancy would be "
                             "reflected with the pressure; set method.projection = \"project\"")
    if (m.remap == "mls2_increment" and m.coupling == "cut" and (b or scene.bell)
            and ((m.wall_gradient != "closed" and m.pressure_rows != "sbp")
                 or m.wall_viscosity == "remap")):
        raise SceneError("method.remap = \"mls2_increment\" beside a cut body needs "
                         "method.wall_gradient = \"closed\" or method.pressure_rows = \"sbp\" "
                         "(with the cut gradient, or with "
                         "method.pressure_rows = \"fit\", the projection amplifies modes by "
                         "the wall, which only the plain fit's smoothing damps) and "
                         "method.wall_viscosity = \"pairs\" or "
                         "\"extrapolated\" (particles at rest keep their velocity, so only "
                         "the viscous pairs hold the no-slip): docs/validation.md, \"The "
                         "projection beside the wall\"")
    if m.pressure_rows == "sbp":
        check_sbp(scene)
    if m.pressure_rows == "fit" and (m.coupling != "cut" or m.wall_interpolation != "shepard"
                                     or m.wall_gradient != "cut"):
        raise SceneError("method.pressure_rows = \"fit\" takes the divergence, the gradient and "
                         "the wall pressure beside a cut body from its own fits: it needs "
                         "method.coupling = \"cut\", method.wall_interpolation = \"shepard\" "
                         "and method.wall_gradient = \"cut\"")
    if m.coupling != "penalization" or b is None:
        return
    if b.follow:
        raise SceneError("method.coupling = \"penalization\": the grid cannot follow the body "
                         "(set body.follow = false)")
    if b.motion == "free" and (b.density_ratio != 1.0 or scene.fluid.body_force[1] != 0.0):
        raise SceneError("method.coupling = \"penalization\": a free body must be neutrally "
                         "buoyant (body.density_ratio = 1) and without fluid.body_force along y")


def check_body(scene: Scene) -> None:
    """A rigid [body]: alone (no [bell]), its files readable (the contour closed and not
    self-crossing), its keys consistent, and it fits the box at t = 0 and, prescribed and not
    followed by the grid, along its whole path."""
    b = scene.body
    if scene.bell is not None:
        raise SceneError("[bell] and [body] are both given: a scene holds one body, the bell "
                         "or a rigid body; remove one of the two sections")
    check_coupling(scene)
    if b.contour_file and b.shape != "file":
        raise SceneError(f"body.contour_file = {show_value(b.contour_file)} is set but "
                         f"body.shape = {show_value(b.shape)}: set body.shape = \"file\"")
    if b.table_file and b.motion != "table":
        raise SceneError(f"body.table_file = {show_value(b.table_file)} is set but "
                         f"body.motion = {show_value(b.motion)}: set body.motion = \"table\"")
    if b.motion == "table":
        if not b.table_file:
            raise SceneError('body.motion = "table" needs body.table_file (a CSV or NPZ of t, y '
                             "or t, v)")
        read_table(b.table_file)
    contour = contour_of(b)
    lo, hi = (0.0, 0.0) if b.follow else path_range(b, scene.time.end)
    points = np.vstack([contour + [0.0, lo], contour + [0.0, hi]])
    check_fits(scene, points, "body")


def check_evolve(scene: Scene) -> None:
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

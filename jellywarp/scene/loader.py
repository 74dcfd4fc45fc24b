"""Reading a scene: a TOML file (or a tree of tables) with ``--set`` overrides, built into the
dataclasses of jellywarp.scene.schema and checked (jellywarp.scene.checks); and writing one back
as TOML (docs/design.md).
"""

import dataclasses
import json
import re
import tomllib
import typing
from pathlib import Path

from jellywarp.errors import SceneError
from jellywarp.numerics import body_time_step, ghost_layers, time_step
from jellywarp.scene.checks import (check_bell, check_body, check_coupling, check_evolve,
                                    check_reference, check_solver, check_value, show_value)
from jellywarp.scene.schema import Scene, section_type


def _build(cls, data: dict, prefix: str):
    if not isinstance(data, dict):
        raise SceneError(f"[{prefix}] must be a table, got {show_value(data)}")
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
        typ = section_type(hints[key])
        if dataclasses.is_dataclass(typ):
            kwargs[key] = _build(typ, value, name)
        else:
            kwargs[key] = check_value(name, value, typ, fields[key].metadata)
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
    for section, key in (("bell", "kinematics_file"), ("body", "contour_file"),
                         ("body", "table_file")):
        table = data.get(section)
        if isinstance(table, dict) and isinstance(table.get(key), str) and table[key]:
            # the scene's own file names it from its folder
            table[key] = str((path.parent / table[key]).resolve())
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
        raise SceneError(f"name = {show_value(scene.name)}: use letters, digits, '_', '-' and '.' "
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
        if scene.fluid.body_force[axis] != 0.0 and not d.periodic[axis] \
                and scene.bell is not None:
            raise SceneError(f"fluid.body_force = {list(scene.fluid.body_force)}: a bell scene "
                             f"takes no body force along a walled axis ({'xy'[axis]}): the bell's "
                             "weight is not modelled, so the walls' hydrostatic pressure would "
                             "lift it (rho g A) with nothing pulling it down")
    check_solver(scene)
    if scene.body is not None:
        check_body(scene)
        body_time_step(scene)
    elif scene.bell is not None:
        check_bell(scene)
    else:
        check_coupling(scene)
        time_step(scene)
    if scene.evolve is not None:
        check_evolve(scene)
    check_reference(scene)
    return scene


def stored_scene(tree: dict) -> Scene:
    """A scene read back from a run's file, to draw or render it: checked as a scene file but
    for its validation reference (what the run compared against, which reading does not need
    and an older file may name in a way this version refuses)."""
    tree = dict(tree, validation=dict(tree.get("validation", {}), reference="none"))
    return check_scene(tree)


def scene_to_toml(scene: Scene) -> str:
    """The resolved scene as TOML text (every key, defaults included); loads back equal."""
    lines = [f"name = {toml_value(scene.name)}"]
    for f in dataclasses.fields(scene):
        value = getattr(scene, f.name)
        if not dataclasses.is_dataclass(value):
            continue
        lines.append(f"\n[{f.name}]")
        for sub in dataclasses.fields(value):
            lines.append(f"{sub.name} = {toml_value(getattr(value, sub.name))}")
    return "\n".join(lines) + "\n"


def toml_value(v) -> str:
    """A value as TOML text (a key's right side)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def describe_keys() -> str:
    """Markdown table of every scene key, its default and its meaning (for the README)."""
    rows = ["| key | default | meaning |", "| --- | --- | --- |"]
    hints = typing.get_type_hints(Scene)
    for f in dataclasses.fields(Scene):
        section = section_type(hints[f.name])
        if not dataclasses.is_dataclass(section):
            rows.append(f"| `{f.name}` | `{toml_value(f.default)}` | {f.metadata['doc']} |")
            continue
        if f.default is None:
            rows.append(f"| `[{f.name}]` | absent | {f.metadata['doc']} |")
        for sub in dataclasses.fields(section):
            rows.append(f"| `{f.name}.{sub.name}` | `{toml_value(sub.default)}` | "
                        f"{sub.metadata['doc']} |")
    return "\n".join(rows)

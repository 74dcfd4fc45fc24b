"""The scene's keys: a frozen dataclass per TOML section, each key with its type, default,
one-line doc and allowed range or set of names (its field's metadata, made by ``_key``).
Reading and checking them is jellywarp.scene.loader and jellywarp.scene.checks (docs/design.md).
"""

import dataclasses
import typing
from dataclasses import dataclass, field

from jellywarp.solvers import CHOICES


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
    body_force: tuple[float, float] = _key(
        (0.0, 0.0), "body force per unit mass [m/s^2]: along a periodic axis it drives a flow, "
        "along a walled one the walls' hydrostatic pressure balances it")


@dataclass(frozen=True)
class Initial:
    velocity: str = _key("rest", "initial velocity field: rest, taylor_green, or uniform "
                         "(amplitude along x)", choices=("rest", "taylor_green", "uniform"))
    amplitude: float = _key(1.0, "velocity amplitude of the initial field [m/s]", lo=0.0)


@dataclass(frozen=True)
class Method:
    remap: str = _key("mls2", "Eulerian remap: mls2 (quadratic moving least squares), "
                      "mls2_increment (its change by the move added to what the particles carry, "
                      "limited to the range of the moved samples: particles at rest remap to "
                      "themselves; beside a cut body only with "
                      "method.wall_gradient = closed and method.wall_viscosity = pairs or "
                      "extrapolated) or "
                      "shepard (the paper's)",
                      choices=("mls2", "mls2_increment", "shepard"))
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
                                   "flux's), linear (moving least squares, exact for linear "
                                   "fields; the flux keeps Shepard's) or neumann (Shepard's "
                                   "average carried from its stencil's mean distance to the wall "
                                   "by the wall's dP/dn = rho (f - dW/dt).n)",
                                   choices=("shepard", "linear", "neumann"))
    pressure_rows: str = _key("cut", "eq. 9's rows at the water nodes whose pairs a body cuts: "
                              "cut (eq. 5 over the kept pairs, the wall's flux on the right "
                              "side through the Shepard stencils) or fit (the Laplacian of a "
                              "weighted least-squares quadratic through the kept neighbours and "
                              "the wall's dP/dn = rho/dt (u* - W).n, the divergence and eq. 8's "
                              "gradient there and the wall pressure from fits too; not with the "
                              "increment remap) or sbp (summation by parts on the cut "
                              "lattice, host NumPy/SciPy: a gradient exact on linear fields whose "
                              "negative adjoint is the divergence, the wall's term closing the "
                              "cut pairs, so that the projection leaves no divergence beside the "
                              "wall and amplifies no mode; its own pressure matrix, divergence, "
                              "gradient and wall force; jellywarp.sbp)",
                              choices=("cut", "fit", "sbp"))
    sbp_interior: str = _key("compact", "with method.pressure_rows = sbp: its pressure matrix "
                             "away from the wall: compact (blended into eq. 9's lattice "
                             "Laplacian from 5 to 7 spacings off the body) or wide (D G with a "
                             "checkerboard penalty)", choices=("compact", "wide"))
    sbp_weight_penalty: float = _key(0.1, "with method.pressure_rows = sbp: the least-squares "
                                     "weight of the pair weights' change from eq. 4's beside "
                                     "the body", lo=0.0, lo_open=True, hi=10.0)
    body_wall: str = _key("no_slip", "a body's wall in the remap: no_slip (its wall elements are "
                          "samples of the wall's velocity) or slip (no samples: only the normal "
                          "velocity is held, by the pressure's wall flux)",
                          choices=("no_slip", "slip"))
    coupling: str = _key("cut", "how a body meets the water: cut (the paper's: nodes under it "
                         "and within method.inactive_band inactive, the pairs through it cut, "
                         "its wall elements in eq. 9) or penalization (rigid bodies only: the "
                         "water fills the box, the water the body covers, a smooth fraction "
                         "over method.body_smoothing, is made to move with it after each step; "
                         "momentum-conserving by construction, eq. 9 factored once)",
                         choices=("cut", "penalization"))
    body_smoothing: float = _key(1.0, "with method.coupling = penalization: the half width of "
                                 "the body fraction's smooth step across the contour [node "
                                 "spacings]", lo=0.0, hi=4.0, lo_open=True)
    wall_viscosity: str = _key("remap", "the viscous stress of a body's no-slip wall: remap (the "
                               "paper's: the water feels it through the remap's wall samples "
                               "only; the viscous force of eq. 5's water-body pairs is measured "
                               "and recorded, acting on neither) or pairs (those pairs kept in "
                               "eq. 5, each at the velocity of the wall element nearest it: the "
                               "water's u* gets their viscous term and the body the opposite "
                               "force) or extrapolated (the same pairs with the wall at its own "
                               "distance: node j's value extrapolated along the pair through "
                               "the wall's velocity where the pair meets the wall, exact for "
                               "velocities linear near it, implicit in the node)",
                               choices=("remap", "pairs", "extrapolated"))
    projection: str = _key("project", "what eq. 8 leaves the particles to carry: project (u**, "
                           "the paper's) or reflect (at every odd step 2 u** - u* + dt f_w, the "
                           "pressure's impulse less its hydrostatic part applied twice, a free "
                           "body's with the water's: the divergence of the last move turned "
                           "back instead of removed with its energy, advection-reflection)",
                           choices=("project", "reflect"))
    wall_gradient: str = _key("cut", "eq. 4 at the nodes a body's wall elements reach: cut (the "
                              "pairs through the body left out) or closed (their truncated "
                              "support closed by the wall pressure, sum psi (P_e - P_i) n ds / "
                              "A: the adjoint of eq. 9's wall flux, with which the projection "
                              "amplifies no mode beside the wall)", choices=("cut", "closed"))
    inactive_band: float = _key(0.3, "nodes closer than this to a body's contour are inactive, "
                                "like the nodes under it [node spacings] (MPS operators are "
                                "singular for close pairs)", lo=0.0, hi=1.0, lo_open=True)


@dataclass(frozen=True)
class Solver:
    name: str = _key("auto", "pressure solver backend: auto (cudss on a CUDA device where the "
                     "extra jellywarp[cuda] is installed, else umfpack), umfpack (the host's "
                     "sparse LU, eq. 9 factored whole every step), umfpack_schur (a bell scene "
                     "with bell.follow = true: the far field the body never reaches factored "
                     "once per run, each step only the Schur complement of the band around the "
                     "body; the same answers) or cudss (NVIDIA cuDSS on the GPU)",
                     choices=CHOICES)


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
class Body:
    shape: str = _key("circle", "a rigid body's shape: circle (body.diameter), ellipse "
                      "(body.semi_axes) or file (the polygon of body.contour_file)",
                      choices=("circle", "ellipse", "file"))
    diameter: float = _key(0.05, "circle: its diameter [m]", lo=0.0, lo_open=True)
    semi_axes: tuple[float, float] = _key((0.03, 0.015), "ellipse: its semi-axes along x and y "
                                          "[m]", lo=0.0, lo_open=True)
    contour_file: str = _key("", "file: a CSV (columns x, y with that header) or NPZ (arrays x, "
                             "y) of the closed polygon's vertices, the last repeating the first, "
                             "in the body's frame (its origin at body.position) [m]; relative to "
                             "the scene file's folder")
    nodes: int = _key(64, "circle or ellipse: vertices of its polygon", lo=8, hi=4096)
    position: tuple[float, float] = _key((0.1, 0.1), "the body's centre (its frame's origin) in "
                                         "the box at t = 0 [m]")
    motion: str = _key("rest", "how it moves, along y only: rest, constant (body.velocity from "
                       "t = 0, started as body.start says), sine (y = -A sin(2 pi f t): "
                       "body.amplitude, body.frequency), table (body.table_file) or free (moved "
                       "by the water's force and its weight; body.velocity at t = 0)",
                       choices=("rest", "constant", "sine", "table", "free"))
    velocity: float = _key(0.0, "constant: its velocity along y [m/s]; free: its velocity at "
                           "t = 0 [m/s]")
    start: str = _key("impulsive", "constant: impulsive (body.velocity from the first step) or "
                      "smooth (V (1 - cos(pi t / T)) / 2 over body.ramp_time T, then V)",
                      choices=("impulsive", "smooth"))
    ramp_time: float = _key(0.1, "smooth start: the ramp's time T [s]", lo=0.0, lo_open=True)
    amplitude: float = _key(0.01, "sine: the amplitude A [m]", lo=0.0)
    frequency: float = _key(1.0, "sine: the frequency f [Hz]", lo=0.0, lo_open=True)
    table_file: str = _key("", "table: a CSV (header t, y or t, v) or NPZ (arrays t and y, or t "
                           "and v) of its place [m] or velocity [m/s] along y against time [s], "
                           "interpolated linearly (held at its last value past its end; t "
                           "starts at 0 and increases); relative to the scene file's folder")
    density_ratio: float = _key(1.0, "free: its density over the water's (its mass is this x rho "
                                "x its area; its weight pulls along fluid.body_force[1])",
                                lo=0.0, lo_open=True)
    follow: bool = _key(False, "the node grid follows the body by whole rows (as bell.follow), "
                        "so it can move farther than the box")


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
    body: Body | None = field(default=None, metadata=dict(
        doc="a rigid body instead of the bell (not both): its shape and motion"))
    render: Render | None = field(default=None, metadata=dict(
        doc="how `jellywarp render` draws the run; absent: these defaults"))
    evolve: Evolve | None = field(default=None, metadata=dict(
        doc="how `jellywarp evolve` evolves the bell's stroke; absent: these defaults"))


def section_type(typ):
    """``Bell | None`` -> Bell; any other annotation unchanged."""
    args = [a for a in typing.get_args(typ) if a is not type(None)]
    if len(args) == 1 and dataclasses.is_dataclass(args[0]):
        return args[0]
    return typ

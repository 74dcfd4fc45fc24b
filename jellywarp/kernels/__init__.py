"""Warp kernels, @wp.func and structs only: no allocation, no I/O, no imports of jellywarp
outside this package (docs/design.md, "The house").

    layout.py      constants, status and fault codes, accumulator columns, the record layout,
                   the two Warp modules the step compiles into
    structs.py     the structs many kernels share (Grid, Presence, Progress, BoxWalls, Pattern)
    geometry.py    plane geometry (functions only)
    operators.py   the weight, the per-grid tables, the operators eqs. 4, 5, 7
    fluid.py       the water's step: ghosts, predictor, eq. 9, projection, move, record
    remap.py       the Eulerian phase: Shepard and quadratic MLS
    sparse.py      the solvers' residual r = b - A x and its norms
    bell.py        a body's structs and its placement (nodes, cut pairs, wall stencils)
    bell_coupling.py   the implicit coupling and the eqs. 10-12 force
    wall_viscosity.py  the no-slip wall's viscous stress (eq. 5's pairs the body cuts)
    wall_fit.py    method.pressure_rows = fit: eq. 9's rows, the divergence, the gradient and
                   the wall pressure beside a body from least-squares fits with the wall's data
    bell_move.py   the particles against the moved body, the body's record
    render.py      the ray tracer
"""

"""The summation-by-parts projection beside a body (method.pressure_rows = "sbp", issue 18):
a gradient on the cut lattice whose negative adjoint is the divergence, both exact on linear
fields, the wall's term E^T W N E closing the pairs the body cuts, and a pressure matrix K with
K = D G beside the wall, so that the projection leaves no divergence there and amplifies no
mode. Host NumPy/SciPy; the step's other phases stay on the device.

    lattice.py      the water nodes, their volumes, the wall's Gauss points, the extrapolation E
    gradient.py     the pair weights and volumes: one least-squares problem (G exact on 1, x, y)
    projection.py   G, D, K, the factorization, the solve, the projection
    step.py         the batch's pressure, solve and projection phases replaced by it
"""

"""Long-range attachments (Kim, Chentanez, Müller 2012, "Long Range Attachments -
A Method to Simulate Inextensible Clothing in Computer Games").

Each free point of a cloth with pins is tied to its nearest pin by a
unilateral constraint C = |x - p| - L <= 0, with L the rest-pose path length
along the mesh between them. As the pin does not move, the projection is
exact and every tether is independent, so all of them run in one parallel pass.
"""

import warp as wp


@wp.func
def tether_projection(x: wp.vec3, anchor: wp.vec3, max_length: float):
    """x if |x - p| <= L, else p + L (x - p) / |x - p|."""
    d = x - anchor
    length = wp.length(d)
    if length <= max_length:
        return x
    return anchor + d * (max_length / length)


@wp.kernel
def solve_tethers(
    tether_point: wp.array(dtype=int),
    tether_anchor: wp.array(dtype=int),
    tether_length: wp.array(dtype=float),
    particle_position: wp.array(dtype=wp.vec3),
):
    """Pull each tethered point back inside its sphere around its pin."""
    t = wp.tid()
    i = tether_point[t]
    particle_position[i] = tether_projection(
        particle_position[i], particle_position[tether_anchor[t]], tether_length[t]
    )

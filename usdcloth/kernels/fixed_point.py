"""Sums that come out the same whatever order a GPU's threads add in.

A float atomic rounds after each add, and a GPU's threads add in no fixed order, so a
sum of many threads' contributions can differ from run to run in its last bits; a
solver that feeds it back into the positions then drifts apart, and the same stage
writes a different cache each run. Integers add associatively, so each contribution v
goes in as n = round(v S) in an int64 (S a power of two, so v S is exact in float32 and
only contributions finer than 1 / S are rounded), the int64s add exactly in any order,
and the total comes back as float(n) / S, rounded once. S is chosen from the sizes the
sum holds (``scale_for``): 2^40 steps or more to that size keeps 40 bits below it, finer
than float32's 24, and leaves room for 1.8 million times it before the int64 (clamped at
FIXED_LIMIT) runs out.
On the CPU, where Warp runs a kernel's threads in order, float atomics are already
repeatable; the integer sums there are exact, where float sums round.
"""

import math

import warp as wp

vec3l = wp.types.vector(3, wp.int64)

# Steps of 1 / S in the size a sum is scaled to (``scale_for``).
FIXED_BITS = 40
# A conversion clamps here (2^61.8), under int64's 9.22e18 (2^63), so that it never overflows;
# only a sum of more than two clamped contributions could.
FIXED_LIMIT = wp.constant(4.0e18)


def scale_for(size: float) -> float:
    """S = 2^(40 - floor(log2 size)), the power of two that puts 2^40 to 2^41 steps into
    ``size`` (the largest contribution a sum expects, in its own units; 1e-9 at least)."""
    return 2.0 ** (FIXED_BITS - math.floor(math.log2(max(float(size), 1.0e-9))))


@wp.func
def to_fixed(value: float, scale: float):
    """round(value scale) as an int64, clamped to +-FIXED_LIMIT."""
    return wp.int64(wp.round(wp.clamp(value * scale, -FIXED_LIMIT, FIXED_LIMIT)))


@wp.func
def vec3_to_fixed(value: wp.vec3, scale: float):
    """``to_fixed`` of each component."""
    return vec3l(to_fixed(value[0], scale), to_fixed(value[1], scale), to_fixed(value[2], scale))


@wp.func
def from_fixed(total: wp.int64, scale: float):
    """float(total) / scale: an int64 sum back in the contributions' units."""
    return float(total) / scale


@wp.func
def vec3_from_fixed(total: vec3l, scale: float):
    """``from_fixed`` of each component."""
    return wp.vec3(from_fixed(total[0], scale), from_fixed(total[1], scale), from_fixed(total[2], scale))

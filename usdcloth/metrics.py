"""Per-frame accuracy figures computed from host positions."""

from __future__ import annotations

import numpy as np


def edge_strain(positions: np.ndarray, edge_points: np.ndarray, rest_length: np.ndarray) -> np.ndarray:
    """Strain of each edge, (|x_i - x_j| - L) / L [-] (positive when stretched)."""
    if len(edge_points) == 0:
        return np.zeros(0)
    length = np.linalg.norm(positions[edge_points[:, 0]] - positions[edge_points[:, 1]], axis=1)
    return (length - rest_length) / np.maximum(rest_length, 1e-12)


def max_stretch(positions: np.ndarray, edge_points: np.ndarray, rest_length: np.ndarray) -> float:
    """Largest edge stretch (|x_i - x_j| - L) / L, 0 if no edge is stretched [-]."""
    strain = edge_strain(positions, edge_points, rest_length)
    return float(max(strain.max(initial=0.0), 0.0))

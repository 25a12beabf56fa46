"""Gravity: F = m G (thesis eq. 3.3), with the wet mass m = rho_dry (1 + w uptake) A."""

import numpy as np


def add_gravity(mass_kg: np.ndarray, gravity_m_s2: np.ndarray, f: np.ndarray) -> None:
    f += mass_kg[:, None] * gravity_m_s2


def gravity_energy_j(mass_kg: np.ndarray, gravity_m_s2: np.ndarray, x: np.ndarray) -> float:
    return float(-(mass_kg[:, None] * gravity_m_s2 * x).sum())

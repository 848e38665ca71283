"""Constants of the model, as the reference release sets them (docs/MODEL.md).

Everything is non-dimensional: lengths in leg lengths, masses in body mass,
time in sqrt(L/g), speeds in sqrt(g L).
"""

import math

import numpy as np

#: Gravity (m/s^2) and default leg length (m) used to convert protocols.
GRAVITY = 9.81
LEG_LENGTH = 0.95


def time_unit(leg_length: float = LEG_LENGTH) -> float:
    """Seconds per non-dimensional time unit, sqrt(L/g)."""
    return math.sqrt(leg_length / GRAVITY)


def speed_unit(leg_length: float = LEG_LENGTH) -> float:
    """Metres per second per non-dimensional speed unit, sqrt(g L)."""
    return math.sqrt(GRAVITY * leg_length)


#: Initial mid-stance state (theta, omega, y, S, v_sw).
INITIAL_STATE = np.array([0.0, 0.310751796902254, 0.0, 0.0, 0.35])

#: Default controller p (8,): odd step (theta_end_n, omega_n, P_n), even step
#: (theta_end_n, omega_n, P_n, y_n, S_n). Also the memory's nominal controller.
DEFAULT_P = np.array([
    0.328221262798818, 0.310751796902254, 0.153556843539029,
    0.328221491356562, 0.310751694570805, 0.153557221281688,
    -0.000000038953735, -0.000000038953735,
])

#: Feedback gains (2, 4): rows (theta_end, P), columns (d_omega, d_y, d_S, d_vfoot).
GAINS = np.array([
    [0.279308152405233, -0.028999999999996, 0.002019507100848, -0.075044622818653],
    [-0.521088310893437, -0.085939152240409, -0.007302228127922, -1.055930819923483],
])

#: Nominal foot (belt) speed used in the lab-frame speed error.
VFOOT_NOMINAL = -0.35
#: Upper cap on the end-of-stance leg angle (rad).
THETA_END_CAP = 0.95 * math.pi / 4

#: Energy: positive and negative work costs, foot mass, swing cost.
B_POS = 1.0 / 0.25
B_NEG = 1.0 / 1.2
FOOT_MASS = 0.05
SWING_COEF = 0.9
SWING_EPS = 0.01

#: Memory anchor context (v1, v2) and nominal J at the anchor.
CONTEXT_ANCHOR = np.array([-0.35, -0.35])
NOMINAL_ENERGY = 0.051

#: Longest half step the half step's segment count allows for (non-dimensional; a normal
#: one lasts about 0.85).
MAX_HALF_STEP = 4.0

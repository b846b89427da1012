"""Physical constants and the parameters of Finn, Shams & Apte (2010), each with the
equation or table it comes from.  SI units throughout."""

from __future__ import annotations

import numpy as np

# --- general physics ------------------------------------------------------------------
G = 9.81  # |g| [m/s^2], section II.A below eq. 4 and section III.A ("g = -9.81 m/s^2 in Y")
G_VEC = np.array([0.0, -G, 0.0])  # gravity vector; eq. 4 writes -g with g = +9.81 "down"

RHO_WATER = 1000.0  # [kg/m^3] liquid density, Table III (rho_l) and "typical water" (III.A)
MU_WATER = 1.0e-3  # [Pa s] liquid viscosity, "typical properties of water" (III.A)
RHO_AIR = 1.2  # [kg/m^3] bubble density, "typical properties of ... air" (III.A)

C_AM = 0.5  # added-mass coefficient, eq. 10 ("generally accepted that C_AM = 0.5")

# --- models -------------------------------------------------------------------------
SCHILLER_NAUMANN_A = 0.15  # eq. 7: C_D = 24/Re (1 + 0.15 Re^0.687)
SCHILLER_NAUMANN_B = 0.687  # eq. 7
SRIDHAR_KATZ_A = 0.22  # eq. 9: C_L = 0.22 alpha^(-3/4)
SRIDHAR_KATZ_EXP = -0.75  # eq. 9

# --- stationary Gaussian vortex, section III.A ------------------------------------------
GAUSS_RC = 11.45e-3  # core radius r_c [m], Table II
GAUSS_ETA1 = 1.27  # eta_1, eq. 16 / Table II
GAUSS_ETA2 = 0.715  # eta_2, eq. 17 / Table II
GAUSS_DELTA = 1.25e-3  # grid spacing [m], Table II
GAUSS_NGRID = (64, 64, 4)  # Table II
GAUSS_DT = 4.0e-4  # fluid time step [s], Table II
GAUSS_DT_B = 2.0e-6  # bubble time step [s], Table II
GAUSS_DOMAIN = (7.0, 7.0, 0.4)  # domain size in units of r_c, section III.A

# Table I: case number -> (d_b [m], Gamma_0 [m^2/s], St_b as printed)
TABLE_I: dict[int, tuple[float, float, float]] = {
    1: (500e-6, 0.03, 0.51),
    2: (500e-6, 0.04, 0.67),
    3: (700e-6, 0.02, 0.66),
    4: (700e-6, 0.03, 0.99),
    5: (700e-6, 0.04, 1.32),
    6: (900e-6, 0.03, 1.64),
    7: (900e-6, 0.04, 2.18),
    8: (900e-6, 0.05, 2.73),
    9: (1100e-6, 0.03, 2.45),
    10: (1100e-6, 0.04, 3.26),
    11: (1100e-6, 0.05, 4.08),
    12: (1300e-6, 0.03, 3.42),
    13: (1300e-6, 0.04, 4.56),
    14: (1300e-6, 0.05, 5.70),
}
GAUSS_GAMMA_DECAY = 0.12  # Gamma_0 lowered by 12 % in the paper's analytic curve (III.A, Fig 3)


def stokes_number(d_b: float, gamma0: float, rc: float = GAUSS_RC, nu: float = MU_WATER / RHO_WATER) -> float:
    """St_b = omega_bar d_b^2 / (36 nu), omega_bar = Gamma_0 / (pi r_c^2)  (section III.A)."""
    return gamma0 / (np.pi * rc**2) * d_b**2 / (36.0 * nu)


# --- Rankine vortex, section III.B ------------------------------------------------------
RANKINE_GAMMA = 1.91511  # circulation [m^2/s], Table III
RANKINE_RC = 0.009486  # core radius [m], Table III
RANKINE_V_INF = 12.5  # [m/s], Table III
RANKINE_C0 = 0.6096  # chord [m], Table III
RANKINE_RHO_L = 1000.0  # [kg/m^3], Table III
RANKINE_D_B = 100e-6  # bubble diameter [m], section III.B
RANKINE_RHO_B = 1.0  # bubble density [kg/m^3], section III.B
RANKINE_R0_OVER_RC = 0.95  # release radius r_0/r_c, section III.B (Figs 6-7)

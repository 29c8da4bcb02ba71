"""lieskill: stable, verifiable manipulation skills from robot demonstrations.

LieFlows (stable vector fields on Lie groups) with the extensions of the thesis
kept in ``shared/reference``: a stable latent dynamical system (point attractor
or limit cycle) mapped onto SE(3) (or SE(3) x R^k, SO(3), R^n) by a learned,
bounded diffeomorphism that is invertible by construction.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]

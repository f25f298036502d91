"""ancfkit: ANCF flexible multibody dynamics, symbolic in CasADi."""
__version__ = "0.1.0"

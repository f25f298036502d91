"""FMI 2.0 co-simulation FMUs generated from the ancf_core models."""

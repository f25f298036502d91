"""Continuation of the rotating chain's quasi-equilibria (helicoseir); generic engine in `continuation`."""

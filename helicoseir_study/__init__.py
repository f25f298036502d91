"""Continuation of the rotating chain's quasi-equilibria (helicoseir).

The generic engine lives in `continuation`, shooting in `shooting` (flow maps in
`theta_flow`, `alpha_flow`), the chain in `chain`, `inertial`, the study in `study`.
"""

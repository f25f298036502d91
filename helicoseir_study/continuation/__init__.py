"""Generic numerical continuation: problem protocol, algorithms, branches, bifurcations.

Knows nothing about chains or ANCF. A problem implements `ContinuationProblem`;
`continuation(problem, PseudoArclength(), ContinuationOptions(...), u0=..., param0=...)`
returns a `Branch` of `BranchPoint`s with folds, branch points and stability changes
located; `continuation_from_branch_point` follows a bifurcating branch.
"""

from ancf_core.solvers.newton import NewtonOptions
from helicoseir_study.continuation.arclength import PseudoArclength
from helicoseir_study.continuation.branch import (
    Branch,
    BranchPoint,
    collect,
    continuation,
    iter_branch,
)
from helicoseir_study.continuation.corrector import solve_at
from helicoseir_study.continuation.natural import Natural
from helicoseir_study.continuation.options import ContinuationOptions
from helicoseir_study.continuation.protocol import (
    CallableProblem,
    ContinuationError,
    ContinuationProblem,
    FoldReached,
    NewtonDidNotConverge,
    StepSizeCollapsed,
)
from helicoseir_study.continuation.switching import (
    bifurcating_direction,
    continuation_both_directions,
    continuation_from_branch_point,
    switch_branch,
)

__all__ = [
    "Branch",
    "BranchPoint",
    "CallableProblem",
    "ContinuationError",
    "ContinuationOptions",
    "ContinuationProblem",
    "FoldReached",
    "Natural",
    "NewtonDidNotConverge",
    "NewtonOptions",
    "PseudoArclength",
    "StepSizeCollapsed",
    "bifurcating_direction",
    "collect",
    "continuation",
    "continuation_both_directions",
    "continuation_from_branch_point",
    "iter_branch",
    "solve_at",
    "switch_branch",
]

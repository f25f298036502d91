"""The declared inputs, outputs and tunable parameters of every engine-backed scene FMU.

This module owns the one table that turns an ancf_core scene into an FMU interface
(`fmu.engine_scenes` builds the FMU from it and the scene's own ``Model``): which scene
parameters become inputs or tunable parameters (each must enter the model's constant
load linearly: a tip force, gravity; ``ancf_core.model.inputs.load_columns_of``), which
generalized forces conjugate to an output become inputs (a force on the tip along the
tip position ``tip_x``: f += u dy/dq), the FMU's default build options (small meshes:
an FMU runs in real time), its default experiment and the input value ``ancf fmu check``
compares with the native ``ancf simulate`` run. The FMU's outputs are the scene's own
output table, those entries that are affine in the coordinates (positions and
displacements; angles such as ``tip_angle`` are not and are left out, said in the
FMU's description). It holds no physics.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["ParamInput", "ConjugateInput", "SceneIO", "SCENE_IO"]


@dataclass(frozen=True)
class ParamInput:
    """A scene parameter that enters the load linearly, as an FMU input or parameter.

    name : str -- FMU variable name (the scene parameter's own name)
    unit : str -- its unit as the scene declares it (FMI spelling)
    description : str
    check : float -- value of the comparison with the native run [unit]
    tunable : bool -- an FMU tunable parameter instead of an input
    """

    name: str
    unit: str
    description: str
    check: float
    tunable: bool = False


@dataclass(frozen=True)
class ConjugateInput:
    """An input u that adds the generalized force u (dy/dq)^T of an affine output y.

    For a position output (``tip_x``) that is a point force on its node along that
    axis [N]; the native scenes have no such load, so the check runs it at 0.

    name : str -- FMU input name
    output : str -- the scene output it is conjugate to
    unit : str
    description : str
    """

    name: str
    output: str
    unit: str
    description: str


@dataclass(frozen=True)
class SceneIO:
    """The FMU interface of one scene.

    inputs : tuple of ParamInput or ConjugateInput -- FMU inputs (ParamInput with
        tunable=True: tunable parameters), in order
    build : dict -- default build options (scene parameters, SI), overridable by --set
    stop_time, communication_step, max_step : float -- defaults of the FMU [s]
    make_options : dict -- keywords of the scene function beyond its parameter table
        (SI), overridable by --set like a build option (plate_strip's density: the
        static benchmark has none)
    """

    inputs: tuple[ParamInput | ConjugateInput, ...]
    build: dict[str, float] = field(default_factory=dict)
    stop_time: float = 1.0
    communication_step: float = 1e-2
    max_step: float = 1e-3
    make_options: dict[str, float] = field(default_factory=dict)


_TIP_FORCE_2D = ParamInput(
    "tip_force", "N", "vertical tip force, downward positive", 1.0
)

#: scene name -> its FMU interface (the scenes of ``ancf scenes``; helicoseir,
#: rotating_strip and stepped_beam keep their hand-built FMUs of fmu.ancf_scenes and
#: fmu.base_driven, whose variable names are a contract)
SCENE_IO: dict[str, SceneIO] = {
    "cantilever": SceneIO(
        (
            _TIP_FORCE_2D,
            ParamInput(
                "gravity",
                "m/s2",
                "gravitational acceleration, downward",
                0.0,
                tunable=True,
            ),
        ),
        build={"n_elements": 4},
    ),
    "cantilever3d": SceneIO(
        (
            ParamInput("tip_force", "N", "tip force along the load direction", 1e-3),
            ParamInput(
                "gravity",
                "m/s2",
                "gravitational acceleration, load direction",
                0.0,
                tunable=True,
            ),
        ),
        build={"n_elements": 4},
    ),
    "pendulum": SceneIO(
        (
            ConjugateInput("tip_force_x", "tip_x", "N", "force on the tip along x"),
            ConjugateInput("tip_force_y", "tip_y", "N", "force on the tip along y"),
            ParamInput(
                "gravity",
                "m/s2",
                "gravitational acceleration (along -y)",
                9.81,
                tunable=True,
            ),
        ),
        build={"n_elements": 4},
        stop_time=0.5,
        max_step=5e-4,
    ),
    # the chain in the inertial frame, its attachment driven by the scene's own
    # prescribed spin-up (omega, spin_up_time are build options); the FMU of
    # fmu.ancf_scenes (input shaft_speed) stays the default, this one is built with
    # --set engine=1
    "helicoseir": SceneIO(
        (
            ConjugateInput(
                "free_end_force_x", "free_end_x", "N", "force on the free end, x"
            ),
            ConjugateInput(
                "free_end_force_y", "free_end_y", "N", "force on the free end, y"
            ),
            ConjugateInput(
                "free_end_force_z", "free_end_z", "N", "force on the free end, z"
            ),
            ParamInput(
                "gravity",
                "m/s2",
                "gravitational acceleration (along -z)",
                9.81,
                tunable=True,
            ),
        ),
        build={"n_elements": 4},
        stop_time=1.0,
    ),
    # the strip in the hub frame, spun up by the scene's own rate profile (omega,
    # spin_up_time are build options); --set engine=1 (the hub_speed FMU of
    # fmu.ancf_scenes stays the default)
    "rotating_strip": SceneIO(
        (
            ConjugateInput("tip_force_z", "tip_z", "N", "vertical force on the tip"),
            ParamInput(
                "gravity",
                "m/s2",
                "gravitational acceleration (along -z)",
                9.81,
                tunable=True,
            ),
        ),
        build={"n_elements": 4},
        stop_time=0.5,
        max_step=5e-4,
    ),
    # the ANCF beam (model=ancf) on its clamp with the scene's own prescribed sine base
    # motion; --set engine=1 (the servo-table FMU of fmu.base_driven stays the default)
    "stepped_beam": SceneIO(
        (
            ParamInput("tip_force", "N", "tip force along -y", 0.01),
            ParamInput(
                "gravity", "m/s2", "gravitational acceleration, along -y", 9.81,
                tunable=True,
            ),
        ),
        build={"model": "ancf", "n_elements_thin": 3},
        stop_time=0.5,
    ),
    "plate_strip": SceneIO(
        (
            ParamInput(
                "tip_force", "N", "total shear force on the free edge, along -z", 1.0
            ),
        ),
        build={"n_elements_length": 2},
        # Sze et al.'s strip is a static benchmark without mass; 1000 kg m-3 gives it
        # a first bending mode of about 0.1 Hz (an FMU needs inertia)
        make_options={"density": 1000.0},
    ),
    "plate": SceneIO(
        (
            ParamInput(
                "tip_force", "N", "total shear force on the free edge, along -z", 1.0
            ),
        ),
        build={"n_elements_length": 2, "n_elements_width": 2},
        # the steel plate's Newton fails at h = 1e-3 s near t = 0.12 s (native run too)
        max_step=5e-4,
        stop_time=0.2,
    ),
    "plate_weight": SceneIO(
        (
            ConjugateInput(
                "weight_force_z", "tip_z", "N", "vertical force on the weight (up)"
            ),
            ParamInput(
                "gravity",
                "m/s2",
                "gravitational acceleration (along -z)",
                9.81,
                tunable=True,
            ),
        ),
        # the scene's default mesh: coarser meshes, and this one at the scene's
        # default step of 2e-3 s, fail in Newton within 0.15 s (native runs too)
        build={"n_elements_length": 4, "n_elements_width": 2},
        stop_time=0.3,
        max_step=1e-3,
    ),
}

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

Drive scenes (``helicoseir``, ``rotating_strip``, ``stepped_beam``) declare more: FMU
variables (`Var`: inputs and tunable parameters with their units, defaults taken from
the scene parameter they stand for, ranges), the roles they play in the scene's Model
(`FrameRate`: the angular velocity of the frame the scene is written in, its angle an
extra state; `ElementScale` / `MassScale`: tunable stiffness / density; `Rayleigh`,
`KelvinVoigt`: tunable damping; `Servo`: the command of the scene's servo spring;
`ancf_core.model.inputs` holds the forces) and their outputs (`Out`: the scene's affine
outputs, outputs rotated to the inertial frame by the frame angle, radius, support
reaction and axial torque, the servo force). ``fixed`` holds the scene parameters the
FMU's Model is built with so that the input-driven terms alone carry the drive (omega =
0, zeta = 0, ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "ParamInput",
    "ConjugateInput",
    "Var",
    "FrameRate",
    "Load",
    "ElementScale",
    "MassScale",
    "Rayleigh",
    "KelvinVoigt",
    "Servo",
    "Out",
    "TorqueDrive",
    "SceneIO",
    "SCENE_IO",
]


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
class Var:
    """An FMU input or tunable parameter of a drive scene (its role: `SceneIO.roles`).

    name, unit, description : str -- FMU variable (FMI unit spelling)
    param : str -- the scene parameter whose build value is the start value ('' with
        ``start``)
    tunable : bool -- a tunable parameter instead of an input
    min, max : float, optional -- range of the FMU variable
    start : float, optional -- start value when there is no scene parameter
    """

    name: str
    unit: str
    description: str
    param: str = ""
    tunable: bool = False
    min: float | None = None
    max: float | None = None
    start: float | None = None


@dataclass(frozen=True)
class FrameRate:
    """``var`` is the angular velocity [rad/s] of the frame the scene's Model is written
    in (its RotatingFrameForces); the frame angle (integral of the held rate) is an extra
    state; a jump of the rate keeps the inertial velocity of the free coordinates."""

    var: str


@dataclass(frozen=True)
class Load:
    """``var`` is the scene parameter ``Var.param`` that enters the constant load
    linearly (gravity: mass proportional when the density is tuned; `ParamInput`)."""

    var: str


@dataclass(frozen=True)
class ElementScale:
    """``var`` / its build value scales the element parameter ``rows`` (stiffnesses)."""

    var: str
    rows: tuple[str, ...]


@dataclass(frozen=True)
class MassScale:
    """``var`` / its build value scales M (M = s M_ref) and the element ``rows``."""

    var: str
    rows: tuple[str, ...] = ()


@dataclass(frozen=True)
class Rayleigh:
    """Rayleigh damping with the tunable damping ratios ``zeta1``, ``zeta2`` of the
    scene's first two modes (its info ``mode_frequencies_hz``); ``stiffness``: the
    ElementScale variable that scales K0 (and the frequencies)."""

    zeta1: str
    zeta2: str
    stiffness: str = ""


@dataclass(frozen=True)
class KelvinVoigt:
    """Kelvin-Voigt damping with the tunable retardation time ``var`` [s]."""

    var: str


@dataclass(frozen=True)
class Servo:
    """The scene's servo spring (``ServoSpring`` among its Model's forces): ``command``
    [m], ``stiffness`` [N/m], ``damping`` [N s/m] are FMU variables."""

    command: str
    stiffness: str
    damping: str


@dataclass(frozen=True)
class Out:
    """An FMU output of a drive scene.

    kind : str -- 'scene' (the scene output ``args[0]``, affine in the coordinates),
        'inertial_x' / 'inertial_y' (scene outputs args = (x, y) of the turning frame
        rotated by the frame angle), 'radius' (hypot of the scene outputs args),
        'angle' (the frame angle), 'reaction' (support force on component args[1] of
        node args[0]; args[2] == 'inertial': rotated by the frame angle), 'axial_torque'
        (torque the supports deliver about the frame axis z: sum (e_z x e) . R over
        the held nodal vectors), 'servo_force' (the servo's force)
    """

    name: str
    unit: str
    description: str
    kind: str
    args: tuple = ()


@dataclass(frozen=True)
class TorqueDrive:
    """The variant built with ``--set torque_input=1``: the FrameRate variable ``rate``
    becomes a state, the speed of a shaft of inertia ``inertia`` (tunable, its start a
    build option ``shaft_inertia``) driven by the input ``torque``, J_s w' = T - T_chain,
    T_chain the ``axial_torque`` output; ``output`` (kind 'rate') reads the speed. The
    FMU's model identifier gets the suffix ``_torque``."""

    rate: str
    torque: Var
    inertia: Var
    output: Out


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
    variables, roles, outputs : drive scenes (module docstring); ``outputs`` empty:
        the affine entries of the scene's output table
    fixed : dict -- scene parameters the FMU's Model is built with (not options)
    check : dict -- FMU variable -> value of the native comparison (inputs held there)
    check_options : dict -- build option -> (FMU input, default): the constant input
        of the native comparison, recorded as a build option
    native : dict -- FMU input -> the native scene parameter that holds its (constant)
        value in the comparison run
    native_names : dict -- FMU output -> native Dataset variable where they differ
    description : str -- text of the FMU description
    torque : TorqueDrive, optional -- the torque-driven variant
    """

    inputs: tuple[ParamInput | ConjugateInput, ...]
    build: dict[str, float] = field(default_factory=dict)
    stop_time: float = 1.0
    communication_step: float = 1e-2
    max_step: float = 1e-3
    make_options: dict[str, float] = field(default_factory=dict)
    variables: tuple[Var, ...] = ()
    roles: tuple = ()
    outputs: tuple[Out, ...] = ()
    fixed: dict[str, object] = field(default_factory=dict)
    check_options: dict[str, tuple[str, float]] = field(default_factory=dict)
    native: dict[str, str] = field(default_factory=dict)
    native_names: dict[str, str] = field(default_factory=dict)
    description: str = ""
    torque: TorqueDrive | None = None


_TIP_FORCE_2D = ParamInput(
    "tip_force", "N", "vertical tip force, downward positive", 1.0
)

#: scene name -> its FMU interface (the scenes of ``ancf scenes``; the variable names
#: of helicoseir, rotating_strip and stepped_beam are a contract)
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
    # the chain in the frame turning with the shaft (model=3d_rotating): the shaft
    # speed is the frame rate; the native comparison: ancf simulate helicoseir --set
    # model=3d_rotating at the constant speed omega from t = 0 (spin_up_time=0)
    "helicoseir": SceneIO(
        (),
        variables=(
            Var("shaft_speed", "rad/s", "angular speed of the shaft about z",
                start=0.0, min=-1e3, max=1e3),
            Var("EA", "N", "axial stiffness", "EA", tunable=True, min=1e-12),
            Var("EI", "N.m2", "bending stiffness", "EI", tunable=True, min=1e-15),
            Var("mu", "kg/m", "mass per length", "mu", tunable=True, min=1e-12),
            Var("gravity", "m/s2", "gravitational acceleration along -z", "gravity",
                tunable=True, min=0.0),
            Var("eta", "s", "Kelvin-Voigt retardation time", "eta", tunable=True,
                min=0.0),
        ),
        roles=(
            FrameRate("shaft_speed"),
            Load("gravity"),
            ElementScale("EA", ("EA",)),
            ElementScale("EI", ("EI",)),
            MassScale("mu"),
            KelvinVoigt("eta"),
        ),
        outputs=(
            Out("free_end_x", "m", "free end x, inertial frame", "inertial_x",
                ("free_end_x", "free_end_y")),
            Out("free_end_y", "m", "free end y, inertial frame", "inertial_y",
                ("free_end_x", "free_end_y")),
            Out("free_end_z", "m", "free end z (vertical, up)", "scene", ("free_end_z",)),
            Out("free_end_radius", "m", "distance of the free end from the axis",
                "radius", ("free_end_x", "free_end_y")),
            Out("shaft_torque", "N.m", "torque the shaft delivers to the chain about z",
                "axial_torque"),
            Out("shaft_angle", "rad", "shaft angle (integral of shaft_speed)", "angle"),
            Out("top_force_x", "N", "force of the attachment on the chain, inertial x",
                "reaction", (0, 0, "inertial")),
            Out("top_force_y", "N", "force of the attachment on the chain, inertial y",
                "reaction", (0, 1, "inertial")),
            Out("top_force_z", "N", "force of the attachment on the chain, z",
                "reaction", (0, 2, "")),
        ),
        build={"n_elements": 4},
        fixed={"model": "3d_rotating", "drive": "attachment", "omega": 0.0,
               "spin_up_time": 0.0, "spin_up_start": 0.0, "eta": 0.0, "drag": 0.0},
        check_options={"omega": ("shaft_speed", 4.7)},
        native={"shaft_speed": "omega"},
        native_names={"free_end_x": "free_end_x_inertial",
                      "free_end_y": "free_end_y_inertial"},
        stop_time=2.0,
        description="Helicoseir chain in the shaft frame",
        torque=TorqueDrive(
            "shaft_speed",
            Var("drive_torque", "N.m", "torque applied to the shaft about z",
                start=0.0),
            Var("shaft_inertia", "kg.m2", "shaft inertia about z", start=0.05,
                tunable=True, min=1e-12),
            Out("shaft_speed", "rad/s", "angular speed of the shaft", "rate"),
        ),
    ),
    # the strip in the hub frame, the hub speed its rate; native comparison: ancf
    # simulate rotating_strip at the constant speed omega from t = 0
    "rotating_strip": SceneIO(
        (),
        variables=(
            Var("hub_speed", "rad/s", "angular speed of the hub about z", start=0.0,
                min=-1e3, max=1e3),
            Var("E", "Pa", "Young's modulus", "E", tunable=True, min=1e-12),
            Var("density", "kg/m3", "mass density", "density", tunable=True, min=1e-12),
            Var("gravity", "m/s2", "gravitational acceleration along -z", "gravity",
                tunable=True, min=0.0),
            Var("zeta1", "1", "damping ratio of mode 1 (Rayleigh)", "zeta1",
                tunable=True, min=0.0),
            Var("zeta2", "1", "damping ratio of mode 2 (Rayleigh)", "zeta2",
                tunable=True, min=0.0),
        ),
        roles=(
            FrameRate("hub_speed"),
            Load("gravity"),
            ElementScale("E", ("EA", "EI2", "EI3", "GJ")),
            MassScale("density", ("rhoIp",)),
            Rayleigh("zeta1", "zeta2", stiffness="E"),
        ),
        outputs=(
            Out("tip_x", "m", "tip x in the hub frame (radial)", "scene", ("tip_x",)),
            Out("tip_y", "m", "tip y in the hub frame (tangential)", "scene", ("tip_y",)),
            Out("tip_z", "m", "tip z (vertical, up)", "scene", ("tip_z",)),
            Out("tip_twist", "rad", "twist angle of the tip section", "scene",
                ("tip_twist",)),
            Out("tip_x_inertial", "m", "tip x in the inertial frame", "inertial_x",
                ("tip_x", "tip_y")),
            Out("tip_y_inertial", "m", "tip y in the inertial frame", "inertial_y",
                ("tip_x", "tip_y")),
            Out("hub_angle", "rad", "hub angle (integral of hub_speed)", "angle"),
            Out("hub_torque", "N.m", "torque the hub delivers to the strip about z",
                "axial_torque"),
        ),
        build={"n_elements": 4},
        fixed={"omega": 0.0, "spin_up_time": 0.0, "zeta1": 0.0, "zeta2": 0.0},
        check_options={"omega": ("hub_speed", 5 * 2 * 3.141592653589793 / 60)},
        native={"hub_speed": "omega"},
        # the native Python Newton fails on this start at t = 0.73 s (4 elements)
        stop_time=0.5,
        description="Rotating paper strip in the hub frame",
    ),
    # the ANCF stepped beam on its servo shaker table (base=servo): the commanded
    # displacement is the servo's command; native comparison: the same scene at the
    # constant command `displacement` (build option)
    "stepped_beam": SceneIO(
        (),
        variables=(
            Var("base_displacement", "m", "commanded shaker displacement (y)",
                start=0.0, min=-1.0, max=1.0),
            Var("E", "Pa", "Young's modulus", "E", tunable=True, min=1e-12),
            Var("gravity", "m/s2", "gravitational acceleration along -y", "gravity",
                tunable=True, min=0.0),
            Var("zeta1", "1", "damping ratio of mode 1 (Rayleigh)", "zeta1",
                tunable=True, min=0.0),
            Var("zeta2", "1", "damping ratio of mode 2 (Rayleigh)", "zeta2",
                tunable=True, min=0.0),
            Var("servo_stiffness", "N/m", "shaker servo stiffness",
                "info:servo_stiffness", tunable=True, min=0.0),
            Var("servo_damping", "N.s/m", "shaker servo damping",
                "info:servo_damping", tunable=True, min=0.0),
        ),
        roles=(
            ElementScale("E", ("EA", "EI")),
            Load("gravity"),
            Rayleigh("zeta1", "zeta2", stiffness="E"),
            Servo("base_displacement", "servo_stiffness", "servo_damping"),
        ),
        outputs=(
            Out("tip_x", "m", "tip position x", "scene", ("tip_x",)),
            Out("tip_y", "m", "tip position y (gravity along -y)", "scene", ("tip_y",)),
            Out("base_y", "m", "shaker table (clamp) position y", "scene", ("base_y",)),
            Out("base_force", "N", "force the shaker servo delivers (y)", "servo_force"),
        ),
        build={"n_elements_thin": 3},
        fixed={"model": "ancf", "base": "servo", "base_excitation": "none",
               "zeta1": 0.0, "zeta2": 0.0, "base_command": 0.0, "servo_scale": 0.0},
        check_options={"displacement": ("base_displacement", 1e-3)},
        native={"base_displacement": "base_command"},
        description="Stepped cantilever (ANCF) on a servo shaker table",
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

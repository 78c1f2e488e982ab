"""Assembles a board scene: the room, one board, the ball, the human's hand and the MICO.

The board files in ``assets/mjcf/`` (``walled.xml``, ``open.xml``) include the room, the
ball and the hand. This module attaches the MICO (``robots/mico/mico.xml``, names prefixed
``mico/``) at the world origin, places the board so that its ``robot_grip`` site sits
exactly at the arm's tool frame in the grip pose :data:`Q_GRIP`, and adds:

* a 10 g wrist body ``mico/grip`` at ``attachment_site`` carrying the 3-D force sensor
  ``grip_force`` (the wrench between the grip and the arm, what a wrist F/T sensor reads);
* two soft welds: ``robot_grip`` (grip site to board) and ``human_grip`` (hand to board).
  The board is a free body held only by these welds, so its tilt comes out of the physics
  of both holders;
* a ``home`` keyframe: arm at :data:`Q_GRIP`, board level, ball at the pivots' midpoint,
  hand at the human pivot.
"""

from __future__ import annotations

import copy
import functools

import mujoco
import numpy as np

from assets import MJCF_DIR
from control.board import BoardInfo
from robots.mico import MICO_XML
from twin.errors import AssetError, UnknownNameError

BOARDS: tuple[str, ...] = ("walled", "open")
ARM_PREFIX = "mico/"

# Grip pose of the arm [rad]: the tool 0.50 m in front of the base (+y) and 0.30 m above
# it, approach axis (tool z) along +y and the fingers' spread axis (tool x) vertical, as when clamping a level board's edge (found with mink; see
# scripts/find_grip_pose.py).
Q_GRIP = np.array([1.84578328, 3.88680809, 1.15303792, 3.04325158, 1.39426518, 1.05749242])

# Weld softness (MuJoCo solref: time constant [s], damping ratio). The robot's grip is a
# stiff clamp behind the arm's own servo compliance; the human's stands in for a person's
# arm, chosen so that the two holders have comparable authority over the board (the
# paper's simulation had two robots): against a robot holding still, a human command of
# 10 deg tilts the board about 3.8 deg in roll and 5.6 deg in pitch.
ROBOT_GRIP_SOLREF = (0.01, 1.0)
HUMAN_GRIP_SOLREF = (0.025, 1.0)
HUMAN_GRIP_TORQUESCALE = 1.0
ARM_GRAVCOMP = True


def check_board(board: str) -> str:
    if board not in BOARDS:
        raise UnknownNameError("board", board, BOARDS)
    return board


def _load_spec(path) -> mujoco.MjSpec:
    if not path.is_file():
        raise AssetError(f"MJCF file {str(path)!r} is missing; reinstall the package.")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except (ValueError, mujoco.FatalError) as exc:
        raise AssetError(f"MJCF file {str(path)!r} does not parse: {exc}") from exc


def _tool_pose(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """FK of the bare arm: attachment_site pose (position [m], rotation) at q [rad]."""
    model = mujoco.MjModel.from_xml_path(str(MICO_XML))
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    site = data.site("attachment_site")
    return site.xpos.copy(), site.xmat.reshape(3, 3).copy()


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R.reshape(-1))
    return q


def build_spec(board: str) -> tuple[mujoco.MjSpec, BoardInfo]:
    """The scene of ``board`` as an :class:`mujoco.MjSpec`, with its :class:`BoardInfo`."""
    check_board(board)
    path = MJCF_DIR / f"{board}.xml"
    spec = _load_spec(path)
    arm = _load_spec(MICO_XML)
    _check_board_spec(spec, path)

    p_world_tool, R_world_tool = _tool_pose(Q_GRIP)
    board_body = spec.body("board")
    site_robot = spec.site("robot_grip")
    site_human = spec.site("human_grip")
    p_board_robot_grip = np.array(site_robot.pos, dtype=float)
    # The board is level at zero angles, so the grip frame in the board frame is the tool
    # orientation in the world frame.
    site_robot.quat = _quat(R_world_tool)
    p_world_board = p_world_tool - p_board_robot_grip
    board_body.pos = p_world_board

    if ARM_GRAVCOMP:
        for body in arm.bodies:
            body.gravcomp = 1.0
    mount = spec.worldbody.add_frame(pos=[0, 0, 0])
    spec.attach(arm, frame=mount, prefix=ARM_PREFIX)
    tool_site = spec.site(ARM_PREFIX + "attachment_site")
    link6 = tool_site.parent
    grip = link6.add_body(name=ARM_PREFIX + "grip", pos=tool_site.pos, quat=tool_site.quat)
    grip.mass = 0.01
    grip.inertia = [1e-6, 1e-6, 1e-6]
    grip.explicitinertial = True
    grip.add_site(name=ARM_PREFIX + "grip_site", size=[0.006, 0, 0], group=4)
    for link in ("link_4", "link_5", "link_6", "grip"):
        spec.add_exclude(bodyname1=ARM_PREFIX + link, bodyname2="board")

    for name, name1, solref in (
        ("robot_grip", ARM_PREFIX + "grip_site", ROBOT_GRIP_SOLREF),
        ("human_grip", "hand_grip", HUMAN_GRIP_SOLREF),
    ):
        spec.add_equality(
            name=name,
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            name1=name1,
            name2=name,
            solref=list(solref),
        )
    for name, kind in (("grip_force", mujoco.mjtSensor.mjSENS_FORCE), ("grip_torque", mujoco.mjtSensor.mjSENS_TORQUE)):
        spec.add_sensor(
            name=name, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=ARM_PREFIX + "grip_site"
        )

    numeric = {n.name: np.array(n.data, dtype=float) for n in spec.numerics}
    ball_geom = spec.geom("ball")
    info = BoardInfo(
        name=board,
        p_world_board=np.array(p_world_board),
        p_board_robot_grip=p_board_robot_grip,
        R_board_robot_grip=R_world_tool,
        p_board_human_grip=np.array(site_human.pos, dtype=float),
        p_board_ball_start=np.array(spec.site("ball_start").pos, dtype=float),
        ball_extent=numeric["ball_extent"].reshape(2, 2),
        plate_extent=numeric["plate_extent"].reshape(2, 2),
        ball_radius=float(ball_geom.size[0]),
    )
    _add_home_key(spec, info, path)
    return spec, info


# What a board file must name (the board frame, its holders' pivots, the ball's start).
BOARD_SITES: tuple[str, ...] = ("robot_grip", "human_grip", "ball_start")
# Custom numerics: [x_min, x_max, y_min, y_max] [m] in the board frame.
BOARD_NUMERICS: tuple[str, ...] = ("ball_extent", "plate_extent")


def _check_board_spec(spec: mujoco.MjSpec, path) -> None:
    """Raises AssetError naming ``path``, the element and what is valid, for a board file
    that parses but lacks what the scene is built from."""
    where = f"MJCF file {str(path)!r}"
    board = spec.body("board")
    if board is None:
        raise AssetError(f"{where} has no body 'board'; a board file holds the board as <body name=\"board\">.")
    if not any(j.name == "board" and j.type == mujoco.mjtJoint.mjJNT_FREE for j in board.joints):
        raise AssetError(
            f"{where}: body 'board' has no free joint 'board'; the board must be free "
            "(<freejoint name=\"board\"/>), held only by the two grips' welds."
        )
    for name in BOARD_SITES:
        if spec.site(name) is None:
            raise AssetError(
                f"{where} has no site {name!r}; a board file needs the sites {', '.join(BOARD_SITES)}."
            )
    numerics = {n.name: n for n in spec.numerics}
    for name in BOARD_NUMERICS:
        if name not in numerics:
            raise AssetError(
                f"{where} has no <numeric name={name!r}>; a board file needs {', '.join(BOARD_NUMERICS)}, "
                "each x_min x_max y_min y_max [m] in the board frame."
            )
        data = np.array(numerics[name].data, dtype=float)
        if data.shape != (4,) or not np.all(np.isfinite(data)) or not (data[0] < data[1] and data[2] < data[3]):
            raise AssetError(
                f"{where}: <numeric name={name!r}> holds {data.tolist()}; valid: four finite numbers "
                "x_min x_max y_min y_max [m] with min < max."
            )
    if spec.geom("ball") is None or spec.joint("ball") is None:
        raise AssetError(f"{where} has no geom 'ball' with its free joint 'ball'; include ball.xml.")


def _compile(spec: mujoco.MjSpec, path) -> mujoco.MjModel:
    try:
        return spec.compile()
    except (ValueError, mujoco.FatalError) as exc:
        # MuJoCo's message spans lines ("Error: ...", "Element name ..., line N").
        reason = "; ".join(line.strip().removeprefix("Error: ") for line in str(exc).splitlines() if line.strip())
        raise AssetError(
            f"The scene of MJCF file {str(path)!r} does not compile: {reason}. Valid: positive sizes, "
            "texture and mesh files that exist, names that resolve."
        ) from exc


def _add_home_key(spec: mujoco.MjSpec, info: BoardInfo, path) -> None:
    for key in list(spec.keys):
        spec.delete(key)
    model = _compile(spec, path)
    qpos = model.qpos0.copy()
    ball_qadr = model.jnt_qposadr[model.joint("ball").id]
    board_qadr = model.jnt_qposadr[model.joint("board").id]
    qpos[board_qadr : board_qadr + 3] = info.p_world_board
    qpos[board_qadr + 3 : board_qadr + 7] = [1, 0, 0, 0]
    ball = info.p_world_board + info.p_board_ball_start + [0, 0, info.ball_radius]
    qpos[ball_qadr : ball_qadr + 3] = ball
    qpos[ball_qadr + 3 : ball_qadr + 7] = [1, 0, 0, 0]
    for i in range(6):
        jid = model.joint(f"{ARM_PREFIX}joint_{i + 1}").id
        qpos[model.jnt_qposadr[jid]] = Q_GRIP[i]
    ctrl = np.zeros(model.nu)
    for i in range(6):
        ctrl[model.actuator(f"{ARM_PREFIX}actuator_{i + 1}").id] = Q_GRIP[i]
    spec.add_key(
        name="home",
        qpos=qpos,
        ctrl=ctrl,
        mpos=info.p_world_board + info.p_board_human_grip,
        mquat=[1, 0, 0, 0],
    )


@functools.lru_cache(maxsize=None)
def _compiled(board: str) -> tuple[mujoco.MjModel, BoardInfo]:
    spec, info = build_spec(board)
    return _compile(spec, MJCF_DIR / f"{board}.xml"), info


def load_model(board: str) -> tuple[mujoco.MjModel, BoardInfo]:
    """A fresh compiled model of the ``board`` scene and its :class:`BoardInfo`.

    The scene is compiled once per process; each call returns an independent copy.
    """
    model, info = _compiled(check_board(board))
    return copy.copy(model), info

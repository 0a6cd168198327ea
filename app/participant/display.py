"""The participant display: what the person at the robot sees (separate viser server, no controls).

A top-down view of the wrist's joint space: flexion/extension (FE) to the right, radial/ulnar
deviation (RU) up, in degrees, with the joint limits drawn; pronation/supination (PS) as a
second view, a horizontal gauge under the plane. Drawn: the correct trajectory ξ(θ*) and the
point the robot should be at now (green), the robot's current position and its recent trail
(blue), optionally the robot's current learned trajectory ξ(θ) (orange, off by default as in the
paper). On the twin, two drag handles pull the simulated participant's hand (virtual spring): the
FE-RU arrows push FE and RU, the PS arrow pushes PS; a joint whose handle is not held gets no
push, and that handle follows the robot.

The display never builds experimenter controls: its server has no GUI but a status line, the
share button hidden and the share-tunnel request handler removed (docs/design.md §3).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

from hardware.realtime.status import ControllerStatus, State

#: scene units per degree: the FE-RU plane spans about ±0.9 scene units
UNIT = 0.01
RAD = 180.0 / math.pi * UNIT  # scene units per radian
PS_ROW = -0.62  # y of the PS gauge (below the RU lower limit, -42° → -0.42)
PS_SCALE = 0.7  # the PS gauge's ±86° drawn as wide as the FE axis
LEARNED_HZ = 5.0

GREEN = (22, 163, 74)
BLUE = (37, 99, 235)
LIGHT_BLUE = (147, 180, 250)
ORANGE = (234, 88, 12)
GREY = (120, 120, 120)

MESSAGES = {
    State.IDLE: "Please wait: the experimenter will start the next trial.",
    State.RAMP: "Get ready: the robot is starting to move.",
    State.RUNNING: "Follow the green point. Push the robot where it should go.",
    State.DONE: "Trial finished. Please wait.",
    State.SAFE: "The robot is stopped. Please wait for the experimenter.",
    State.FAULT: "The robot is stopped. Please wait for the experimenter.",
}


LEGEND = (
    "<span style='color:#16a34a'>●</span> where the robot should be now<br>"
    "<span style='color:#16a34a'>━</span> the correct trajectory<br>"
    "<span style='color:#2563eb'>●</span> the robot, "
    "<span style='color:#93b4fa'>━</span> where it just was"
)
LEGEND_LEARNED = LEGEND + "<br><span style='color:#ea580c'>━</span> what the robot has learned"
HANDLE_HINT = "<br><br>Drag the arrows at the robot to push it."


@dataclass
class Frame:
    """One display update: the newest sample and the recent trail (SI units, rad)."""

    t: float
    q: np.ndarray  # (3,) PS, FE, RU
    xi_star: np.ndarray  # (6,) the correct state now
    theta: np.ndarray  # (m,) the robot's current θ
    trail: np.ndarray  # (N, 3) recent q, oldest first
    state: State  # the controller's state
    interacting: bool = False


def plane(q: np.ndarray) -> np.ndarray:
    """Joint angles (PS, FE, RU) in rad → the FE-RU plane point in scene units (z = 0)."""
    q = np.asarray(q, dtype=float)
    return np.stack([q[..., 1] * RAD, q[..., 2] * RAD, np.zeros(q.shape[:-1])], axis=-1)


def gauge(ps: float) -> np.ndarray:
    """A PS angle (rad) → its point on the PS gauge."""
    return np.array([ps * RAD * PS_SCALE, PS_ROW, 0.0])


def polyline(points: np.ndarray, closed: bool = False) -> np.ndarray:
    """(N, 3) points → (N-1, 2, 3) line segments (N if closed)."""
    ends = np.roll(points, -1, axis=0) if closed else points[1:]
    start = points if closed else points[:-1]
    return np.stack([start, ends], axis=1).astype(np.float32)


def handle_angles(plane_xy, ps_x: float, plane_held: bool, ps_held: bool) -> np.ndarray:
    """The handles' scene positions → the joint angles (rad, PS/FE/RU) they pull the hand to;
    NaN for a joint whose handle is not held (the hand pushes that joint not at all)."""
    nan = math.nan
    return np.array([ps_x / (RAD * PS_SCALE) if ps_held else nan,
                     plane_xy[0] / RAD if plane_held else nan,
                     plane_xy[1] / RAD if plane_held else nan])


def trajectory_curve(family, theta: np.ndarray, n: int = 240) -> tuple[np.ndarray, np.ndarray]:
    """One period of ξ(θ, ·) of the wrist family: (FE-RU points (n, 3), PS angles (n,))."""
    theta = np.asarray(theta, dtype=float)
    rate = abs(theta[family.rate_index]) if family.rate_index is not None else 1.0
    period = 2.0 * math.pi / max(rate, 1e-3)
    xi = family.sample(theta, np.linspace(0.0, period, n, endpoint=False))
    q = xi[:, : family.n_joints]
    return plane(q), q[:, 0]


class ParticipantDisplay:
    """Builds the participant's scene on ``server`` and updates it from frames.

    ``on_handle(q)`` is called with the handles' joint positions (rad, PS/FE/RU; NaN for the
    joints of a handle not held, ``handle_angles``) while the participant drags one, and with
    None when they let go of both; pass None to draw no handle.
    ``root`` puts the whole scene under one frame of that name (the console's live mirror and
    its trial review share a server: each can be shown alone, ``visible``); ``learned_hz`` None
    redraws the learned trajectory on every update (a review's scrubber).
    """

    def __init__(self, server: viser.ViserServer, *, limits=None,
                 on_handle: Callable[[np.ndarray | None], None] | None = None,
                 trail_points: int = 120, panel: bool = True, root: str = "",
                 learned_hz: float | None = LEARNED_HZ, visible: bool = True):
        self.server = server
        self.root = root
        self._root_frame = (server.scene.add_frame(root, show_axes=False, visible=visible)
                            if root else None)
        self._learned_period = 0.0 if learned_hz is None else 1.0 / learned_hz
        self._lock = threading.Lock()
        self._on_handle = on_handle
        self._dragging: set[int] = set()
        self._show_learned = False
        self._family = None
        self._trail_points = trail_points
        self._message = None
        self._learned_at = 0.0
        self._build_camera()
        self._build_static(limits)
        self._build_dynamic()
        self.status = self.legend = None
        if panel:
            server.gui.set_panel_label("Participant")
            self.status = server.gui.add_markdown(f"### {MESSAGES[State.IDLE]}")
            self.legend = server.gui.add_markdown(
                LEGEND + (HANDLE_HINT if on_handle is not None else ""))

    # -- building ---------------------------------------------------------------------------
    def _build_camera(self) -> None:
        cam = self.server.initial_camera
        cam.look_at = (0.0, -0.08, 0.0)
        cam.position = (0.0, -0.08, 1.9)
        cam.up = (0.0, 1.0, 0.0)
        cam.fov = 50.0 * math.pi / 180.0
        self.server.scene.set_up_direction("+y")

    def _build_static(self, limits) -> None:
        scene, r = self.server.scene, self.root
        if limits is not None:
            q_min, q_max = np.asarray(limits.q_min), np.asarray(limits.q_max)
        else:  # the OpenWrist's limits (docs/design.md §4)
            q_min = np.radians([-86.1123, -63.2490, -42.0321])
            q_max = np.radians([86.1123, 68.2490, 30.9087])
        fe0, fe1 = q_min[1] * RAD, q_max[1] * RAD
        ru0, ru1 = q_min[2] * RAD, q_max[2] * RAD
        # a 10° grid clipped to the joint limits
        grid = [[[x, ru0, 0], [x, ru1, 0]] for x in np.arange(-60, 61, 10) * UNIT
                if fe0 < x < fe1]
        grid += [[[fe0, y, 0], [fe1, y, 0]] for y in np.arange(-40, 31, 10) * UNIT
                 if ru0 < y < ru1]
        scene.add_line_segments(f"{r}/grid", np.array(grid, np.float32), (225, 225, 225),
                                thickness=1.0, thickness_units="screen")
        box = np.array([[fe0, ru0, 0], [fe1, ru0, 0], [fe1, ru1, 0], [fe0, ru1, 0]])
        scene.add_line_segments(f"{r}/limits", polyline(box, closed=True), GREY,
                                thickness=2.0, thickness_units="screen")
        # axes through the neutral posture
        axes = np.array([[[fe0, 0, 0], [fe1, 0, 0]], [[0, ru0, 0], [0, ru1, 0]]], np.float32)
        scene.add_line_segments(f"{r}/axes", axes, (170, 170, 170), thickness=1.0,
                                thickness_units="screen")
        for deg in range(-60, 61, 20):
            scene.add_label(f"{r}/ticks/fe{deg}", f"{deg}°", position=(deg * UNIT, ru0 - 0.02, 0),
                            anchor="top-center", font_screen_scale=0.8)
        for deg in (-40, -20, 0, 20):
            scene.add_label(f"{r}/ticks/ru{deg}", f"{deg}°", position=(fe0 - 0.02, deg * UNIT, 0),
                            anchor="center-right", font_screen_scale=0.8)
        scene.add_label(f"{r}/ticks/fe", "FE: flexion / extension (°)", position=(0, ru0 - 0.07, 0),
                        anchor="top-center")
        scene.add_label(f"{r}/ticks/ru", "RU: radial / ulnar deviation (°)",
                        position=(fe0 - 0.02, ru1 + 0.04, 0), anchor="bottom-left")
        # the PS gauge
        ps0, ps1 = gauge(q_min[0])[0], gauge(q_max[0])[0]
        scene.add_line_segments(f"{r}/ps/bar", np.array([[[ps0, PS_ROW, 0], [ps1, PS_ROW, 0]]],
                                                    np.float32), GREY, thickness=3.0,
                                thickness_units="screen")
        for deg in range(-80, 81, 40):
            x = deg * UNIT * PS_SCALE
            scene.add_line_segments(f"{r}/ps/tick{deg}",
                                    np.array([[[x, PS_ROW - 0.015, 0], [x, PS_ROW + 0.015, 0]]],
                                             np.float32), GREY, thickness=1.5,
                                    thickness_units="screen")
            scene.add_label(f"{r}/ps/label{deg}", f"{deg}°", position=(x, PS_ROW - 0.025, 0),
                            anchor="top-center", font_screen_scale=0.8)
        scene.add_label(f"{r}/ps/name", "PS: pronation / supination (°)",
                        position=(0, PS_ROW - 0.07, 0), anchor="top-center")

    def _build_dynamic(self) -> None:
        scene, r = self.server.scene, self.root
        empty = np.zeros((2, 2, 3), np.float32)
        self.correct = scene.add_line_segments(f"{r}/correct", empty, GREEN, thickness=4.0,
                                               thickness_units="screen", visible=False)
        self.learned = scene.add_line_segments(f"{r}/learned", empty, ORANGE, thickness=2.5,
                                               thickness_units="screen", visible=False)
        self.trail = scene.add_line_segments(
            f"{r}/trail", np.zeros((self._trail_points - 1, 2, 3), np.float32), LIGHT_BLUE,
            thickness=5.0, thickness_units="screen", visible=False)
        self.target = scene.add_icosphere(f"{r}/target", radius=0.032, color=GREEN, visible=False)
        self.robot = scene.add_icosphere(f"{r}/robot", radius=0.026, color=BLUE)
        self.ps_target = scene.add_icosphere(f"{r}/ps/target", radius=0.024, color=GREEN,
                                             position=gauge(0.0), visible=False)
        self.ps_robot = scene.add_icosphere(f"{r}/ps/robot", radius=0.02, color=BLUE,
                                            position=gauge(0.0))
        self.handle = self.ps_handle = None
        if self._on_handle is not None:
            self.handle = scene.add_transform_controls(
                f"{r}/handle", scale=0.2, active_axes=(True, True, False), disable_rotations=True,
                depth_test=False, line_width=3.0)
            self.ps_handle = scene.add_transform_controls(
                f"{r}/ps/handle", scale=0.14, active_axes=(True, False, False),
                disable_rotations=True, disable_sliders=True, depth_test=False,
                position=gauge(0.0), line_width=3.0)
            self.handle.on_update(self._handle_moved)
            self.ps_handle.on_update(self._handle_moved)

    # -- the drag handle ---------------------------------------------------------------------
    def _handle_moved(self, event) -> None:
        key = id(event.target)
        with self._lock:
            if event.phase == "end":
                self._dragging.discard(key)
            else:
                self._dragging.add(key)
            held = set(self._dragging)
        if not held:
            self._on_handle(None)
            return
        self._on_handle(handle_angles(self.handle.position, self.ps_handle.position[0],
                                      id(self.handle) in held, id(self.ps_handle) in held))

    @property
    def visible(self) -> bool:
        return self._root_frame is None or self._root_frame.visible

    @visible.setter
    def visible(self, on: bool) -> None:
        """Show or hide the whole scene (only a display with a ``root``)."""
        if self._root_frame is None:
            raise ValueError("a display without a root frame is always shown")
        self._root_frame.visible = bool(on)

    @property
    def dragging(self) -> bool:
        with self._lock:
            return bool(self._dragging)

    # -- trial and updates -------------------------------------------------------------------
    def set_trial(self, family, theta_star) -> None:
        """Draw a new trial's correct trajectory (None: no trial, hide the trial's marks)."""
        with self._lock:
            self._family = family
        with self.server.atomic():
            if family is None:
                for h in (self.correct, self.learned, self.target, self.ps_target, self.trail):
                    h.visible = False
                return
            points, _ = trajectory_curve(family, theta_star)
            self.correct.points = polyline(points, closed=True)
            self.correct.visible = True
            self.learned.visible = self._show_learned

    def show_learned(self, on: bool) -> None:
        """Show or hide the robot's current learned trajectory (off by default, as in the paper)."""
        with self._lock:
            self._show_learned = bool(on)
            family = self._family
        self.learned.visible = bool(on) and family is not None
        if self.legend is not None:
            self.legend.content = (LEGEND_LEARNED if on else LEGEND) + (
                HANDLE_HINT if self.handle is not None else "")

    @staticmethod
    def message_for(status: ControllerStatus) -> str:
        """The participant's line for the controller's state."""
        return MESSAGES[status.state]

    def set_message(self, text: str) -> None:
        if self.status is None or text == self._message:
            return
        self._message = text
        self.status.content = f"### {text}"

    def update(self, frame: Frame) -> None:
        """Move the markers to ``frame`` (called by the publisher at ≥ 30 Hz); the learned
        trajectory, when shown, is redrawn at most ``LEARNED_HZ`` times a second."""
        with self._lock:
            family, show_learned = self._family, self._show_learned
        in_trial = family is not None
        robot = plane(frame.q)
        trail = frame.trail
        with self.server.atomic():
            self.robot.position = robot
            self.ps_robot.position = gauge(frame.q[0])
            if len(trail) >= 2 and in_trial:
                pts = plane(trail)
                if len(pts) < self._trail_points:  # pad at the old end: same shape every time
                    pad = np.repeat(pts[:1], self._trail_points - len(pts), axis=0)
                    pts = np.concatenate([pad, pts])
                self.trail.points = polyline(pts[-self._trail_points:])
                self.trail.visible = True
            if in_trial:
                self.target.position = plane(frame.xi_star[:3])
                self.ps_target.position = gauge(frame.xi_star[0])
                self.target.visible = self.ps_target.visible = True
                now = time.monotonic()
                if show_learned and now - self._learned_at >= self._learned_period:
                    self._learned_at = now
                    points, _ = trajectory_curve(family, frame.theta)
                    self.learned.points = polyline(points, closed=True)
                    self.learned.visible = True
            if self.handle is not None:  # a handle the participant is not dragging follows
                with self._lock:
                    held = set(self._dragging)
                if id(self.handle) not in held:
                    self.handle.position = robot
                if id(self.ps_handle) not in held:
                    self.ps_handle.position = gauge(frame.q[0])
        self.server.flush()  # send now rather than at the next 1/60 s window

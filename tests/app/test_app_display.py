"""The participant display and its publisher, on a real viser server without a browser."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from app_helpers import free_port

from app.participant.display import RAD, ParticipantDisplay, plane, trajectory_curve
from app.runtime.publisher import Publisher
from app.web.access import participant_access
from app.web.servers import bind
from hardware.control.samples import INTERACTING, sample_dtype
from hardware.realtime.status import ControllerStatus, State
from lqrl.trajectories import WristFamily


@pytest.fixture(scope="module")
def server():
    port = free_port()
    srv = bind("127.0.0.1", port, "--participant-port", label="test",
               access=participant_access("127.0.0.1", port, print))
    yield srv
    srv.stop()


def _samples(t0, n, theta, dt=1e-3):
    fam = WristFamily()
    out = np.zeros(n, sample_dtype(3, 7))
    for k in range(n):
        t = t0 + k * dt
        out[k]["t"] = t
        out[k]["q"] = fam.state(np.asarray(theta), t)[:3]
        out[k]["xi_star"] = fam.state(np.asarray(theta) * 1.5, t)
        out[k]["theta"] = theta
    return out


def test_plane_is_fe_right_ru_up_in_degrees():
    q = np.radians([10.0, 30.0, -20.0])  # PS, FE, RU
    x, y, z = plane(q)
    assert x == pytest.approx(30.0 * RAD * math.pi / 180)
    assert y == pytest.approx(-20.0 * RAD * math.pi / 180)
    assert z == 0.0


def test_correct_curve_is_one_period_of_the_ellipse():
    theta = np.array([0.5, 0.5, 0.2, 0.0, 0.0, 0.0, 1.0])
    points, ps = trajectory_curve(WristFamily(), theta)
    radius = np.hypot(points[:, 0], points[:, 1]) / RAD
    assert radius == pytest.approx(np.full(len(radius), 0.5), abs=1e-9)
    assert ps == pytest.approx(np.full(len(ps), 0.2))


def test_publisher_moves_the_robot_and_keeps_a_trail(server):
    display = ParticipantDisplay(server, on_handle=None)
    theta = (0.3, 0.2, 0.1, 0.0, 0.0, 0.0, 1.0)
    display.set_trial(WristFamily(), np.array(theta) * 1.5)
    batches = [_samples(1.0 + 0.016 * k, 16, theta) for k in range(5)]
    batches[-1]["flags"][-1] = INTERACTING
    pump = iter(batches + [np.zeros(0, sample_dtype(3, 7))])
    shown = []
    pub = Publisher(lambda: next(pump), lambda: ControllerStatus(state=State.RUNNING),
                    display=lambda f: (display.update(f), shown.append(f)))
    for k in range(6):
        pub.round(k)
    assert len(shown) == 5  # an empty batch publishes nothing new
    newest = batches[-1][-1]
    assert display.robot.position == pytest.approx(plane(newest["q"]).astype(np.float32))
    assert display.target.position == pytest.approx(plane(newest["xi_star"][:3]), abs=1e-6)
    assert shown[-1].interacting and len(shown[-1].trail) == 5
    # a new trial (its clock restarts) starts a new trail
    pump = iter([_samples(0.0, 16, theta)])
    pub.pump = lambda: next(pump)
    pub.round(7)
    assert len(pub.frame.trail) == 1


def test_drag_handle_reports_joint_angles_and_release(server):
    got = []
    display = ParticipantDisplay(server, on_handle=got.append)
    display.handle.position = (0.3, -0.1, 0.0)
    display.ps_handle.position = (0.2, -0.62, 0.0)
    display._handle_moved(SimpleNamespace(phase="start", target=display.handle))
    assert display.dragging
    # only the dragged handle's joints are pulled (PS: NaN, not held)
    assert got[-1] == pytest.approx(np.array([np.nan, 0.3, -0.1]) / RAD, nan_ok=True)
    display._handle_moved(SimpleNamespace(phase="end", target=display.handle))
    assert got[-1] is None and not display.dragging


def test_the_learned_trajectory_is_hidden_unless_the_experimenter_shows_it(server):
    display = ParticipantDisplay(server, on_handle=None)
    theta = np.array([0.3, 0.2, 0.1, 0.0, 0.0, 0.0, 1.0])
    display.set_trial(WristFamily(), theta * 1.5)
    sample = _samples(0.5, 1, tuple(theta))[0]
    frame = Publisher(lambda: None, dict)._frame(np.array([sample]), "running")
    display.update(frame)
    assert not display.learned.visible  # off by default, as in the paper
    display.show_learned(True)
    display.update(frame)
    assert display.learned.visible
    expected, _ = trajectory_curve(WristFamily(), theta)
    assert display.learned.points[:, 0] == pytest.approx(expected.astype(np.float32), abs=1e-6)
    display.show_learned(False)
    assert not display.learned.visible

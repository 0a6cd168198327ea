"""The drag handles → the simulated hand's push: a drag of one handle pushes only its own joints,
and the other handle follows the robot (issue 23, item 3)."""

from types import SimpleNamespace

import numpy as np
import pytest
from app_helpers import free_port

from app.participant.display import (
    PS_SCALE,
    RAD,
    Frame,
    ParticipantDisplay,
    gauge,
    handle_angles,
    plane,
)
from app.web.access import participant_access
from app.web.servers import bind
from hardware.realtime.status import State
from lqrl.errors import InputError
from person.models import VirtualSpringParticipant


@pytest.fixture(scope="module")
def server():
    port = free_port()
    srv = bind("127.0.0.1", port, "--participant-port", label="test",
               access=participant_access("127.0.0.1", port, print))
    yield srv
    srv.stop()


def _frame(q):
    return Frame(t=1.0, q=np.asarray(q, float), xi_star=np.zeros(6), theta=np.zeros(7),
                 trail=np.asarray([q], float), state=State.RUNNING)


def test_handle_angles_leave_the_joints_of_a_handle_not_held_unset():
    q = handle_angles((0.3, -0.1, 0.0), 0.2, plane_held=False, ps_held=True)
    assert q[0] == pytest.approx(0.2 / (RAD * PS_SCALE)) and np.isnan(q[1:]).all()
    q = handle_angles((0.3, -0.1, 0.0), 0.2, plane_held=True, ps_held=False)
    assert np.isnan(q[0]) and q[1:] == pytest.approx(np.array([0.3, -0.1]) / RAD)
    assert np.isfinite(handle_angles((0.3, -0.1, 0.0), 0.2, True, True)).all()


def test_a_ps_drag_pushes_only_ps_and_the_fe_ru_handle_follows_the_robot(server):
    got = []
    display = ParticipantDisplay(server, on_handle=got.append)
    start = np.radians([0.0, 10.0, -5.0])
    display.update(_frame(start))
    display.ps_handle.position = gauge(0.3)
    display._handle_moved(SimpleNamespace(phase="start", target=display.ps_handle))
    # the robot moves on while the PS arrow is held: the FE-RU handle goes with it
    moved = np.radians([5.0, 25.0, 12.0])
    display.update(_frame(moved))
    assert display.handle.position == pytest.approx(plane(moved))
    assert display.ps_handle.position == pytest.approx(gauge(0.3))  # held where it is dragged
    display._handle_moved(SimpleNamespace(phase="update", target=display.ps_handle))
    pulled = got[-1]
    assert pulled[0] == pytest.approx(0.3) and np.isnan(pulled[1:]).all()
    # the simulated hand on those handles pushes PS alone, however FE and RU move
    hand = VirtualSpringParticipant()
    hand.set_handle(pulled)
    x = np.concatenate([moved, [0.0, 1.5, -2.0]])
    u_h = hand.torque(0.0, x, x, x)
    assert u_h[0] > 0.0 and u_h[1] == 0.0 and u_h[2] == 0.0
    display._handle_moved(SimpleNamespace(phase="end", target=display.ps_handle))
    assert got[-1] is None and not display.dragging


def test_the_spring_pulls_every_held_joint_and_refuses_infinite_angles():
    hand = VirtualSpringParticipant(k=10.0, b=0.5, max_torque=2.0)
    x = np.array([0.0, 0.1, 0.0, 0.0, 1.0, 0.0])
    hand.set_handle([np.nan, 0.0, 0.5])  # the FE-RU handle: PS gets nothing
    np.testing.assert_allclose(hand.torque(0.0, x, x, x), [0.0, -1.5, 2.0])
    hand.set_handle([np.nan] * 3)  # no joint held is no handle
    assert hand.handle is None and np.all(hand.torque(0.0, x, x, x) == 0.0)
    with pytest.raises(InputError, match="handle"):
        hand.set_handle([0.0, np.inf, 0.0])


def _ps_push_on_the_twin(handle_fe_ru):
    """A training trial of LQR+L on the OpenWrist twin (serve's robot) with the participant's
    hand on a PS handle 0.4 rad past θ0's c and ``handle_fe_ru`` for FE and RU."""
    import dataclasses

    from hardware.control.controller import run_trial
    from hardware.robots.twin import OpenWristTwin
    from study.protocol import load_protocol

    protocol = load_protocol()
    spec = dataclasses.replace(protocol.trial_spec("lqrl", "training"), duration=4.0, ramp=1.0)
    hand = VirtualSpringParticipant()
    hand.set_handle([spec.theta0[2] + 0.4, *handle_fe_ru])
    samples = run_trial(OpenWristTwin(seed=1, dt=spec.dt), spec, participant=hand)
    return samples, np.asarray(spec.theta0), spec.interaction_threshold


def test_on_the_twin_a_ps_handle_pushes_ps_alone_and_lqrl_learns_only_c():
    samples, theta0, threshold = _ps_push_on_the_twin([np.nan, np.nan])  # FE-RU not held
    u_h = samples["u_h"]
    assert u_h[:, 0].max() > threshold  # PS is pushed
    assert np.abs(u_h[:, 1:]).max() < threshold  # FE and RU are not
    change = samples["theta"][-1] - theta0
    assert change[2] > 0.05 and np.all(np.delete(change, 2) == 0.0), change
    # the FE-RU handle pinned where the drag began (the old display): FE and RU pushed back
    start = samples["q"][0, 1:]
    samples, theta0, threshold = _ps_push_on_the_twin(start)
    assert np.abs(samples["u_h"][:, 1:]).max() > threshold
    assert np.abs(np.delete(samples["theta"][-1] - theta0, 2)).max() > 0.01

"""Robots and the real-time loop: the Robot interface, the OpenWrist on a Quanser Q8-USB, the
simulated twin and the 2-DoF arm of Section 6, simulated participants, the 1 kHz controller and
the safety supervisor."""

"""The robots, all behind one interface (``robot.Robot``): ``openwrist`` (the OpenWrist on a
Quanser Q8-USB, through Quanser's HIL API), ``twin`` (its simulated twin: ``wrist_model``'s
rigid body with the motors, friction, hard stops and encoders), ``owparams`` (the OpenWrist's
numbers), ``sim`` (what simulated robots share; ``LinearJoints``) and ``arm`` (the 2-DoF arm of
Section 6). ``factory.make_robot`` makes one by name ("twin", "openwrist", "linear"): the one
place, for serve's controller and the simulated studies.

May import: ``hardware._compiled`` (their kernels), ``hardware.safety.checks``, ``lqrl``.
"""

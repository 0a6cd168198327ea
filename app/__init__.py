"""What people touch: the ``lqrl-study`` command line, the experimenter console and the
participant display. Nothing imports this package."""

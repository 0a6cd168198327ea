"""The simulated person: how a participant pushes the robot.

- ``models``: the people (ideal, actual, intermittent, realistic, virtual-spring), each a
  ``Participant`` returning the human torque u_h from what the person sees (x, ξ(θ), ξ(θ*)),
  and ``make_participant``, the one place one is made by name ("none", "spring", "realistic");
- ``population``: ``Traits`` and ``POPULATION``, each trait with its source or reason;
- ``kernel``: the realistic person's compiled push (``realistic_torque``), tested equal to
  ``models.realistic_push``.

Where, and why: between ``hardware`` and ``lqrl`` (``hardware → person → lqrl``). The controller
closes the loop through the person (its push acts on the twin inside the tick, compiled or
not), so ``hardware`` imports it; the person knows nothing of robots. The synthetic
questionnaire answers are not here: they read the robot's sample record and the protocol's
items, so they live above both, in ``study.answers``.

May import: ``lqrl`` only.
"""

"""The paper's Section 6 simulations, from the scenarios' runs (``study.scenarios``: best case
6.1, observation model 6.2, hypothesis space 6.3, on the 2-DoF arm): ``summary``, their
numbers as tables, and ``figures``, the paper's figures of them. ``lqrl-study simulate``
(``app.cli.simulate``) runs both; docs/results/section6.md shows the numbers.

May import: the rest of ``analysis`` and the packages below it.
"""

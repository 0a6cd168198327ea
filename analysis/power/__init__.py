"""The power analysis (``lqrl-study power``): how many participants the study needs.

- ``estimate``: where the simulated datasets come from (a design file, a study folder, or
  simulated participants run through ``study``), the settings' checks, and the power of every
  test ``analyze`` reports for each N (``power_analysis``), scaled out on Dask;
- ``anova``: the tests of one measure vectorised over many datasets (checked equal to
  pingouin's);
- ``output``: power.json, power.csv, the curves and the report section.

May import: the rest of ``analysis`` and the packages below it (``study``, ``hardware``,
``person``, ``lqrl``).
"""

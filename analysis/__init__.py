"""From records to results: cost, interaction time, SPARC, repeated-measures statistics,
Cronbach's alpha, the paper's figures and the report.

Where things are:

- ``cost``: the cost of Eqs. 2-3 (loss, total cost, cost so far);
- ``metrics``: the other per-trial measures of Section 7.2 (interaction time, SPARC of the
  speed via ``smoothness``, final parameter error) and Section 6's (corrections, effort);
- ``load``: a study folder's files read into trials and answers, measured per trial;
- ``stats``: Section 7.5's tests, tidy DataFrames in and out (pingouin);
- ``pipeline``: the whole study's analysis (``analyze`` -> ``StudyResults``), Fig. 7's curves;
- ``figures``, ``report``: Fig. 7, Fig. 8, Table 1 and the report folder (results.json);
- ``section6``: Section 6's summaries, tables and figures (``summary``, ``figures``);
- ``power``: the power analysis (``estimate``, ``anova``, ``output``);
- ``labels``: how things are named for people.
"""

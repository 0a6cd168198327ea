"""From records to results: cost, interaction time, SPARC, repeated-measures statistics,
Cronbach's alpha, the paper's figures and the report."""

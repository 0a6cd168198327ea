"""What ``lqrl-study bench`` measures; recorded results live in benchmarks/results/."""

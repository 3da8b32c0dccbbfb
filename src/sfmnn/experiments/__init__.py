"""Experiments: metrics, baselines, the ETH/UCY benchmark and Table I, the goal experiments, figures
and the paper's reproduction. Only the command line imports this floor."""

"""Offline and driving tools: the study, figures, the demo and the benchmarks."""

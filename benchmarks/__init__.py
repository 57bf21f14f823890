"""The benchmarks of quad_attitude_sim, not installed with it: ``make bench`` runs them."""

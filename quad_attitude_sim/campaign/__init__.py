"""Monte Carlo campaigns of the closed loop: sampled vehicles, figures, statistics, replay."""

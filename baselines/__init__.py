"""Reference baselines on Stable-Baselines3: DDPG + HER oracle, vanilla multi-task, geometry-aware multi-task."""

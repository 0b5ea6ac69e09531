"""Learning on top of the core (no ROS): environments, point-cloud encoders, training,
evaluation. Imports torch and Stable-Baselines3, so nodes load it only for learned policies."""

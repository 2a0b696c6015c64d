"""Stand-in for CARLA + SUMO co-simulation: a SUMO grid town, its traffic, and a ray-cast LiDAR.

Knows nothing of nuScenes: it hands plain in-memory key-frame records (`sim.records`) to the
dataset writer in `v2xsim`.
"""

"""Planning: the gait parameters and plan (the paper's trot on diagonal virtual legs and
composite-cycloid swing (8)), the body path, sway, a robot's default gait, the online drive
planner and presets."""

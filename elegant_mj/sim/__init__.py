"""The simulation core: MJCF model builder, dm_control Physics, sensing and reflexes, the compiled
closed loop, calibration, one trial, and a learning run of many trials."""

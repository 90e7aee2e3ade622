"""The simulated rig as its own process (`ards sim arm`): cameras rendered in a mirror process
into shared memory, the calibration files a rig has, the score written at the end."""

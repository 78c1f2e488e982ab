"""The twin's speed figures (the loop, teleop, the ball camera, meshcat), for ``twin bench``."""

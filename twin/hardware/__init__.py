"""The hardware run: the real (or emulated) MICO over CAN, the camera's ball, the twin mirroring them."""

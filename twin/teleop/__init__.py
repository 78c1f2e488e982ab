"""Realtime teleoperation: a person's live input drives the human's edge of the twin's board."""

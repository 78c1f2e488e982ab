"""Episodes in wall-clock time: a person's live input (control.teleop) on the human's edge
of the twin's board (:mod:`twin.realtime.teleop`) and what they are told of it
(:mod:`twin.realtime.episode_status`)."""

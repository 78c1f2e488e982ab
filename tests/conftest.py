import os
import signal

os.environ.setdefault("MUJOCO_GL", "egl")

# A shell that starts the suite as a background job makes it ignore SIGINT, and every command
# a test starts inherits that: the Ctrl-C tests' commands would never see their Ctrl-C. A
# handler (unlike "ignored") is reset to the default in a child at exec.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

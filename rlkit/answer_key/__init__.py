"""Reference solutions of what students write (instructor-only: left out of the student release).

``pg_math``: reward-to-go, GAE, the policy-gradient and PPO losses, the value loss, and the buffer-level
targets that notebooks 02 and 03 hand to :mod:`rlkit.onpolicy`'s trainers. ``hammer_rewards``: the hammer
lab's seven reward terms (notebook 08). ``go2``: the Go2 lab's 48-D observation and its five reward terms
(notebook 09). Shared code takes them through :func:`rlkit.resolve.resolve` only where the caller asks for
them (``"reference"`` in place of a function, or the switch ``RLKIT_REFERENCE_ANSWERS=1``), never as a silent
default; the student release leaves this package out.
"""

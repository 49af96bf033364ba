"""Reference solutions of what students write (instructor-only: left out of the student release).

``pg_math``: reward-to-go, GAE, the policy-gradient and PPO losses, the value loss, and the buffer-level
targets that notebooks 02 and 03 hand to :mod:`rlkit.onpolicy`'s trainers.
"""

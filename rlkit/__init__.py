"""rlkit: the library behind the rlkit deep-RL course.

The package is laid out in the order data flows: ``envs`` (environments and vector envs), the shared core
(``seeding``, ``normalizer``, ``nets``, ``buffers``, ``logger``, ``evaluation``, ``checkpoint``, ``plotting``,
``video``, ``dashboard``), then ``course`` (build, release, self-checks) and ``grading`` (the autograder).
Importing ``rlkit`` is cheap; submodules load torch/mujoco only when used.
"""

__version__ = "0.1.0"

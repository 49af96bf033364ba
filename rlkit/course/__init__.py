"""The course pipeline: solutions/ -> notebooks/ (build), the student bundle (release), self-checks."""

from rlkit.course.selfcheck import checker

__all__ = ["checker"]

"""The offline autograder: fresh kernel per submission, verdicts computed in the grader's own process."""

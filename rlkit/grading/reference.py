"""`rlkit course reference ASSIGNMENT`: reference learning curves, made by grading the solution notebook.

The reference band students are compared with is the solution's own training, run through the same
grader (same probes, same evaluation), on the ``full`` budget's seeds; each file records its provenance.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from rlkit.course.notebook import SOLUTIONS_DIR
from rlkit.grading.runner import GradeOptions, Grader


def make_reference(assignment: str, budget: str = "full") -> list[Path]:
    """Grade solutions/ASSIGNMENT.ipynb and write each training check's curves to data/ with provenance."""
    from rlkit.data import data_path, machine, versions, write_curve

    options = GradeOptions(budget=budget, seed=0, submission_timeout_s=3 * 3600, test_timeout_s=3600)
    grader = Grader(assignment, options)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            sub = Path(tmp) / "solution.ipynb"
            sub.write_bytes((SOLUTIONS_DIR / f"{assignment}.ipynb").read_bytes())
            t0 = time.time()
            record = grader.grade(sub)
    finally:
        grader.close()
    from rlkit.plotting import reference_spec

    written, elsewhere = [], []
    for test in record["tests"]:
        details = test.get("details") or {}
        if test["kind"] != "training" or not details.get("curves") or not details.get("reference"):
            continue
        name, column = reference_spec(details["reference"])
        if column != "eval_return":  # a column of a richer file (e.g. rlkit curves): its own command makes it
            elsewhere.append(f"{test['name']}: its reference {name} ({column}) is made by the command in its "
                             "provenance (data/MANIFEST.json), not here")
            continue
        seconds = test["seconds"] / max(1, len(details["curves"]))
        rows = []
        for seed, curve in details["curves"].items():
            x_max = max(curve["x"]) or 1
            for x, y in zip(curve["x"], curve["y"]):
                # wall time per point assumes a constant step rate within a seed's run
                rows.append({"seed": int(seed), "env_steps": x, "wall_s": round(seconds * x / x_max, 3),
                             "eval_return": y})
        provenance = {"command": f"rlkit course reference {assignment} --budget {budget}",
                      "seeds": sorted(int(s) for s in details["curves"]), "versions": versions(),
                      "machine": machine(), "created": time.strftime("%Y-%m-%d"),
                      "notes": f"{test['name']}: solution notebook graded with budget {budget}; "
                               f"per-seed grader eval returns {details.get('per_seed_returns')}; "
                               f"took {time.time() - t0:.0f} s"}
        write_curve(name, rows, provenance)
        written.append(data_path(name))
    if not written:
        if elsewhere:
            raise SystemExit(f"{assignment}: no reference curve to write here; " + "; ".join(elsewhere))
        failed = [(t["name"], t["status"], t["message"]) for t in record["tests"] if t["kind"] == "training"]
        raise SystemExit(f"{assignment}: no training check wrote a reference curve (solution results: {failed})")
    return written

"""`rlkit course release`: the student bundle is complete, leaks no solution or hidden check, and runs alone."""

import ast
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from rlkit.course import release as release_mod
from rlkit.course.build import outside_solution_text
from rlkit.course.notebook import is_solution, iter_course_notebooks, read_notebook, solution_text
from rlkit.course.release import release

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "solutions"
HIDDEN = ROOT / "rlkit" / "grading" / "hidden"

# Gymnasium-loop idioms that solutions share with the released library (rlkit/evaluation.py, rlkit/video.py).
# They give nothing away; every other solution line found in the bundle is a leak. Add to this set only a
# line that is generic in the same way, never a line that solves an exercise.
# Lines too generic to be anyone's solution: library code may contain them independently.
COMMON_IDIOMS = {"done = terminated or truncated", "action = policy(obs)", "if terminated or truncated:",
                 "with torch.no_grad():", "rng = np.random.default_rng(seed)"}
# What the instructor ships on purpose: the check framework and the public checks. A hidden-check line that
# also appears there (`def verify(results: list[ProbeResult]) -> Outcome:`) is vocabulary, not a secret.
# The modules that define and document the markers (rlkit/course/notebook.py, build.py) name them in code.
MARKER_DEFINITIONS = {"rlkit/course/notebook.py", "rlkit/course/build.py"}
PUBLIC_CHECK_SOURCES = [ROOT / "rlkit" / "course" / "exercise.py", *sorted((ROOT / "rlkit/course/public").glob("*.py"))]


def bundle_texts(bundle: Path) -> dict[Path, str]:
    return {p: p.read_text(encoding="utf-8", errors="ignore") for p in sorted(bundle.rglob("*")) if p.is_file()}


def secret_solution_lines() -> dict[str, list[str]]:
    """Per notebook: the non-trivial lines inside solution regions that appear nowhere public."""
    public = "\n".join(outside_solution_text(read_notebook(p)) for p in iter_course_notebooks(SOLUTIONS))
    out = {}
    for path in iter_course_notebooks(SOLUTIONS):
        nb = read_notebook(path)
        outside = outside_solution_text(nb)
        lines = []
        for cell in nb.cells:
            if cell.cell_type == "code" and is_solution(cell):
                for line in solution_text(cell.source):
                    s = line.strip()
                    if len(s) >= 12 and not s.startswith("#") and s not in outside and s not in public \
                            and s not in COMMON_IDIOMS:
                        lines.append(s)
        out[path.name] = lines
    return out


def _docstring_lines(tree: ast.AST) -> set[int]:
    rows = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                rows.update(range(first.lineno, first.end_lineno + 1))
    return rows


def secret_hidden_lines() -> dict[str, list[str]]:
    """Per hidden module: its distinctive lines (>= 30 chars, no comment, docstring or import)."""
    public = "\n".join(p.read_text(encoding="utf-8") for p in PUBLIC_CHECK_SOURCES)
    out = {}
    for path in sorted(HIDDEN.glob("*.py")):
        src = path.read_text(encoding="utf-8")
        docs = _docstring_lines(ast.parse(src))
        lines = []
        for row, line in enumerate(src.splitlines(), 1):
            s = line.strip()
            if len(s) >= 30 and row not in docs and not s.startswith(("#", "import ", "from ")) and s not in public:
                lines.append(s)
        out[path.name] = lines
    return out


def solution_leaks(bundle: Path) -> list[tuple[str, str]]:
    hits = []
    texts = bundle_texts(bundle)
    for lines in secret_solution_lines().values():
        for line in lines:
            forms = {line, json.dumps(line)[1:-1]}  # as written, and as it sits inside notebook JSON
            hits += [(str(p.relative_to(bundle)), line) for p, t in texts.items() if any(f in t for f in forms)]
    return hits


def hidden_leaks(bundle: Path) -> list[tuple[str, str]]:
    texts = bundle_texts(bundle)
    return [(str(p.relative_to(bundle)), line) for lines in secret_hidden_lines().values() for line in lines
            for p, t in texts.items() if line in t or json.dumps(line)[1:-1] in t]


def bundle_env(bundle: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env["PYTHONPATH"] = str(bundle)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    out = tmp_path_factory.mktemp("release") / "bundle"
    files = release(out)
    return out, files


# ------------------------------------------------------------------ contents


def test_bundle_has_everything_a_student_needs(bundle):
    out, files = bundle
    for name in ("README.md", "bootstrap.py", "pyproject.toml", "requirements.lock", "environment.yml",
                 "tests/test_bundle.py", "rlkit/__init__.py", "rlkit/course/selfcheck.py"):
        assert (out / name).is_file(), name
    for folder in ("notebooks", "rlkit", "data"):
        assert (out / folder).is_dir() and any((out / folder).iterdir()), folder
    assert files == sorted(p for p in out.rglob("*") if p.is_file())
    for name in ("pyproject.toml", "requirements.lock", "environment.yml", "bootstrap.py"):
        assert (out / name).read_bytes() == (ROOT / name).read_bytes(), name
    data = sorted(p.relative_to(ROOT / "data") for p in (ROOT / "data").rglob("*") if p.is_file())
    assert sorted(p.relative_to(out / "data") for p in (out / "data").rglob("*") if p.is_file()) == data


def test_bundle_notebooks_are_the_student_notebooks(bundle):
    out, _ = bundle
    names = sorted(p.name for p in (out / "notebooks").glob("*.ipynb"))
    assert names == sorted(p.name for p in iter_course_notebooks(SOLUTIONS))
    for name in names:  # the same bytes as the committed build
        assert (out / "notebooks" / name).read_bytes() == (ROOT / "notebooks" / name).read_bytes(), name


def test_bundle_public_checks_are_there(bundle):
    out, _ = bundle
    for path in (ROOT / "rlkit/course/public").glob("*.py"):
        assert (out / "rlkit/course/public" / path.name).read_bytes() == path.read_bytes()


def test_release_refuses_a_non_empty_folder(tmp_path):
    target = tmp_path / "busy"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not empty"):
        release(target)
    assert [p.name for p in target.iterdir()] == ["keep.txt"] and (target / "keep.txt").read_text() == "mine"


def test_readme_tells_students_the_two_commands(bundle):
    out, _ = bundle
    text = (out / "README.md").read_text()
    assert "python3 bootstrap.py lab" in text and "python3 bootstrap.py test" in text


def test_readme_describes_the_three_budgets(bundle):
    out, _ = bundle
    text = (out / "README.md").read_text()
    assert "RLKIT_BUDGET" in text and "rlkit/budget.py" in text
    for name in ("`full`", "`grade`", "`smoke`"):
        assert f"| {name}" in text, name
    assert "autograder" in text and "about a minute" in text


def test_bundle_bootstrap_says_what_it_runs_and_quiets_lab(bundle, monkeypatch, capsys, tmp_path):
    out, _ = bundle
    spec = importlib.util.spec_from_file_location("bundle_bootstrap_main", out / "bootstrap.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    calls = []
    monkeypatch.setattr(mod, "ensure_env", lambda: Path("py"))
    monkeypatch.setattr(mod, "run", lambda cmd, **kw: calls.append(cmd) or 0)
    assert mod.main(["test"]) == 0
    assert capsys.readouterr().out.startswith("student bundle: running the setup doctor and the bundle's own tests")
    assert [c[2] for c in calls] == ["rlkit", "pytest"]
    # `bootstrap.py lab` in the bundle writes the same JupyterLab override: no Jupyter news prompt
    monkeypatch.setattr(mod, "VENV", tmp_path)
    monkeypatch.delenv("JUPYTERLAB_DIR", raising=False)
    monkeypatch.setattr(mod.subprocess, "call", lambda cmd, **kw: 0)
    assert mod.main(["lab"]) == 0
    written = tmp_path / "share/jupyter/lab/settings/overrides.d/rlkit.json"
    assert '"fetchNews": "false"' in written.read_text()


def test_bundle_bootstrap_runs_setup_checks_only(bundle):
    out, _ = bundle
    spec = importlib.util.spec_from_file_location("bundle_bootstrap", out / "bootstrap.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    cmds = mod.test_commands(Path("py"))
    assert ["py", "-m", "rlkit", "doctor"] in cmds
    assert any(c[:4] == ["py", "-m", "pytest", "tests"] for c in cmds)
    assert not any("solutions" in arg or arg == "course" for c in cmds for arg in c), cmds


# ------------------------------------------------------------------ nothing secret reaches students


def test_no_solution_line_in_the_bundle(bundle):
    secrets = secret_solution_lines()
    assert all(secrets.values()) and sum(map(len, secrets.values())) >= 30, secrets  # there is something to find
    assert solution_leaks(bundle[0]) == []


def test_no_hidden_check_in_the_bundle(bundle):
    out, files = bundle
    assert not (out / "rlkit" / "grading" / "hidden").exists()
    assert not [p for p in files if "hidden" in p.relative_to(out).parts]
    secrets = secret_hidden_lines()
    assert sum(len(v) for v in secrets.values()) >= 50, secrets
    assert hidden_leaks(out) == []


def instructor_only_modules() -> list[Path]:
    """Modules of the repo's rlkit whose docstring opens by declaring them instructor-only."""
    found = []
    for path in sorted((ROOT / "rlkit").rglob("*.py")):
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        if re.search(r"\(instructor[- ]only", doc.split("\n\n")[0], re.IGNORECASE):
            found.append(path.relative_to(ROOT))
    return found


def test_modules_marked_instructor_only_are_left_out(bundle):
    out, _ = bundle
    marked = instructor_only_modules()
    assert Path("rlkit/grading/hidden/__init__.py") in marked
    shipped = [str(p) for p in marked if (out / p).exists()]
    packages = [str(p.parent) for p in marked if p.name == "__init__.py" and (out / p.parent).exists()]
    assert shipped == [] and packages == [], (
        f"the bundle ships modules that say they are instructor-only: {shipped + packages}; "
        "add them to INSTRUCTOR_ONLY in rlkit/course/release.py")


def test_no_solution_markers_anywhere(bundle):
    out, _ = bundle
    markers = ("BEGIN SOLUTION", "END SOLUTION", "BEGIN HIDDEN TESTS", "END HIDDEN TESTS")
    for path, text in bundle_texts(out).items():
        rel = path.relative_to(out).as_posix()
        if rel in MARKER_DEFINITIONS:  # they may name the markers, never use one as a line of its own
            assert not [ln for ln in text.splitlines() if ln.strip().startswith(tuple("### " + m for m in markers))]
            continue
        assert not [m for m in markers if m in text], rel


def test_the_searches_find_a_planted_leak(bundle, tmp_path):
    """The two searches are not vacuous: a bundle with a solution notebook or a hidden module fails them."""
    leaky = tmp_path / "leaky"
    shutil.copytree(bundle[0], leaky)
    shutil.copy(SOLUTIONS / "01_spinning_up_concepts.ipynb", leaky / "notebooks" / "extra.ipynb")
    shutil.copy(HIDDEN / "nb00_setup.py", leaky / "rlkit" / "grading" / "checks00.py")
    assert "notebooks/extra.ipynb" in {p for p, _ in solution_leaks(leaky)}
    assert "rlkit/grading/checks00.py" in {p for p, _ in hidden_leaks(leaky)}


def test_release_leaves_out_every_instructor_only_path(tmp_path, monkeypatch):
    """INSTRUCTOR_ONLY is what keeps hidden checks out: without it the search above catches them."""
    monkeypatch.setattr(release_mod, "INSTRUCTOR_ONLY", ())
    out = tmp_path / "no_filter"
    release(out)
    assert (out / "rlkit/grading/hidden/nb01_spinning_up_concepts.py").exists()
    assert hidden_leaks(out)


# ------------------------------------------------------------------ no function in the bundle passes an exercise

PLANTED = "rlkit.planted_answer_key."  # a copy of the answer key planted in the edition: the search must find it
# the notebooks whose function exercises have reference versions in rlkit/answer_key/
ANSWERED = ("02_policy_gradient", "03_ppo", "04_ddpg", "05_d4pg", "06_gail", "07_amp", "08_reward_design_hammer",
            "09_go2_lab")


def test_no_public_function_of_the_student_edition_passes_a_graded_exercise(tmp_path):
    """Behaviour, not text: every public function of every module of the student edition is tried, as the
    exercise's function, on every hidden unit check whose probes can call it (tests/leak_search.py); none may
    pass. The same run searches a copy of the answer key planted in the edition, which must pass every
    function check of the notebooks it answers: the search is not vacuous."""
    from leak_search import find_leaks

    edition = tmp_path / "edition"
    release_mod.copy_student_rlkit(edition / "rlkit")
    shutil.copytree(ROOT / "rlkit" / "answer_key", edition / "rlkit" / "planted_answer_key",
                    ignore=shutil.ignore_patterns("__pycache__"))
    found = find_leaks(edition, [p.stem for p in iter_course_notebooks(SOLUTIONS)])

    assert found["import_errors"] == {}, f"modules of the student edition that do not import: {found['import_errors']}"
    assert found["uncalled"] == [], f"probes that never call their exercise's function: {found['uncalled']}"
    assert all(k.rsplit("/", 1)[1] == "weights" or re.fullmatch(r"q\d+", k.rsplit("/", 1)[1])
               for k in found["skipped"]), found["skipped"]  # only answers and weights are not functions
    shipped = [(check, fn) for check, fn, _ in found["leaks"] if not fn.startswith(PLANTED)]
    assert shipped == [], (
        f"public functions of the student edition pass graded exercises in place of the student's: {shipped}; "
        "move the reference versions into rlkit/answer_key/ and let the code that needs them take them from "
        "the caller or the answer key (rlkit.resolve.resolve, as rlkit/envs/go2_rewards.py does)")
    planted = {check for check, fn, _ in found["leaks"] if fn.startswith(PLANTED)}
    answered = {k for k in found["tasks"] if k.split("/")[0] in ANSWERED}
    assert answered and answered <= planted, f"the search missed the planted answer key on {sorted(answered - planted)}"


# ------------------------------------------------------------------ the bundle runs on its own


def test_bundle_imports_its_own_rlkit(bundle):
    out, _ = bundle
    code = ("import json, sys, rlkit, rlkit.course.suites as s\n"
            "print(rlkit.__file__)\n"
            "suite = s.public_suite('01_spinning_up_concepts')\n"
            "try:\n"
            "    s.hidden_suite('01_spinning_up_concepts')\n"
            "    hidden = 'importable'\n"
            "except KeyError:\n"
            "    hidden = 'absent'\n"
            "files = sorted(m.__file__ for n, m in sys.modules.items() if n.startswith('rlkit') and\n"
            "               getattr(m, '__file__', None))\n"
            "print(json.dumps({'exercises': suite.exercises(), 'hidden': hidden, 'files': files}))\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=out, env=bundle_env(out), capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    first, info = res.stdout.splitlines()[0], json.loads(res.stdout.splitlines()[-1])
    assert Path(first).resolve().is_relative_to(out.resolve()), first
    assert info["hidden"] == "absent"
    assert "ex4_returns" in info["exercises"]
    assert info["files"] and all(Path(f).resolve().is_relative_to(out.resolve()) for f in info["files"]), info


def test_bundle_tests_pass(bundle):
    out, _ = bundle
    work = out.parent / "bundle_for_pytest"  # a copy, so the run's leftovers don't reach the other tests
    shutil.copytree(out, work)
    res = subprocess.run([sys.executable, "-m", "pytest", "tests", "-q", "-p", "no:cacheprovider"], cwd=work,
                         env=bundle_env(work), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "2 passed" in res.stdout, res.stdout[-2000:]


def test_bundle_is_an_installable_package(bundle, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(bundle[0], src)  # pip builds in place (build/, *.egg-info): keep the shared bundle clean
    wheels = tmp_path / "wheels"
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", str(src),
                          "-w", str(wheels)], env=bundle_env(src), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    (wheel,) = wheels.glob("rlkit-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        entry_points = next(z.read(n).decode() for n in names if n.endswith("entry_points.txt"))
    assert "rlkit/course/public/nb01_spinning_up_concepts.py" in names
    assert "rlkit/course/selfcheck.py" in names and "rlkit/cli.py" in names
    assert not [n for n in names if "grading/hidden" in n]
    assert "rlkit = rlkit.cli:main" in entry_points

"""The three budgets: how the name is resolved, and reading one notebook's parameters."""

import pytest

from rlkit.budget import BUDGET_NAMES, DEFAULT_BUDGET, SETTINGS, Budget, budget, budget_name


@pytest.fixture(autouse=True)
def _clean_env(monkeypatch):
    monkeypatch.delenv("RLKIT_BUDGET", raising=False)
    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)


def test_default_is_full():
    assert DEFAULT_BUDGET == "full" and budget_name() == "full"
    assert BUDGET_NAMES == ("smoke", "grade", "full")


def test_environment_variable_picks_the_budget(monkeypatch):
    monkeypatch.setenv("RLKIT_BUDGET", "smoke")
    assert budget_name() == "smoke"


def test_autograde_means_grade(monkeypatch):
    monkeypatch.setenv("NBGRADER_EXECUTION", "autograde")
    assert budget_name() == "grade"
    monkeypatch.setenv("NBGRADER_EXECUTION", "validate")  # only autograde switches
    assert budget_name() == "full"


def test_precedence_explicit_then_env_then_autograde_then_full(monkeypatch):
    monkeypatch.setenv("NBGRADER_EXECUTION", "autograde")
    monkeypatch.setenv("RLKIT_BUDGET", "smoke")
    assert budget_name("full") == "full"  # explicit beats everything
    assert budget_name() == "smoke"  # RLKIT_BUDGET beats autograde
    monkeypatch.delenv("RLKIT_BUDGET")
    assert budget_name() == "grade"
    assert budget_name("smoke") == "smoke"


def test_names_are_normalized(monkeypatch):
    assert budget_name(" Smoke ") == "smoke"
    monkeypatch.setenv("RLKIT_BUDGET", "GRADE")
    assert budget_name() == "grade"


@pytest.mark.parametrize("bad", ["fast", "smok", "fulll"])
def test_unknown_budget_names_the_valid_ones(bad, monkeypatch):
    with pytest.raises(ValueError) as err:
        budget_name(bad)
    msg = str(err.value)
    assert repr(bad) in msg and all(name in msg for name in BUDGET_NAMES)
    monkeypatch.setenv("RLKIT_BUDGET", bad)  # a typo in the environment is caught too
    with pytest.raises(ValueError, match=bad):
        budget("01_spinning_up_concepts")


def test_budget_reads_parameters_as_attributes_and_items(monkeypatch):
    for name in BUDGET_NAMES:
        b = budget("01_spinning_up_concepts", name)
        assert isinstance(b, Budget) and b.name == name and b.notebook == "01_spinning_up_concepts"
        assert dict(b.params) == SETTINGS["01_spinning_up_concepts"][name]
        for key, value in SETTINGS["01_spinning_up_concepts"][name].items():
            assert getattr(b, key) == value and b[key] == value
    monkeypatch.setenv("RLKIT_BUDGET", "smoke")
    assert budget("00_setup").name == "smoke"
    assert budget("00_setup").video_steps == SETTINGS["00_setup"]["smoke"]["video_steps"]


def test_grade_trains_more_than_smoke():
    smoke, grade, full = (budget("01_spinning_up_concepts", n) for n in BUDGET_NAMES)
    assert smoke.rs_iterations < grade.rs_iterations <= full.rs_iterations
    assert len(grade.rs_seeds) >= 3  # the grader trains on several seeds
    assert smoke.minutes <= full.minutes


def test_missing_parameter_names_the_available_ones():
    b = budget("00_setup", "smoke")
    with pytest.raises(AttributeError) as err:
        _ = b.rs_iterationz
    msg = str(err.value)
    assert "rs_iterationz" in msg and "smoke" in msg and "00_setup" in msg
    assert all(key in msg for key in SETTINGS["00_setup"]["smoke"])
    with pytest.raises(AttributeError):
        _ = b["nope"]
    assert not hasattr(b, "nope")


def test_budget_is_a_copy_of_settings():
    b = budget("00_setup", "full")
    b.params["video_steps"] = -1
    assert SETTINGS["00_setup"]["full"]["video_steps"] != -1
    assert budget("00_setup", "full").video_steps == SETTINGS["00_setup"]["full"]["video_steps"]
    with pytest.raises(AttributeError):  # frozen
        b.name = "smoke"


def test_unknown_notebook_is_a_key_error():
    with pytest.raises(KeyError) as err:
        budget("42_not_a_notebook", "smoke")
    assert "42_not_a_notebook" in str(err.value) and all(nb in str(err.value) for nb in SETTINGS)


def test_str_lists_the_parameters():
    text = str(budget("00_setup", "smoke"))
    assert text.startswith("00_setup [smoke]: ")
    assert all(f"{k}={v}" in text for k, v in SETTINGS["00_setup"]["smoke"].items())


def test_every_notebook_has_the_same_keys_in_every_budget():
    for notebook, budgets in SETTINGS.items():
        assert set(budgets) == set(BUDGET_NAMES), notebook
        keys = [set(p) for p in budgets.values()]
        assert all(k == keys[0] for k in keys), notebook
        assert "minutes" in keys[0], notebook

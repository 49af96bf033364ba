"""Public self-checks for 02_policy_gradient: small hand-derived cases a student can verify on paper."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rlkit.budget import Budget
from rlkit.course.exercise import Check, Outcome, Probe, ProbeResult, Suite, as_array, compare_calls
from rlkit.course.serialize import is_opaque


def _fixed(cases: list[dict[str, Any]]):
    return lambda rng, budget: cases


def _key(**case: Any) -> str:
    return repr(sorted((k, None if v is None else np.asarray(v).tolist()) for k, v in case.items()))


def _col(*xs: float) -> np.ndarray:
    """A (T, 1) batch: one env."""
    return np.array(xs, dtype=float)[:, None]


# ---------------------------------------------------------------- ex1: the policy-gradient loss

# logits [0, 0] (pi = [1/2, 1/2]), action 0, weight 2: L = -2 log(1/2) = 2 ln 2, and
# dL/dlogits = -w (onehot(a) - pi) = -2 ([1, 0] - [1/2, 1/2]) = [-1, 1]
PG_CODE = (
    "(lambda T: [(lg := T.tensor(c['logits'], dtype=T.float64, requires_grad=True),"
    " loss := policy_gradient_loss(T.log_softmax(lg, -1)[T.arange(len(c['actions'])), T.as_tensor(c['actions'])],"
    " T.tensor(c['weights'], dtype=T.float64)),"
    " [loss.detach(), T.autograd.grad(loss, lg)[0]])[-1] for c in inputs['cases']])(__import__('torch'))"
)
PG_CASES = [
    ({"logits": [[0.0, 0.0]], "actions": [0], "weights": [2.0]}, 2 * math.log(2.0), [[-1.0, 1.0]]),
    # two samples, mean over the batch: each row's gradient is divided by 2
    ({"logits": [[0.0, 0.0], [0.0, 0.0]], "actions": [0, 1], "weights": [2.0, 2.0]}, 2 * math.log(2.0),
     [[-0.5, 0.5], [0.5, -0.5]]),
]


def _make_pg_loss(rng: np.random.Generator, budget: Budget):
    cases = [c for c, _, _ in PG_CASES]

    def verify(results: list[ProbeResult]) -> Outcome:
        values = results[0].value
        if not isinstance(values, list) or len(values) != len(cases):
            return Outcome.failed("policy_gradient_loss did not return one loss per call.")
        for (case, loss_want, grad_want), (loss, grad) in zip(PG_CASES, values):
            loss, grad = as_array(loss), as_array(grad)
            if loss is None or loss.shape != ():
                return Outcome.failed("the loss must be a scalar tensor (take the mean over the batch).")
            if not np.isclose(loss, loss_want, atol=1e-6):
                return Outcome.failed(f"logits {case['logits']}, actions {case['actions']}, weights "
                                      f"{case['weights']}: expected loss {loss_want:.4f} = -mean(log_prob * "
                                      f"weights), got {float(loss):.4f}.")
            if grad is None or not np.allclose(grad, grad_want, atol=1e-6):
                return Outcome.failed(f"the gradient w.r.t. the logits should be {grad_want}, got "
                                      f"{None if grad is None else np.round(grad, 4).tolist()}.")
        return Outcome.passed()

    return [Probe(PG_CODE, {"cases": cases})], verify


CONST_CODE = (
    "(lambda T: (lp := T.tensor([-0.5, -1.0], dtype=T.float64, requires_grad=True),"
    " w := T.tensor([1.0, 3.0], dtype=T.float64, requires_grad=True),"
    " loss := policy_gradient_loss(lp, w),"
    " [g if g is None else g.detach() for g in T.autograd.grad(loss, [lp, w], allow_unused=True)])[-1])"
    "(__import__('torch'))"
)


def _make_constant_weights(rng: np.random.Generator, budget: Budget):
    def verify(results: list[ProbeResult]) -> Outcome:
        value = results[0].value
        if not isinstance(value, list) or len(value) != 2:
            return Outcome.failed("could not differentiate the loss.")
        g_logp, g_w = value
        if g_w is not None and not np.allclose(as_array(g_w), 0.0):
            return Outcome.failed("the weights received a gradient: treat them as constants (weights.detach()).")
        if g_logp is None or not np.allclose(as_array(g_logp), [-0.5, -1.5]):
            return Outcome.failed("d loss / d log_prob should be -weights / batch size = [-0.5, -1.5].")
        return Outcome.passed()

    return [Probe(CONST_CODE)], verify


# ---------------------------------------------------------------- ex2: reward-to-go over a (T, N) batch

RTG_CASES = [
    # r = 1, 1, 1 with gamma = 1/2: 1 + 1/2 + 1/4 = 1.75, then 1.5, then 1
    ({"rewards": _col(1, 1, 1), "dones": _col(0, 0, 0), "gamma": 0.5}, _col(1.75, 1.5, 1.0)),
    # two envs; env 0's episode ends at t=1, so t=1 does not see t=2 (a new episode)
    ({"rewards": np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 10.0]]), "dones": np.array([[0.0, 0], [1, 0], [0, 0]]),
      "gamma": 0.5}, np.array([[1.5, 2.5], [1.0, 5.0], [1.0, 10.0]])),
    # the batch cut the episode off: bootstrap with last_values = V(s_T) = 4: 1 + 0.5 * 4 = 3, 1 + 0.5 * 3 = 2.5
    ({"rewards": _col(1, 1), "dones": _col(0, 0), "gamma": 0.5, "last_values": np.array([4.0])}, _col(2.5, 3.0)),
    # ... but not when the last step ended the episode: 2, then 1 + 0.9 * 2 = 2.8
    ({"rewards": _col(1, 2), "dones": _col(0, 1), "gamma": 0.9, "last_values": np.array([100.0])}, _col(2.8, 2.0)),
]
RTG = {_key(**c): r for c, r in RTG_CASES}

# ---------------------------------------------------------------- ex3: REINFORCE targets from a RolloutBuffer

# T=3, one env, gamma 1/2; a time limit at t=1 with V(final_obs) = 2, V(s_T) = 4 after the batch:
# r' = r + gamma * bootstrap = [1, 2, 1]; R_2 = 1 + 0.5 * 4 = 3, R_1 = 2 (episode over), R_0 = 1 + 0.5 * 2 = 2
BUFFER_CASE = {"rewards": _col(1, 1, 1), "values": _col(0.5, 0.5, 0.5), "terminated": _col(0, 0, 0),
               "truncated": _col(0, 1, 0), "bootstrap_values": _col(0, 2, 0), "last_values": np.array([4.0])}
BUFFER_RETURNS = _col(2.0, 2.0, 3.0)
BUFFER_CODE = (
    "[(b := __import__('rlkit.buffers', fromlist=['RolloutBuffer'])"
    ".RolloutBuffer(*__import__('numpy').shape(c['rewards']), (1,)),"
    " [__import__('numpy').copyto(getattr(b, k), v) for k, v in c.items() if k != 'gamma'],"
    " reinforce_targets(b, c['gamma'], 1.0))[-1] for c in inputs['cases']]"
)


def _make_reinforce_targets(rng: np.random.Generator, budget: Budget):
    def verify(results: list[ProbeResult]) -> Outcome:
        values = results[0].value
        got = values[0] if isinstance(values, list) and values else None
        if not isinstance(got, list) or len(got) != 2:
            return Outcome.failed("reinforce_targets must return the pair (advantages, returns).")
        adv, ret = as_array(got[0]), as_array(got[1])
        if ret is None or ret.shape != (3, 1) or not np.allclose(ret, BUFFER_RETURNS, atol=1e-5):
            got_ret = None if ret is None else ret.ravel().tolist()
            return Outcome.failed(f"expected returns {BUFFER_RETURNS.ravel().tolist()} (a time limit at t=1 with "
                                  f"V(final_obs)=2, V(s_T)=4, gamma=0.5), got {got_ret}.")
        if adv is None or adv.shape != (3, 1) or not np.allclose(adv, BUFFER_RETURNS - 0.5, atol=1e-5):
            return Outcome.failed("advantages must be returns - values.")
        return Outcome.passed()

    return [Probe(BUFFER_CODE, {"cases": [{**BUFFER_CASE, "gamma": 0.5}]})], verify

# ---------------------------------------------------------------- ex4: training


def _make_training(rng: np.random.Generator, budget: Budget):
    steps = min(int(budget.train_steps), 20_000)
    probe = Probe("train_reinforce('CartPole-v1', inputs['steps'], seed=0, progress=False).export()",
                  {"steps": steps})

    def verify(results: list[ProbeResult]) -> Outcome:
        export = results[0].value
        if not isinstance(export, dict) or is_opaque(export) or not {"spec", "state_dict", "history"} <= set(export):
            return Outcome.failed("train_reinforce must return what train_vpg returns (it has .export()).")
        history = export["history"]
        x, y = as_array(history.get("env_steps", [])), as_array(history.get("eval_return", []))
        if x is None or y is None or len(x) == 0 or x[-1] < steps:
            return Outcome.failed(f"expected training for total_steps={steps} env steps.")
        if steps >= 20_000 and y[-1] <= y[0]:
            return Outcome.failed(f"the eval return did not improve in {steps} steps ({y[0]:.0f} -> {y[-1]:.0f}).")
        return Outcome.passed()

    return [probe], verify


# ---------------------------------------------------------------- ex5: GAE

GAE_CASES = [
    # lambda = 1, no ends: delta = [1 + 0.5 * 0.5, 1 + 0.5 * 2] = [1.25, 2]; A_1 = 2, A_0 = 1.25 + 0.5 * 2 = 2.25
    ({"rewards": _col(1, 1), "values": _col(0, 0), "next_values": _col(0.5, 2), "terminated": _col(0, 0),
      "truncated": _col(0, 0), "gamma": 0.5, "lam": 1.0}, (_col(2.25, 2.0), _col(2.25, 2.0))),
    # termination at t=1 zeroes V(s_2) = 5: delta = [1 + 0.5 * 1 - 1, 1 - 1] = [0.5, 0]; A_0 = 0.5 + 0.25 * 0
    ({"rewards": _col(1, 1), "values": _col(1, 1), "next_values": _col(1, 5), "terminated": _col(0, 1),
      "truncated": _col(0, 0), "gamma": 0.5, "lam": 0.5}, (_col(0.5, 0.0), _col(1.5, 1.0))),
    # truncation at t=0 keeps V(final_obs) = 4 (delta_0 = 1 + 2 = 3) but ends the sum: A_0 = 3, A_1 = 1 + 1 = 2
    ({"rewards": _col(1, 1), "values": _col(0, 0), "next_values": _col(4, 2), "terminated": _col(0, 0),
      "truncated": _col(1, 0), "gamma": 0.5, "lam": 1.0}, (_col(3.0, 2.0), _col(3.0, 2.0))),
    # lambda = 0 is the one-step TD error: delta = [1 + 0.5 * 2 - 1, 0 + 0.5 * 2 - 2] = [1, -1]
    ({"rewards": _col(1, 0), "values": _col(1, 2), "next_values": _col(2, 2), "terminated": _col(0, 0),
      "truncated": _col(0, 0), "gamma": 0.5, "lam": 0.0}, (_col(1.0, -1.0), _col(2.0, 1.0))),
]
GAE = {_key(**c): r for c, r in GAE_CASES}


SUITE = Suite("02_policy_gradient", [
    Check("ex1_pg_loss", "policy_gradient_loss", 2, _make_pg_loss,
          hint="the loss is minus the mean over the batch of log-prob times weight: minus, because optimizers "
               "minimize (a plus sign walks downhill); the mean, not the sum, so the step size does not grow with "
               "the batch."),
    Check("ex1_pg_loss", "constant_weights", 1, _make_constant_weights,
          hint="the weights are data, not a function of theta: no gradient may flow into them (cut them from the "
               "graph), or the optimizer also changes whatever produced them."),
    Check("ex2_reward_to_go", "reward_to_go", 4,
          compare_calls("reward_to_go", _fixed([c for c, _ in RTG_CASES]), lambda **c: RTG[_key(**c)]),
          hint="loop backwards over t: R_t = r_t + gamma * (1 - d_t) * R_{t+1}, starting from last_values (or 0)."),
    Check("ex3_reinforce_targets", "reinforce_targets", 2, _make_reinforce_targets,
          hint="a time limit is not the end of the future: there the reward gets gamma times the bootstrap value "
               "(V of the final observation); either flag ends the sum inside the batch, and the batch's last step "
               "bootstraps from last_values; the advantage is the return minus the value."),
    Check("ex4_train_cartpole", "train_reinforce", 6, _make_training,
          hint="build the config with preset('vpg', env_id, ...) and hand train_vpg your reinforce_targets and "
               "policy_gradient_loss."),
    Check("ex5_gae", "gae_advantages", 5,
          compare_calls("gae_advantages", _fixed([c for c, _ in GAE_CASES]), lambda **c: GAE[_key(**c)]),
          hint="delta_t = r_t + gamma (1 - term_t) V(s_t+1) - V(s_t); A_t = delta_t + gamma lam (1 - done_t) A_t+1."),
])

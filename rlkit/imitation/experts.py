"""rlkit's own expert datasets: train a policy with a preset, record its episodes as a Minari dataset under
``data/minari/``, and register the files with their provenance in ``data/MANIFEST.json`` (instructor-side:
training takes the answer key's functions).

    python -m rlkit.imitation.experts td3 Pendulum-v1            # rlkit/pendulum/expert-v0, 25 episodes
    python -m rlkit.imitation.experts td3 HalfCheetah-v5         # rlkit/halfcheetah/expert-v0, 25 episodes
    python -m rlkit.imitation.experts ppo Hopper-v5              # rlkit/hopper/expert-v0, 25 episodes
    python -m rlkit.imitation.experts td3 Hopper-v5              # rlkit/hopper/expert-v1, 25 episodes

Nothing can be downloaded, so this is where the demonstrations of notebooks 06 and 07 come from. The
dataset's ``metadata.json`` (under ``"rlkit"``) and the manifest entry both say which policy made it (the
algorithm, its preset config, training seed and steps, its evaluation return), the recording seeds, the
episodes' returns and the package versions.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict
from typing import Any

from rlkit.imitation.demos import load_demos, record_dataset, register_dataset

__all__ = ["EXPERTS", "expert_dataset_id", "make_expert_dataset"]

RECORD_SEED = 20_000  # episode i of a dataset is reset with 20_000 + i: disjoint from training and EVAL_SEEDS
# (algo, env_id) -> how its dataset is made: the preset with ``overrides``, trained from ``train_seed``; the best
# evaluated policy is recorded (keep_best_metric). The locomotion experts: TD3 with 128-128 nets for 200k steps,
# about 20 minutes on one core (HalfCheetah-v5: the policy of 180k steps is recorded, 5,166 on the eval seeds).
_LOCOMOTION_EXPERT = {"hidden": (128, 128), "total_steps": 200_000, "eval_every": 20_000,
                      "keep_best_metric": ("eval_return", "max")}
EXPERTS: dict[tuple[str, str], dict[str, Any]] = {
    ("td3", "Pendulum-v1"): {"dataset_id": "rlkit/pendulum/expert-v0", "n_episodes": 25, "train_seed": 0},
    ("td3", "HalfCheetah-v5"): {"dataset_id": "rlkit/halfcheetah/expert-v0", "n_episodes": 25, "train_seed": 0,
                                "overrides": _LOCOMOTION_EXPERT},
    # Hopper: PPO's preset, seed 1, for 500k steps, the best of its 10 evaluations recorded. Measured here: the
    # same with the preset's 1M steps ended at 1,269 (its best, 25 episodes of 1,279 that fall at ~390 steps,
    # though that seed's reference curve reached 3,234 at 400k); TD3 with 128-128 nets, as for HalfCheetah, was
    # at 255-365 from 60k to 140k steps and was stopped. The stronger Hopper expert is TD3's, expert-v1 below.
    ("ppo", "Hopper-v5"): {"dataset_id": "rlkit/hopper/expert-v0", "n_episodes": 25, "train_seed": 1,
                           "overrides": {"total_steps": 500_000, "keep_best_metric": ("eval_return", "max")}},
    # Hopper from TD3's preset with CleanRL's 256-256 nets (the preset's nets when it was made; 10k warm-up), seed 1
    # for 250k steps, the best of its 10 evaluations recorded: with 256-256 nets that seed hops the full 1,000 steps
    # from 200k on, while seeds 0 and 2 dive and fall at 280-350. Measured: 3,313 on the eval seeds at 225k, 25
    # episodes of 1,000 steps at 3,313 +- 16, 49 minutes on one core; GAIL's Hopper preset reads it.
    ("td3", "Hopper-v5"): {"dataset_id": "rlkit/hopper/expert-v1", "n_episodes": 25, "train_seed": 1,
                           "overrides": {"hidden": (256, 256), "total_steps": 250_000,
                                         "keep_best_metric": ("eval_return", "max")}},
}


def expert_dataset_id(algo: str, env_id: str) -> str:
    """The Minari id of rlkit's expert dataset for ``(algo, env_id)`` (a KeyError listing the known ones)."""
    if (algo, env_id) not in EXPERTS:
        raise KeyError(f"no expert dataset for {algo}/{env_id}; known: {sorted(EXPERTS)}")
    return EXPERTS[(algo, env_id)]["dataset_id"]


def make_expert_dataset(algo: str, env_id: str, *, progress: bool = False, register: bool = True) -> dict[str, Any]:
    """Train ``algo`` on ``env_id`` with its preset (seed from :data:`EXPERTS`) and the answer key's functions,
    record its deterministic episodes into rlkit's ``data/minari`` (replacing an older copy) and register
    the files in the manifest; a summary (dataset id, returns, sizes, wall time)."""
    from rlkit.data import _key
    from rlkit.evaluation import EVAL_SEEDS
    from rlkit.imitation.demos import dataset_files
    from rlkit.trainers import get_trainer, preset

    spec = EXPERTS[(algo, env_id)]
    dataset_id, n_episodes, train_seed = spec["dataset_id"], spec["n_episodes"], spec["train_seed"]
    trainer = get_trainer(algo)
    cfg = preset(algo, env_id, seed=train_seed, **spec.get("overrides", {}))
    start = time.perf_counter()
    result = trainer.train(env_id, cfg, progress=progress, **{name: "reference" for name in trainer.functions})
    train_s = time.perf_counter() - start
    seeds = list(range(RECORD_SEED, RECORD_SEED + n_episodes))
    policy_info = {
        "algorithm": algo, "preset": f"{algo}/{env_id}", "config": asdict(cfg), "train_seed": train_seed,
        "env_steps": int(result.env_steps), "train_wall_s": round(train_s, 1),
        "functions": "the answer key's (rlkit.answer_key), by name 'reference'",
        "eval_return_mean": result.final_eval.mean, "eval_return_std": result.final_eval.std,
        "eval_seeds": list(EVAL_SEEDS[: len(result.final_eval.returns)]),
    }
    command = f"python -m rlkit.imitation.experts {algo} {env_id}"
    record_dataset(dataset_id, env_id, result.actor, n_episodes, seeds, obs_normalizer=result.obs_normalizer,
                   metadata={"policy": policy_info, "command": command}, algorithm_name=f"rlkit {algo.upper()}",
                   code_permalink="rlkit/imitation/experts.py", overwrite=True,
                   description=(f"{n_episodes} deterministic episodes of {env_id} from rlkit's {algo.upper()} preset "
                                f"(train seed {train_seed}, {result.env_steps} steps), reset seeds {seeds[0]}.."
                                f"{seeds[-1]}"))
    demos = load_demos(dataset_id, env_id, verify=False)
    files = dataset_files(dataset_id)
    summary = {"dataset_id": dataset_id, "episodes": demos.n_episodes, "steps": len(demos),
               "mean_return": demos.mean_return, "std_return": float(demos.episode_returns.std()),
               "policy_eval_return": result.final_eval.mean, "bytes": {_key(f): f.stat().st_size for f in files},
               "wall_s": round(time.perf_counter() - start, 1)}
    if register:
        notes = (f"{algo.upper()} {env_id} expert: {demos.n_episodes} deterministic episodes, mean return "
                 f"{demos.mean_return:.1f} ± {summary['std_return']:.1f} (the policy's eval on EVAL_SEEDS: "
                 f"{result.final_eval.mean:.1f}); trained {result.env_steps} steps in {train_s:.0f} s")
        register_dataset(dataset_id, {"command": command, "seeds": seeds, "notes": notes, "policy": policy_info})
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rlkit.imitation.experts", description=__doc__.split("\n")[0])
    parser.add_argument("algo", help="the trainer, e.g. td3")
    parser.add_argument("env_id", help="e.g. Pendulum-v1")
    parser.add_argument("--no-register", action="store_true", help="do not record the files in data/MANIFEST.json")
    args = parser.parse_args(argv)
    if (args.algo, args.env_id) not in EXPERTS:
        parser.error(f"no expert dataset for {args.algo}/{args.env_id}; known: {sorted(EXPERTS)}")
    summary = make_expert_dataset(args.algo, args.env_id, progress=True, register=not args.no_register)
    for key, value in summary.items():
        print(f"{key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

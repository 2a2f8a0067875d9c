"""Short fixed-seed training runs of ``experiment=ci``, one per training algorithm: their
per-step losses and a checksum of the final weights (``tests/data/algorithm_runs.json``).

``python -m tests.algorithm_runs`` records them; ``tests/test_algorithm_runs.py`` reruns them
and compares bit for bit, so a refactor of the training algorithms cannot change what they train.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

#: Recorded results of :data:`RUNS`.
FIXTURE = Path(__file__).parent / "data" / "algorithm_runs.json"
_COMMON = [
    "experiment=ci",
    "logger=none",
    "trainer.validation.optimum=false",
    "trainer.validation.gantt=false",
]
#: Run name -> its overrides (``{labels}``: a label folder of tiny problems).
RUNS: dict[str, list[str]] = {
    "reinforce": [],
    "reinforce-greedy-rollout": ["trainer.baseline=greedy_rollout"],
    "self-imitation": ["trainer.objective=self_imitation"],
    "self-imitation-search": [
        "trainer.objective=self_imitation",
        "trainer.search={iterations: 2, neighbours: 4}",
    ],
    "imitation": ["trainer.objective=imitation", "trainer.labels={labels}"],
    "learning": [
        "trainer.gamma=1.0",
        "env.semantics=exact",
        "env.generator.learning=gradual",
        "policy.learning_features=true",
        "policy.dynamic_features=true",
    ],
}
#: Runs selected by the ``algorithm`` config group -> the recorded run they must repeat.
SAME_AS: dict[str, tuple[list[str], str]] = {
    "group-self-imitation": (["algorithm=self_imitation"], "self-imitation"),
    "group-imitation": (["algorithm=imitation", "trainer.labels={labels}"], "imitation"),
    "learning-reinforce": (
        ["algorithm=learning_reinforce", *RUNS["learning"][1:]],
        "learning",
    ),
}


def make_labels(folder: Path) -> Path:
    """The label set of the ``imitation`` run: 6 tiny problems, CP-SAT with one worker."""
    from hybridnet_rl.labels import LabelConfig, write_label_set
    from hybridnet_rl.problem.generator import ProblemGenerator

    generator = ProblemGenerator(num_tasks=(4, 5), num_robots=2, num_humans=2)
    config = LabelConfig.of(generator, seed=0, num=6, time_limit=10.0, chunk_size=3)
    write_label_set(folder, config, progress=False)
    return folder


def weights_checksum(policy: torch.nn.Module) -> str:
    digest = hashlib.sha256()
    for key, value in sorted(policy.state_dict().items()):
        digest.update(key.encode())
        digest.update(value.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def run(name: str, out_dir: Path, labels: Path | None) -> dict:
    """Train run ``name`` in ``out_dir``; its losses per step and final weights' checksum."""
    from hybridnet_rl.trainers.build import build_trainer, compose_config

    given = RUNS[name] if name in RUNS else SAME_AS[name][0]
    overrides = [o.replace("{labels}", str(labels)) for o in _COMMON + given]
    trainer = build_trainer(compose_config(overrides), out_dir)
    result = trainer.fit()
    losses = [row["train/loss"] for row in result.history if "train/loss" in row]
    return {"losses": losses, "weights": weights_checksum(trainer.policy)}


def main() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        labels = make_labels(Path(tmp) / "labels")
        out = {name: run(name, Path(tmp) / name, labels) for name in RUNS}
    FIXTURE.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()

"""Plain values that several modules share, each defined once and importable without torch.

The run's rules (the semantics names, the default rounds, the training reward's infeasible
coefficient, the exact-time limit of the evaluator), the Learning Curve Estimator's noise and the
scenario scale of best-of-K, the generator's duration range, deadline and wait probabilities,
the paper's scales, the gymnasium id and the quick reproduction's output folder.
"""

#: Infeasible-penalty coefficient used in training rewards (paper, eq. 1).
TRAIN_INFEASIBLE_COEF: float = 2.0
#: Number of rounds of a multi-round episode (paper).
DEFAULT_ROUNDS: int = 4
#: Learning Curve Estimator: std = ESTIMATOR_STD0 * exp(-ESTIMATOR_DECAY * repetitions).
ESTIMATOR_STD0: float = 15.0
ESTIMATOR_DECAY: float = 0.5
#: Scenario ranking of best-of-K (``scenarios > 0``): its draws' std as a multiple of the
#: estimator's (tuned on generated problems under stochastic humans: benchmarks/robust_ranking.py).
SCENARIO_SCALE: float = 2.0
#: Reference duration range (``problem_NNNN.txt`` header: min_dur max_dur).
MIN_DURATION: int = 15
MAX_DURATION: int = 100
#: Semantics accepted by the evaluator and the environment: the complete schedule is checked
#: (``exact``), or the reference implementation's prefix rule (``reference``).
EXACT: str = "exact"
REFERENCE: str = "reference"
SEMANTICS: tuple[str, ...] = (EXACT, REFERENCE)
#: The paper's problem scales (generator presets, and the columns of its tables).
SCALES: tuple[str, ...] = ("small", "medium", "large")
#: Generator (docs/reference-semantics.md §2.1): deadline probability, waits per task, max wait.
DEADLINE_PROB: float = 0.25
WAIT_PROB: float = 0.25
MAX_WAIT: int = 10
#: The gymnasium id of :class:`~hybridnet_rl.envs.gym_env.GymSchedulingEnv`.
GYM_ENV_ID: str = "hybridnet_rl/MultiRoundScheduling-v0"
#: Largest time the evaluator holds exactly: durations, deadlines, waits, the horizon and every
#: sum of durations and waits along a path (so every start, finish and makespan) must stay within
#: it, because times are float32, whose 24-bit significand holds every integer up to 2**24.
EXACT_TIME_LIMIT: int = 2**24
#: Where the quick reproduction of the paper writes (a scratch folder ignored by git, never the
#: committed results).
QUICK_OUT_DIR: str = "runs/paper-quick"

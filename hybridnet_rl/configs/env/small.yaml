# Deterministic humans, 9-11 tasks, 2 robots + 2 humans (the paper's small scale).
_target_: hybridnet_rl.envs.MultiRoundSchedulingEnv
generator:
  _target_: hybridnet_rl.generator.get_generator
  name: small
  learning: reference
rounds: 4
semantics: exact          # or reference (the reference env's prefix rule and file horizon)
stochastic: false         # stochastic human durations, one draw per round
estimator_noise: false    # noisy Learning Curve Estimator
infeasible_coef: 2.0      # C_i of the infeasible reward (paper: 2.0 in training)
reference_reward: false   # divide the infeasible reward by 3, as the reference env
horizon_coef: null        # null: each problem's horizon (C = 1)

# Deterministic humans, 9-11 tasks, 2 robots + 2 humans (the paper's small scale).
# Built by hybridnet_rl.trainers.schema.build_env: the generator, and every other key is a
# field of hybridnet_rl.envs.RunSettings (rounds, semantics, stochastic, estimator_noise,
# restrict_same_time, infeasible_coef, seed).
_target_: hybridnet_rl.envs.MultiRoundSchedulingEnv
generator:
  _target_: hybridnet_rl.problem.generator.get_generator
  name: small             # preset: small | medium | large | xl | xxl (task range and team)
  num_tasks: null         # [low, high] tasks per problem, or one count; null: the preset's
  num_robots: null        # robots per problem (agents 0..R-1); null: the preset's
  num_humans: null        # humans per problem (agents R..R+H-1); null: the preset's
  learning: reference     # or gradual (humans improve over several rounds)
  rejection: null         # problem (reference) | task (xxl): how inconsistent draws are redrawn
rounds: 4
semantics: exact          # or reference (the reference env's prefix rule and file horizon)
stochastic: false         # stochastic human durations, one draw per round
estimator_noise: false    # noisy Learning Curve Estimator
infeasible_coef: 2.0      # C_i of the infeasible reward (paper: 2.0 in training)

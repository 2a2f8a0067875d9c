# @package trainer
# Fit the best of the K samples of each problem and round; trainer.search: {iterations: I,
# neighbours: M} improves it by local search first (hybridnet_rl.trainers.algorithms.SelfImitation).
objective: self_imitation

# @package trainer
# Fit the CP-SAT schedules of a label set (hybridnet-rl label); give trainer.labels=FOLDER
# (hybridnet_rl.trainers.algorithms.Imitation).
objective: imitation

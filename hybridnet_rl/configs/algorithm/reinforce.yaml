# @package trainer
# The paper's REINFORCE: K sampled episodes per problem, a baseline (trainer.baseline) writes
# each episode's advantage (hybridnet_rl.trainers.algorithms.Reinforce).
objective: reinforce

# @package trainer
# REINFORCE on the undiscounted return-to-go over the rounds (gamma 1), for a policy with
# policy.learning_features: a schedule that gives a human practice is paid by the faster rounds
# after it (hybridnet_rl.trainers.algorithms.LearningReinforce).
objective: learning_reinforce
gamma: 1.0

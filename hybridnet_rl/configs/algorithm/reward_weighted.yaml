# @package trainer
objective: reward_weighted

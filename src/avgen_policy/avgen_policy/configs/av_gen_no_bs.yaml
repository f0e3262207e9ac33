description: AV-GeN without batch sampling - every step of the PPO batch is paired (Table 4.2)
inherits: av_gen
base:
  afso: {batch_sampling: false}

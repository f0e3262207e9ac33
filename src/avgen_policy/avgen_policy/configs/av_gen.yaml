description: >
  AV-GeN (the thesis): AV-WaN + AFSO (InfoNCE on audio features of the heard and an alternative
  sound, projection head, batch sampling) + source-sound augmentation (mix-up and reverse).
inherits: av_wan
agent: av_gen
base:
  afso: {enabled: true, weight: 0.1, temperature: 0.07, batch: 256, projection_head: true, batch_sampling: true,
         head_hidden: 256, head_out: 128}
  augment: {mixup: true, reverse: true, alpha: 1.0, reverse_prob: 0.5}
presets:
  cpu:
    # 400 updates, not av_wan's 450: at about 6.1 s per update (AFSO's extra audio encoder) 450 would not fit
    # into the 45 minutes; av_gen's reward was flat from update 251 of 400 (`learning_curves`).
    ppo: {updates: 400}
    afso: {batch: 128}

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
    # AFSO samples 32 of each minibatch's 64 steps; reasons: docs/presets.md
    afso: {batch: 32}

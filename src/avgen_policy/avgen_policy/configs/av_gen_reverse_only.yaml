description: AV-GeN with reversal but no mix-up (Table 4.2)
inherits: av_gen
base:
  augment: {mixup: false}

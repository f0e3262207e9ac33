description: AV-GeN with mix-up but no reversal (Table 4.2)
inherits: av_gen
base:
  augment: {reverse: false}

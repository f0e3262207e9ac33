description: AV-GeN without source-sound augmentation (Table 4.2 'w/o Aug')
inherits: av_gen
base:
  augment: {mixup: false, reverse: false}

description: AV-GeN as in the released code - no projection head, AFSO weight 0.2
inherits: av_gen
base:
  afso: {projection_head: false, weight: 0.2}

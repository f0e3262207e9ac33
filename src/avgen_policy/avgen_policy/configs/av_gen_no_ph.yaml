description: AV-GeN without the projection head (Table 4.2)
inherits: av_gen
base:
  afso: {projection_head: false}

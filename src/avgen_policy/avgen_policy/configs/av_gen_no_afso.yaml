description: AV-GeN without AFSO (Table 4.2 'w/o AFSO')
inherits: av_gen
base:
  afso: {enabled: false}

"""Image codecs for links that carry a few hundred bytes a second.

DEBT, the progressive wavelet coder with exact byte budgets and regions of interest
(:mod:`umci.codecs.debt`), the standard codecs it is measured against
(:mod:`umci.codecs.peers`) and the quality measures and input recipe of the anchor
figures (:mod:`umci.codecs.quality`). Pure like :mod:`umci.stack`: arrays and bytes in,
arrays and bytes out; the benchmark that reads photos and keeps time is
:mod:`umci.debt_benchmark`.
"""

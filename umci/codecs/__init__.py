"""Image codecs for links that carry a few hundred bytes a second: DEBT, the progressive
wavelet coder with exact byte budgets and regions of interest (:mod:`umci.codecs.debt`),
the standard codecs it is measured against (:mod:`umci.codecs.peers`), the quality
measures and input recipe of the anchor figures (:mod:`umci.codecs.quality`), and the
benchmark that sets them side by side on real photos (:mod:`umci.codecs.benchmark`, the
one module here that reads files and keeps time). The rest is pure like
:mod:`umci.stack`: arrays and bytes in, arrays and bytes out, no I/O.
"""

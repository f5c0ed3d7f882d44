"""Image codecs: DEBT, the progressive wavelet coder with regions of interest, and its peers.

Pure like :mod:`umci.stack`: arrays and bytes in, arrays and bytes out, no I/O.
"""

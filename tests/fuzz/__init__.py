"""Fuzz targets for every decoder of untrusted bytes, their seed corpus and their driver.

``targets.py`` holds one function per decoder (bytes in; only the decoder's refusal
may come out), ``corpus/<target>/`` the seeds, ``run.py`` the driver (atheris, or a
coverage-guided mutator of its own when atheris does not import). ``tests/test_fuzz.py``
runs every target briefly in CI, ``bench/fuzz.py`` for minutes.
"""

"""rtcompare's benchmarks: ``python -m benchmarks [--quick]`` (see ``benchmarks/__main__.py``).

Each figure lives in its own module (:mod:`.gl`, :mod:`.tune`, :mod:`.metrics`,
:mod:`.report`, :mod:`.reference`); :mod:`.common` holds the budget table reader
(``budgets.toml``, the one place the budgets are written), medians and the PASS/MISS rows.
"""

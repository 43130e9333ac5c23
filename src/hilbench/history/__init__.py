"""The history of nightly results: one SQLite file (`store`), what it says per case
(`view`), the page that draws it (`page`), and a build's identity (`build`).

The defaults live here, without imports, so `hilbench --help` stays quick.
"""

from pathlib import Path

#: Where `hilbench history` keeps its database unless told otherwise.
DEFAULT_DB = Path("out") / "history.sqlite"
#: Cases history.html draws one by one at most (changed and flaky ones first).
DEFAULT_MAX_CASES = 40

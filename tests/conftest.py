"""Makes `tests/helpers` importable from every test folder.

The test folders have no `__init__.py`, so pytest (import mode "prepend") puts each test's own
folder on `sys.path`; for this conftest it puts `tests/` there too, before any test module is
imported, and `from helpers.<module> import ...` then works from tests/hil and
tests/reliability alike, whichever of them is run.
"""

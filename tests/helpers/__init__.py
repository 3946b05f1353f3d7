"""Code shared by more than one test folder (importable as `helpers`: see tests/conftest.py)."""

"""The r900ssl test suite (a package, so that helpers are imported as tests._helpers.<module>)."""

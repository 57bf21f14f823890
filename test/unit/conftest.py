"""
The unit tests' set-up: test/unit on the import path, for the reference computations.

pytest puts a conftest's folder on sys.path (rootdir-relative "prepend" import mode), so
``from reference import allan_deviation`` works from any test below, run alone or all.
"""

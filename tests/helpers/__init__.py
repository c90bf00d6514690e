"""Helpers shared by the test modules: oracles, references, file builders and sample inputs.

Test modules import from here (``from helpers.oracles import replay``), never from one
another; ``tests/test_suite_layout.py`` checks it.
"""

"""The per-step oracles of the engine (sim/native/): the Python models the engine was written
from, step by step, and the oracle walk over them (walk.py). Tests only: no product module
imports them (tests/test_import_layers.py); tests/test_native_parts.py and
tests/test_loop_native.py compare the engine with them to the bit."""

"""Benchmarks (`make bench`, `python -m bench.run`): the tick, the loop, the desk, the full stack,
MAVLink, the virtual CAN bus and tuning, each printing numbers into bench/results.json; and the
hostile-input fuzzer (`bench/fuzz`, `make fuzz`). Repository tooling, not in the wheel."""

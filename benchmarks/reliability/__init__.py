"""Helpers of ``benchmarks/reliability_bench.py``: the platform's processes, the audit after each
fault, the fault scenarios, the fuzzers and the load run."""

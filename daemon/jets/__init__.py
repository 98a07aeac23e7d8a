"""The jets: decide (gate.py, decide.py), schedule and fire (schedule.py), where (geometry.py);
stage.py wires them for the pipeline. docs/jets.md tells the whole of it."""

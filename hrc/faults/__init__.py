"""The fault-injection suite (``hrc faults``): real processes, one fault each, measured."""

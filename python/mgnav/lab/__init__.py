"""The lab: trainers, data generators, the simulator expert and experiment commands.

Nothing in the runtime packages (`sim`, `perception`, `policy`, `smg`, the agent, `eval`, ...) imports this
package; it sits above them and uses them (docs/architecture.md, enforced by tests/test_layering.py).
"""
